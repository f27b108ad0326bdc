"""Kept so old imports and pickles load: see hebbx/faces/bench_phases.py"""

import sys

from hebbx.faces import bench_phases as _module

sys.modules[__name__] = _module  # the same module object under its old name
