"""Kept so old imports and pickles load: see hebbx/core/_simd.py"""

import sys

from hebbx.core import _simd as _module

sys.modules[__name__] = _module  # the same module object under its old name
