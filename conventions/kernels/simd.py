"""A four-lane float64 vector type for the numba kernels (explicit SIMD).

The batched Jacobian evaluates four observations of one camera at once. LLVM's loop vectoriser
can do that arithmetic only in loops that keep every intermediate in scratch arrays, and those
scratch stores queue in the core's in-order store buffer behind the kernel's non-temporal
output stores: the arithmetic then waits while the outputs drain to memory. With every
intermediate in registers, the arithmetic runs while the stores drain. Numba has no SIMD type,
so this module adds one (``f64x4``, an LLVM ``<4 x double>``) with the few operations the
kernel needs:

- ``v4load(a, i)``: ``a[i:i + 4]`` of a 1-D C-contiguous float64 array, one load;
- ``v4gather3(a, i0, i1, i2, i3)``: the x, y and z vectors of four points stored at flat
  offsets i0..i3 (each ``a[i:i + 3]``);
- ``prefetch(a, i)``: a hint to bring ``a[i]``'s cache line into the caches (no effect on values);
- ``+ - * /`` between two vectors, or a vector and a number (put in all four lanes), and unary
  ``-``: lane-wise IEEE operations, exactly the scalar ones (no reassociation, no contraction
  into fused multiply-adds), so a lane holds what the scalar expression gives;
- ``v4mask_not_negative(v)``: a 4-bit mask of the lanes where ``not (v < 0)`` (NaN included);
- ``v4store_block(kind, a, k, cols)``: ``a[k + l, :m] = cols[0][l], ..., cols[m - 1][l]`` for
  l = 0..3, ``m = len(cols)``, row after row in address order, so each cache line is completed
  by consecutive stores. ``kind`` is a compile-time string: ``"plain"`` transposes the four rows
  in registers (4 x 4 blocks, then pairs, then singles) and writes them with unaligned vector
  stores (``vmovupd``); ``"stream16"`` does the same transposes and writes non-temporal
  ``movntpd`` / ``vmovntpd`` (16 bytes each), which fault on an address that is not 16-byte
  aligned: the caller guarantees that ``a`` starts on 16 bytes and that its rows are a multiple
  of 16 bytes long; ``"stream"`` writes non-temporal at any alignment, one ``movnti`` per
  element taken straight from its lane (a scalar store needs no transposes).

No bounds are checked (the kernel indexes within its own loops). On targets without 256-bit
vectors LLVM splits the type into narrower registers, with the same results.
"""

from __future__ import annotations

import operator

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic, models, overload, register_model

from .stores import check_2d, store_vector

__all__ = [
    "BLOCK_KINDS", "f64x4", "prefetch", "v4gather3", "v4load", "v4mask_not_negative", "v4store_block",
]

_VTY = ir.VectorType(ir.DoubleType(), 4)
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)


class F64x4(types.Type):
    """Numba type of a ``<4 x double>`` value (exists only inside compiled code)."""

    def __init__(self):
        super().__init__(name="f64x4")


f64x4 = F64x4()


@register_model(F64x4)
class _F64x4Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VTY)


def _splat(builder, value):
    vec = builder.insert_element(ir.Constant(_VTY, ir.Undefined), value, _I32(0))
    return builder.shuffle_vector(vec, ir.Constant(_VTY, ir.Undefined), ir.Constant(ir.VectorType(_I32, 4), [0] * 4))


def _as_vector(context, builder, ty, value):
    if isinstance(ty, F64x4):
        return value
    return _splat(builder, context.cast(builder, value, ty, types.float64))


def _is_scalar(ty):
    return isinstance(ty, (types.Float, types.Integer))


def _binary(op_name):
    @intrinsic
    def vop(typingctx, a, b):
        if not ((isinstance(a, F64x4) and (isinstance(b, F64x4) or _is_scalar(b)))
                or (_is_scalar(a) and isinstance(b, F64x4))):
            return None

        def codegen(context, builder, signature, args):
            x = _as_vector(context, builder, signature.args[0], args[0])
            y = _as_vector(context, builder, signature.args[1], args[1])
            return getattr(builder, op_name)(x, y)

        return f64x4(a, b), codegen

    return vop


_v4add, _v4sub, _v4mul, _v4div = (_binary(n) for n in ("fadd", "fsub", "fmul", "fdiv"))


def _register_operator(op, vop):
    @overload(op)
    def _ov(a, b):
        if isinstance(a, F64x4) or isinstance(b, F64x4):
            return lambda a, b: vop(a, b)
        return None


for _op, _vop in ((operator.add, _v4add), (operator.sub, _v4sub), (operator.mul, _v4mul), (operator.truediv, _v4div)):
    _register_operator(_op, _vop)


@intrinsic
def _v4neg(typingctx, a):
    if not isinstance(a, F64x4):
        return None

    def codegen(context, builder, signature, args):
        return builder.fneg(args[0])

    return f64x4(a), codegen


@overload(operator.neg)
def _ov_neg(a):
    if isinstance(a, F64x4):
        return lambda a: _v4neg(a)
    return None


def _element_pointer(context, builder, aryty, aryval, indices):
    """Pointer to ``a[indices]`` (numba's own indexing: strides and layout from the type)."""
    ary = context.make_array(aryty)(context, builder, aryval)
    return cgutils.get_item_pointer(context, builder, aryty, ary, indices, wraparound=False)


def _check_1d(arr):
    if not (isinstance(arr, types.Array) and arr.ndim == 1 and arr.dtype == types.float64 and arr.layout == "C"):
        raise TypeError(f"needs a C-contiguous 1-D float64 array, got {arr}")


@intrinsic
def v4load(typingctx, arr, i):
    """``arr[i:i + 4]`` as one (unaligned) vector load."""
    _check_1d(arr)

    def codegen(context, builder, signature, args):
        ptr = _element_pointer(context, builder, signature.args[0], args[0], [args[1]])
        return builder.load(builder.bitcast(ptr, _VTY.as_pointer()), align=8)

    return f64x4(arr, i), codegen


@intrinsic
def v4gather3(typingctx, arr, i0, i1, i2, i3):
    """``(x, y, z)``: three vectors of the four points stored at ``a[i:i + 3]`` for i = i0..i3
    (flat offsets into a 1-D array, e.g. ``3 j`` in the flat view of an ``(n, 3)`` array):
    twelve scalar loads put into lanes."""
    _check_1d(arr)

    def codegen(context, builder, signature, args):
        vecs = [ir.Constant(_VTY, ir.Undefined)] * 3
        for lane, off in enumerate(args[1:5]):
            for c in range(3):
                idx = builder.add(off, ir.Constant(off.type, c))
                ptr = _element_pointer(context, builder, signature.args[0], args[0], [idx])
                vecs[c] = builder.insert_element(vecs[c], builder.load(ptr), _I32(lane))
        return context.make_tuple(builder, signature.return_type, vecs)

    return types.UniTuple(f64x4, 3)(arr, i0, i1, i2, i3), codegen


@intrinsic
def prefetch(typingctx, arr, i):
    """A hint to bring the cache line of ``a[i]`` (1-D float64, ``i`` within it as for a load) into
    the caches (``llvm.prefetch``: read, high locality); no effect on any value."""
    _check_1d(arr)

    def codegen(context, builder, signature, args):
        ptr = _element_pointer(context, builder, signature.args[0], args[0], [args[1]])
        i8p = ir.IntType(8).as_pointer()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, _I32, _I32, _I32]),
                                            "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(ptr, i8p), _I32(0), _I32(3), _I32(1)])
        return context.get_dummy_value()

    return types.void(arr, i), codegen


@intrinsic
def v4mask_not_negative(typingctx, v):
    """Bit l set where ``not (v[l] < 0)``: lane l is zero, positive or NaN."""
    if not isinstance(v, F64x4):
        raise TypeError(f"v4mask_not_negative needs an f64x4, got {v}")

    def codegen(context, builder, signature, args):
        cmp = builder.fcmp_unordered(">=", args[0], ir.Constant(_VTY, [0.0] * 4))  # uge: true for NaN
        return builder.zext(builder.bitcast(cmp, ir.IntType(4)), ir.IntType(64))

    return types.int64(v), codegen


def _shuffle(builder, a, b, mask):
    return builder.shuffle_vector(a, b, ir.Constant(ir.VectorType(_I32, len(mask)), mask))


def _transposed_rows(builder, cols):
    """Per lane (row), the ``(column, vector)`` pieces of that row in address order: 4 x 4 blocks
    transposed with two rounds of shuffles, then a pair, then a single."""
    m = len(cols)
    rows = [[] for _ in range(4)]
    g = 0
    while g + 4 <= m:
        a0, a1, a2, a3 = cols[g:g + 4]
        t0 = _shuffle(builder, a0, a1, [0, 4, 2, 6])
        t1 = _shuffle(builder, a0, a1, [1, 5, 3, 7])
        t2 = _shuffle(builder, a2, a3, [0, 4, 2, 6])
        t3 = _shuffle(builder, a2, a3, [1, 5, 3, 7])
        for lane, (x, y, lo) in enumerate(((t0, t2, True), (t1, t3, True), (t0, t2, False), (t1, t3, False))):
            rows[lane].append((g, _shuffle(builder, x, y, [0, 1, 4, 5] if lo else [2, 3, 6, 7])))
        g += 4
    if g + 2 <= m:
        for lane in range(4):
            rows[lane].append((g, _shuffle(builder, cols[g], cols[g + 1], [lane, 4 + lane])))
        g += 2
    if g < m:
        for lane in range(4):
            rows[lane].append((g, builder.extract_element(cols[g], _I32(lane))))
    return rows


def _lane_rows(builder, cols):
    """Per lane (row), every element as its own ``(column, i64)`` piece: no shuffles. The bits
    are stored as an integer because x86 has a non-temporal store from an integer register
    (``movnti``) and none for a lone double (LLVM drops the hint on a double store)."""
    return [[(j, builder.bitcast(builder.extract_element(col, _I32(lane)), _I64)) for j, col in enumerate(cols)]
            for lane in range(4)]


#: per kind of block store (:func:`v4store_block`): (pieces of each row, non-temporal,
#: alignment promised to LLVM)
_BLOCK_KINDS = {
    "plain": (_transposed_rows, False, 8),
    "stream16": (_transposed_rows, True, 16),
    "stream": (_lane_rows, True, 8),
}
BLOCK_KINDS = tuple(_BLOCK_KINDS)


def _block_codegen(kind):
    pieces, nontemporal, align = _BLOCK_KINDS[kind]

    def codegen(context, builder, signature, args):
        _, aryty, _, colsty = signature.args
        ary, k, packed = args[1:]
        cols = cgutils.unpack_tuple(builder, packed, len(colsty))
        for lane, row in enumerate(pieces(builder, cols)):
            kk = builder.add(k, ir.Constant(k.type, lane))
            for j, value in row:
                ptr = _element_pointer(context, builder, aryty, ary, [kk, ir.Constant(k.type, j)])
                if nontemporal and not isinstance(value.type, (ir.VectorType, ir.IntType)):
                    value = builder.bitcast(value, _I64)  # a lone double: movnti (see _lane_rows)
                store_vector(builder, value, ptr, nontemporal, align if isinstance(value.type, ir.VectorType) else 8)
        return context.get_dummy_value()

    return codegen


@intrinsic(prefer_literal=True)  # type `kind` as its literal first
def v4store_block(typingctx, kind, arr, k, cols):
    """``a[k + l, :m] = cols[0][l], ..., cols[m - 1][l]`` for l = 0..3 (``m = len(cols)``, at most
    the row width), row after row in address order (each cache line is completed by consecutive
    stores). ``kind``, a compile-time string (a literal, or a constant a compiled closure holds),
    picks the instructions:

    - ``"plain"``: transposed in registers, unaligned vector stores (``vmovupd``);
    - ``"stream16"``: transposed in registers, non-temporal ``movntpd`` / ``vmovntpd`` (a lone
      last column ``movnti``): ``a`` must start on 16 bytes and have rows of an even number of
      columns (the caller checks; a misaligned address faults);
    - ``"stream"``: non-temporal at any alignment, one ``movnti`` per element, no transposes.
    """
    if not (isinstance(kind, types.StringLiteral) and kind.literal_value in _BLOCK_KINDS):
        raise TypeError(f"v4store_block needs a literal kind, one of {sorted(_BLOCK_KINDS)}, got {kind}")
    check_2d(arr, "v4store_block needs")
    if not (isinstance(cols, types.UniTuple) and isinstance(cols.dtype, F64x4)):
        raise TypeError(f"v4store_block needs a tuple of f64x4 columns, got {cols}")
    return types.void(kind, arr, k, cols), _block_codegen(kind.literal_value)
