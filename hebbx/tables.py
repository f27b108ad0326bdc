"""Kept so old imports and pickles load: see hebbx/analysis/tables.py"""

import sys

from hebbx.analysis import tables as _module

sys.modules[__name__] = _module  # the same module object under its old name
