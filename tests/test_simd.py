"""The f64x4 vector type (conventions.kernels.simd): each lane does what NumPy's scalar IEEE arithmetic
does, and the transposing block store writes exactly what element-wise assignment writes."""

import re

import numba
import numpy as np
import pytest

from conventions.kernels.simd import prefetch, v4gather3, v4load, v4mask_not_negative, v4store_block
from conventions.kernels.stores import store_fence


@numba.njit
def _arithmetic(a, b, out):
    x = v4load(a, 0)
    y = v4load(b, 1)  # an unaligned load (8 bytes in)
    cols = (x + y, x - y, x * y, x / y, -x, 2.5 * x, x - 3, 7.0 / y, y + 1.5, x * 0.1 - y / 3.0)
    v4store_block("plain", out, 0, cols)


def test_lanes_are_the_scalar_ieee_operations():
    rng = np.random.default_rng(0)
    a = rng.normal(size=4) * 1e3
    b = np.r_[0.0, rng.normal(size=3), 0.0]
    b[2] = 0.0  # x / 0 and 7 / 0: inf, as numpy gives
    got = np.empty((4, 10))
    _arithmetic(a, b, got)
    x, y = a, b[1:5]
    with np.errstate(divide="ignore"):
        want = np.c_[x + y, x - y, x * y, x / y, -x, 2.5 * x, x - 3, 7.0 / y, y + 1.5, x * 0.1 - y / 3.0]
    np.testing.assert_array_equal(got, want)


@numba.njit
def _gather(pts, idx, out):
    flat = pts.reshape(-1)
    for k in range(idx.size):
        prefetch(flat, 3 * idx[k])  # a hint only: the values below must not change
    x, y, z = v4gather3(flat, 3 * idx[0], 3 * idx[1], 3 * idx[2], 3 * idx[3])
    v4store_block("plain", out, 0, (x, y, z))


def test_gather3_puts_four_points_into_lanes():
    pts = np.random.default_rng(3).normal(size=(9, 3))
    idx = np.array([7, 0, 7, 4])  # repeated and unordered points
    got = np.empty((4, 3))
    _gather(pts, idx, got)
    np.testing.assert_array_equal(got, pts[idx])


@numba.njit
def _mask(a):
    return v4mask_not_negative(v4load(a, 0))


@pytest.mark.parametrize("values, bits", [
    ([-1.0, -2.0, -1e-300, -np.inf], 0b0000),
    ([0.0, -1.0, -1.0, -1.0], 0b0001),
    ([-1.0, np.nan, -1.0, 3.0], 0b1010),
    ([-0.0, -1.0, np.inf, -1.0], 0b0101),  # -0.0 < 0 is false
])
def test_not_negative_mask_flags_zero_positive_and_nan_lanes(values, bits):
    a = np.array(values)
    assert _mask(a) == bits == sum(1 << i for i in range(4) if not a[i] < 0)


def _make_writer(m, kind):
    """A jitted ``write(out, src, k)``: the block store of m columns, column c = src[4c:4c + 4]
    (numba builds tuples of compile-time length only: one source per width)."""
    src = "\n".join([
        "def write(out, src, k):",
        "    cols = (" + ", ".join(f"v4load(src, {4 * c})" for c in range(m)) + ",)",
        f"    v4store_block({kind!r}, out, k, cols)",
        "    store_fence()",
    ])
    env = {"v4load": v4load, "v4store_block": v4store_block, "store_fence": store_fence}
    exec(src, env)
    return numba.njit(env["write"])


def _line_buffer(n, offset):
    """n float64 (-7.0) starting ``offset`` elements past a 64-byte line, and the whole buffer."""
    raw = np.full(n + 8 + offset, -7.0)
    start = (-raw.ctypes.data % 64) // 8
    return raw[start + offset:start + offset + n], raw[start:start + offset]


@pytest.mark.parametrize("stream", [False, True])
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 6, 7, 12, 14])
@pytest.mark.parametrize("offset", [0, 1, 2])  # 0, 8 and 16 bytes past the buffer's start
def test_block_store_equals_elementwise_assignment(stream, m, offset):
    # "stream": the non-temporal form for any alignment (movnti)
    rng = np.random.default_rng(m)
    src = rng.normal(size=4 * m)  # column c = src[4c:4c + 4], lane l = row k + l
    width = m + 3
    raw = np.full(offset + 9 * width, -7.0)
    out = raw[offset:].reshape(9, width)
    write = _make_writer(m, "stream" if stream else "plain")
    write(out, src, 3)
    want = np.full((9, width), -7.0)
    want[3:7, :m] = src.reshape(m, 4).T
    np.testing.assert_array_equal(out, want, err_msg=f"m={m} stream={stream} offset={offset}")
    assert np.all(raw[:offset] == -7.0)


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 6, 7, 12, 14])
@pytest.mark.parametrize("offset", [0, 2, 6])  # 0, 16 and 48 bytes past a cache line
@pytest.mark.parametrize("pad", [0, 2])  # rows of m, m + 1 (even) or m + 2, m + 3 columns
def test_aligned_streaming_block_store_equals_elementwise_assignment(m, offset, pad):
    # "stream16" (movntpd) needs a 16-byte aligned start and rows of an even number of columns
    rng = np.random.default_rng(100 + m)
    src = rng.normal(size=4 * m)
    width = m + pad + m % 2
    flat, before = _line_buffer(9 * width, offset)
    out = flat.reshape(9, width)
    assert out.ctypes.data % 16 == 0 and width % 2 == 0
    _make_writer(m, "stream16")(out, src, 3)
    want = np.full((9, width), -7.0)
    want[3:7, :m] = src.reshape(m, 4).T
    np.testing.assert_array_equal(out, want, err_msg=f"m={m} offset={offset} width={width}")
    assert np.all(before == -7.0)


def test_wrong_argument_types_are_refused_at_compile_time():
    @numba.njit
    def bad_load(a):
        return v4mask_not_negative(v4load(a, 0))

    with pytest.raises(TypeError, match=r"C-contiguous 1-D float64 array, got array\(float64, 2d, C\)"):
        bad_load(np.zeros((2, 4)))

    @numba.njit
    def bad_store(a, b):
        v4store_block("plain", a, 0, (1.0, 2.0))

    with pytest.raises(TypeError, match=r"tuple of f64x4 columns, got UniTuple\(float64 x 2\)"):
        bad_store(np.zeros((4, 2)), np.zeros(4))

    @numba.njit
    def bad_kind(a, src):
        v4store_block("streaming", a, 0, (v4load(src, 0),))

    with pytest.raises(TypeError, match=r"literal kind, one of \['plain', 'stream', 'stream16'\], got "
                                        r"Literal\[str\]\(streaming\)"):
        bad_kind(np.zeros((4, 2)), np.zeros(4))


@pytest.mark.parametrize("kind, instructions, count", [
    ("plain", {"vmovupd", "vmovups"}, 8),  # per row one 32- and one 16-byte unaligned store
    ("stream16", {"vmovntpd", "vmovntps"}, 12),  # per row three 16-byte aligned non-temporal
    ("stream", {"movntiq"}, 24),  # per row six 8-byte non-temporal
])  # (LLVM spells some double moves with the shorter ps encoding: the same bytes move)
def test_each_block_store_kind_compiles_to_its_instructions(kind, instructions, count):
    # the machine code of the three kinds: what kernels/jacobian.py and docs/architecture.md say
    write = _make_writer(6, kind)  # B's six columns: a 4 x 4 block and a pair
    out, _ = _line_buffer(9 * 6, 0)
    write(out.reshape(9, 6), np.arange(24.0), 4)
    asm = write.inspect_asm(write.signatures[0])
    # stores into the array (register to memory, not the stack frame's %rsp)
    stores = re.findall(r"^\s+(v?mov\w*)\s+%\w+, -?\d*\((?!%rsp)%\w+,%\w+,8\)", asm, re.M)
    assert len(stores) == count, (kind, stores)
    assert set(stores) <= instructions, (kind, stores)
