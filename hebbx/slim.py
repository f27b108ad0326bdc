"""Kept so old imports and pickles load: see hebbx/pipeline/slim.py"""

import sys

from hebbx.pipeline import slim as _module

sys.modules[__name__] = _module  # the same module object under its old name
