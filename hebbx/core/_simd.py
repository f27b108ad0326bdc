"""Four float64 lanes as one value (LLVM's <4 x double>), for loops numba's vectoriser skips.

The network's loops run over a world's robots (20 in evolution): LLVM vectorised them only
behind runtime alias checks and a remainder loop, which for 20 elements cost more than the
arithmetic, so they were scalar in effect. A block of 4 robots held in one value keeps the
sums and the ABCD terms in registers with no checks; the all-pairs neighbour search keeps 4
robots' running minima so. 256 bits: AVX2, and what LLVM prefers on AVX-512 parts too.

Each lane is computed with exactly the IR the scalar loop emits (fmul and fadd with the
"contract" flag, in the same order), so LLVM fuses the same products into FMAs and the bits
are the scalar code's. `vload` / `vstore` take a C-contiguous float64 array and the flat
index of the first of 4 consecutive elements; they do no bounds checks.
"""

from __future__ import annotations

from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, models, register_model

LANES = 4
_VEC = ir.VectorType(ir.DoubleType(), LANES)


_MASK = ir.VectorType(ir.IntType(1), LANES)


class Vec4Type(types.Type):
    def __init__(self):
        super().__init__(name="Vec4")


class Mask4Type(types.Type):
    def __init__(self):
        super().__init__(name="Mask4")


vec4 = Vec4Type()
mask4 = Mask4Type()


@register_model(Vec4Type)
class _Vec4Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VEC)


@register_model(Mask4Type)
class _Mask4Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _MASK)


def _float_array(t):
    return isinstance(t, types.Array) and t.dtype == types.float64 and t.layout == "C"


def _lanes_at(context, builder, arr_type, arr, index):
    data = context.make_array(arr_type)(context, builder, arr).data
    return builder.bitcast(builder.gep(data, [index]), _VEC.as_pointer())


@intrinsic
def vload(typingctx, arr, index):
    """arr.flat[index : index + 4] as one value."""
    if not (_float_array(arr) and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(_lanes_at(context, builder, sig.args[0], *args), align=8)

    return vec4(arr, index), codegen


@intrinsic
def vstore(typingctx, arr, index, v):
    """arr.flat[index : index + 4] = v."""
    if not (_float_array(arr) and isinstance(index, types.Integer) and v == vec4):
        return None

    def codegen(context, builder, sig, args):
        ptr = _lanes_at(context, builder, sig.args[0], args[0], args[1])
        builder.store(args[2], ptr, align=8)
        return context.get_dummy_value()

    return types.none(arr, index, v), codegen


def _splat(builder, x):
    v = ir.Constant(_VEC, ir.Undefined)
    for lane in range(LANES):
        v = builder.insert_element(v, x, ir.Constant(ir.IntType(32), lane))
    return v


@intrinsic
def vsplat(typingctx, x):
    """x in every lane."""
    if not isinstance(x, types.Float):
        return None

    def codegen(context, builder, sig, args):
        return _splat(builder, args[0])

    return vec4(types.float64), codegen


def _lanewise(arg, result, emit):
    """An intrinsic of two `arg` values giving a `result`, its IR from emit(builder, a, b)."""

    def typer(typingctx, a, b):
        if not (a == arg and b == arg):
            return None

        def codegen(context, builder, sig, args):
            return emit(builder, args[0], args[1])

        return result(arg, arg), codegen

    return intrinsic(typer)


def _contract(name):
    def emit(builder, a, b):
        instr = getattr(builder, name)(a, b)
        instr.flags.append("contract")  # as numba's fastmath={"contract"} marks scalars
        return instr

    return emit


def _ordered(op):  # numba's float comparisons
    return lambda builder, a, b: builder.fcmp_ordered(op, a, b)


vadd = _lanewise(vec4, vec4, _contract("fadd"))
vsub = _lanewise(vec4, vec4, _contract("fsub"))
vmul = _lanewise(vec4, vec4, _contract("fmul"))
vlt = _lanewise(vec4, mask4, _ordered("<"))
vle = _lanewise(vec4, mask4, _ordered("<="))
veq = _lanewise(vec4, mask4, _ordered("=="))
mand = _lanewise(mask4, mask4, lambda builder, a, b: builder.and_(a, b))
mor = _lanewise(mask4, mask4, lambda builder, a, b: builder.or_(a, b))


@intrinsic
def vneg(typingctx, a):
    """-a, emitted as numba negates a float (-0.0 - a)."""
    if a != vec4:
        return None

    def codegen(context, builder, sig, args):
        return _contract("fsub")(builder, ir.Constant(_VEC, [-0.0] * LANES), args[0])

    return vec4(vec4), codegen


@intrinsic
def mnot(typingctx, m):
    if m != mask4:
        return None

    def codegen(context, builder, sig, args):
        return builder.not_(args[0])

    return mask4(mask4), codegen


@intrinsic
def vmake(typingctx, a, b, c, d):
    """(a, b, c, d) as one value."""
    if not all(isinstance(t, types.Float) for t in (a, b, c, d)):
        return None

    def codegen(context, builder, sig, args):
        v = ir.Constant(_VEC, ir.Undefined)
        for lane in range(LANES):
            v = builder.insert_element(v, args[lane], ir.Constant(ir.IntType(32), lane))
        return v

    return vec4(types.float64, types.float64, types.float64, types.float64), codegen


@intrinsic
def vramp(typingctx, x):
    """(x, x + 1, x + 2, x + 3): lane numbers, exact for integral x below 2**53."""
    if not isinstance(x, types.Float):
        return None

    def codegen(context, builder, sig, args):
        lanes = ir.Constant(_VEC, [float(k) for k in range(LANES)])
        return builder.fadd(_splat(builder, args[0]), lanes)

    return vec4(types.float64), codegen


@intrinsic
def vselect(typingctx, m, a, b):
    """a where m, else b, lane by lane."""
    if not (m == mask4 and a == vec4 and b == vec4):
        return None

    def codegen(context, builder, sig, args):
        return builder.select(args[0], args[1], args[2])

    return vec4(mask4, vec4, vec4), codegen


@intrinsic
def vlane(typingctx, v, lane):
    """Lane `lane` of v as a float."""
    if not (v == vec4 and isinstance(lane, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return builder.extract_element(args[0], args[1])

    return types.float64(vec4, lane), codegen
