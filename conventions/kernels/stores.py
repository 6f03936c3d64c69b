"""Vector and streaming (non-temporal) stores for the numba kernels.

The batched Jacobian writes 160 bytes per observation into three row-major outputs (xy, A, B).
Element by element that is 20 scalar stores per observation, and with outputs larger than the
caches every store first reads its cache line (write-allocate). LLVM has both remedies (vector
stores, and stores tagged ``!nontemporal``, LLVM LangRef "store" instruction, which write a line
without reading it first and bypass the caches); numba exposes neither, so they are written here
as numba intrinsics:

- ``store4(a, i, j, v0, v1, v2, v3)`` / ``store2(...)``: write ``a[i, j:j + 4]`` (``j:j + 2``) of a
  C-contiguous 2-D float64 array as one ``<4 x double>`` (``<2 x double>``) store, any alignment
  (``vmovupd``).
- ``store4_stream`` / ``store2_stream``: the same values, non-temporal, any alignment. x86 has no
  unaligned non-temporal vector store, so LLVM writes an 8-byte-aligned non-temporal vector as
  one scalar ``movnti`` per element; that is what these compile to (the vector buys nothing).
- ``store_fence()``: a sequentially consistent ``fence``. Non-temporal stores are weakly ordered
  on x86; a thread that wrote with them must fence before another thread reads the data (the
  kernel fences at the end of each of its work units).

:func:`store_vector` is the code generator the block stores of :mod:`.simd` share; with
``align=16`` and ``nontemporal`` it emits ``movntpd`` / ``vmovntpd``, which fault on an address
that is not 16-byte aligned: the caller must guarantee the alignment.

No bounds are checked (the kernels index within their own loops); the element pointer is
computed by numba's own ``get_item_pointer`` so strides and layout follow the array type.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic

__all__ = ["check_2d", "store2", "store2_stream", "store4", "store4_stream", "store_fence", "store_vector"]


def store_vector(builder, value, ptr, nontemporal: bool, align: int = 8) -> None:
    """Emit ``*ptr = value`` (a vector or a double) with the alignment ``align`` (bytes) promised
    to LLVM, tagged ``!nontemporal`` if asked. ``align`` larger than 8 is a promise about the
    address at run time, not a check."""
    st = builder.store(value, builder.bitcast(ptr, value.type.as_pointer()), align=align)
    if nontemporal:
        st.set_metadata("nontemporal", builder.module.add_metadata([ir.IntType(32)(1)]))


def _store_codegen(width: int, nontemporal: bool):
    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1], args[2]], wraparound=False)
        vty = ir.VectorType(ir.DoubleType(), width)
        vec = ir.Constant(vty, ir.Undefined)
        for n in range(width):
            val = context.cast(builder, args[3 + n], signature.args[3 + n], types.float64)
            vec = builder.insert_element(vec, val, ir.IntType(32)(n))
        store_vector(builder, vec, ptr, nontemporal)
        return context.get_dummy_value()

    return codegen


def check_2d(arr, what: str = "vector stores need") -> None:
    """TypeError unless ``arr`` is a C-contiguous 2-D float64 array type (at compile time)."""
    if not (isinstance(arr, types.Array) and arr.ndim == 2 and arr.dtype == types.float64 and arr.layout == "C"):
        raise TypeError(f"{what} a C-contiguous 2-D float64 array, got {arr}")


@intrinsic
def store4(typingctx, arr, i, j, v0, v1, v2, v3):
    """``arr[i, j:j + 4] = v0, v1, v2, v3`` as one vector store."""
    check_2d(arr)
    return types.void(arr, i, j, v0, v1, v2, v3), _store_codegen(4, False)


@intrinsic
def store4_stream(typingctx, arr, i, j, v0, v1, v2, v3):
    """``arr[i, j:j + 4] = v0, v1, v2, v3``, non-temporal (four ``movnti``)."""
    check_2d(arr)
    return types.void(arr, i, j, v0, v1, v2, v3), _store_codegen(4, True)


@intrinsic
def store2(typingctx, arr, i, j, v0, v1):
    """``arr[i, j:j + 2] = v0, v1`` as one vector store."""
    check_2d(arr)
    return types.void(arr, i, j, v0, v1), _store_codegen(2, False)


@intrinsic
def store2_stream(typingctx, arr, i, j, v0, v1):
    """``arr[i, j:j + 2] = v0, v1``, non-temporal (two ``movnti``)."""
    check_2d(arr)
    return types.void(arr, i, j, v0, v1), _store_codegen(2, True)


@intrinsic
def store_fence(typingctx):
    """A sequentially consistent fence (orders this thread's non-temporal stores)."""

    def codegen(context, builder, signature, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen
