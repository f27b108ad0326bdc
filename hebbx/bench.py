"""Kept so old imports and pickles load: see hebbx/faces/bench.py"""

import sys

from hebbx.faces import bench as _module

sys.modules[__name__] = _module  # the same module object under its old name
