"""The one compile setting of hebbx's kernels.

error_model="numpy" drops Python's zero-division checks (a branch in every division that
stops LLVM from vectorising the loops); fastmath "contract" only allows fused multiply-adds,
keeping IEEE semantics for inf and nan (Hebbian weights are unbounded by design).
"""

from functools import partial

from numba import njit

jit = partial(njit, cache=True, error_model="numpy", fastmath={"contract"})
