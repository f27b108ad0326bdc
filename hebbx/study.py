"""Kept so old imports and pickles load: see hebbx/analysis/study.py"""

import sys

from hebbx.analysis import study as _module

sys.modules[__name__] = _module  # the same module object under its old name
