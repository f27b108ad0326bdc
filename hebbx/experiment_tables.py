"""Kept so old imports and pickles load: see hebbx/analysis/experiment_tables.py"""

import sys

from hebbx.analysis import experiment_tables as _module

sys.modules[__name__] = _module  # the same module object under its old name
