"""The numba vector / streaming store intrinsics write exactly the elements plain indexing writes."""

import re

import numba
import numpy as np
import pytest

from conventions.kernels.stores import store2, store2_stream, store4, store4_stream, store_fence


@numba.njit
def _write_rows(out, vals, j, stream):
    # row k gets vals[k, 0:6] at columns j..j+3 (4-wide) and j+4..j+5 (2-wide)
    for k in range(out.shape[0]):
        if stream:
            store4_stream(out, k, j, vals[k, 0], vals[k, 1], vals[k, 2], vals[k, 3])
            store2_stream(out, k, j + 4, vals[k, 4], vals[k, 5])
        else:
            store4(out, k, j, vals[k, 0], vals[k, 1], vals[k, 2], vals[k, 3])
            store2(out, k, j + 4, vals[k, 4], vals[k, 5])
    store_fence()


@pytest.mark.parametrize("stream", [False, True])
@pytest.mark.parametrize("j", [0, 1, 3])  # 16-, 8- and 24-byte offsets: unaligned vectors
def test_vector_stores_equal_elementwise_assignment(stream, j):
    rng = np.random.default_rng(0)
    vals = rng.normal(size=(37, 6))
    got = np.full((37, 11), -7.0)
    _write_rows(got, vals, j, stream)
    want = np.full((37, 11), -7.0)
    want[:, j:j + 6] = vals
    np.testing.assert_array_equal(got, want, err_msg=f"stream={stream} j={j}")


def test_non_float64_or_non_2d_arrays_are_refused_at_compile_time():
    @numba.njit
    def bad(a):
        store2(a, 0, 0, 1.0, 2.0)

    with pytest.raises(TypeError, match=r"C-contiguous 2-D float64 array, got array\(float32, 2d, C\)"):
        bad(np.zeros((2, 2), np.float32))


@numba.njit
def _write_plain(out, v):
    store4(out, 0, 0, v, v, v, v)
    store2(out, 0, 4, v, v)


@numba.njit
def _write_stream(out, v):
    store4_stream(out, 0, 0, v, v, v, v)
    store2_stream(out, 0, 4, v, v)
    store_fence()


@pytest.mark.parametrize("write, instructions, count", [
    (_write_plain, {"vmovupd", "vmovups"}, 2),  # one vector store each (LLVM may spell it ps)
    (_write_stream, {"movntiq"}, 6),  # non-temporal at 8-byte alignment: one movnti per element
])
def test_stores_compile_to_what_the_module_says(write, instructions, count):
    out = np.zeros((2, 6))
    write(out, 2.5)
    assert np.all(out[0] == 2.5) and np.all(out[1] == 0.0)
    asm = write.inspect_asm(write.signatures[0])
    stores = re.findall(r"^\s+(v?mov\w*)\s+%\w+, -?\d*\((?!%rsp)%\w+\)", asm, re.M)  # into the array
    assert len(stores) == count and set(stores) <= instructions, stores
