"""Kept so old imports and pickles load: see hebbx/faces/api.py"""

import sys

from hebbx.faces import api as _module

sys.modules[__name__] = _module  # the same module object under its old name
