"""Branch-free float64 tanh, sin and cos that LLVM can vectorise.

libm's versions are scalar calls, and in the simulator's loops over robots they were the most
expensive lines; these are plain arithmetic (range reduction, Taylor polynomials, selects),
accurate to a few units in the last place (tests/control/test_fastmath.py checks them against
math.* over their whole working range).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from hebbx.core._jit import jit

_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00


@intrinsic
def _bits_as_float(typingctx, bits):
    """Reinterpret an int64 as the float64 with the same bits (a no-op on the CPU)."""
    if not (isinstance(bits, types.Integer) and bits.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(bits), codegen


@intrinsic
def float_bits(typingctx, x):
    """The bits of a float64 as an int64. For x >= 0 they order as x does, which lets the
    neighbour search take exact minima as integer reductions (these vectorise; float minima
    do not without fast-math flags)."""
    if not (isinstance(x, types.Float) and x.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(x), codegen


bits_as_float = _bits_as_float


@jit(inline="always")
def exact_pow2(n):
    """2.0 ** n for an integral float n in [-1022, 1023], written straight into the exponent
    field: a shift and an add that vectorise (a chain of selects cost 30 operations)."""
    return _bits_as_float((np.int64(n) + 1023) << 52)


@jit(inline="always")
def fast_tanh(v):
    """tanh(v) = (1 - e) / (1 + e), e = exp(-2|v|), with exp written as branch-free
    arithmetic (Cody-Waite range reduction, degree-13 Taylor polynomial, the power of two
    set in the exponent bits) so that LLVM vectorises the loops calling it; libm's tanh is a
    scalar call and was the simulator's hottest line. Within 3e-16 of numpy's tanh."""
    a = min(abs(v), 20.0)  # tanh(20) is 1.0 in float64
    x = -2.0 * a
    nf = np.floor(x * _INV_LN2 + 0.5)
    r = (x - nf * _LN2_HI) - nf * _LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    e = p * exact_pow2(nf)  # nf in [-58, 0]
    z = a * a  # near 0, (1 - e) cancels: the Taylor series keeps the relative accuracy
    small = a * (1.0 + z * (-1.0 / 3.0 + z * (2.0 / 15.0 + z * (-17.0 / 315.0))))
    t = small if a < 0.01 else (1.0 - e) / (1.0 + e)
    return math.copysign(t, v)


_PIO2_1 = 1.57079632673412561417e00  # pi/2 split in three for exact range reduction
_PIO2_2 = 6.07710050650619224932e-11
_PIO2_3 = 2.02226624879595063154e-21
_TWO_OVER_PI = 6.36619772367581382433e-01


@jit(inline="always")
def fast_sincos(x):
    """(sin x, cos x): x = k pi/2 + r with |r| <= pi/4, Taylor polynomials to r^15 / r^16
    (truncation below 1e-16 there), then the quadrant k mod 4 picks and signs them."""
    k = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    ps = -1.0 / 1307674368000.0
    ps = ps * z + 1.0 / 6227020800.0
    ps = ps * z - 1.0 / 39916800.0
    ps = ps * z + 1.0 / 362880.0
    ps = ps * z - 1.0 / 5040.0
    ps = ps * z + 1.0 / 120.0
    ps = ps * z - 1.0 / 6.0
    sin_r = r + r * z * ps
    pc = 1.0 / 20922789888000.0
    pc = pc * z - 1.0 / 87178291200.0
    pc = pc * z + 1.0 / 479001600.0
    pc = pc * z - 1.0 / 3628800.0
    pc = pc * z + 1.0 / 40320.0
    pc = pc * z - 1.0 / 720.0
    pc = pc * z + 1.0 / 24.0
    pc = pc * z - 0.5
    cos_r = 1.0 + z * pc
    q = k - 4.0 * np.floor(k * 0.25)  # 0, 1, 2, 3
    swap = (q == 1.0) | (q == 3.0)
    s = cos_r if swap else sin_r
    c = sin_r if swap else cos_r
    s = -s if q >= 2.0 else s
    c = -c if (q == 1.0) | (q == 2.0) else c
    return s, c
