"""The numba vector / streaming store intrinsics write exactly the elements plain indexing writes."""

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
