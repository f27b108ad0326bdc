"""Kept so old imports and pickles load: see hebbx/pipeline/progress.py"""

import sys

from hebbx.pipeline import progress as _module

sys.modules[__name__] = _module  # the same module object under its old name
