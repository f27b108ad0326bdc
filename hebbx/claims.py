"""Kept so old imports and pickles load: see hebbx/analysis/claims.py"""

import sys

from hebbx.analysis import claims as _module

sys.modules[__name__] = _module  # the same module object under its old name
