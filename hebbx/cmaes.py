"""Kept so old imports and pickles load: see hebbx/core/cmaes.py"""

import sys

from hebbx.core import cmaes as _module

sys.modules[__name__] = _module  # the same module object under its old name
