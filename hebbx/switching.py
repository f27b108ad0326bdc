"""Kept so old imports and pickles load: see hebbx/core/switching.py"""

import sys

from hebbx.core import switching as _module

sys.modules[__name__] = _module  # the same module object under its old name
