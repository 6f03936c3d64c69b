"""The fused Jacobian kernel: the compiled twin of ``matrix_model._observation_blocks_numpy``.

One pass over the observations computes, per observation, the reduced image coordinates, A
(d(x, y)/d(exterior)) and B (d(x, y)/d(X, Y, Z)) from a per-camera table that
``matrix_model.jacobians_batch`` builds with NumPy (M, dM_dparams in the centred form). The
tests compare every variant with the NumPy reference for every rotation system and layout, and
check the stores each variant compiles to (tests/test_matrix_model.py).

Variants (:func:`observation_blocks` picks one from its arguments), each a ``numba.njit`` of
the one Python function that :func:`_compile` closes over its store kind (numba compiles a
closure's values as constants, so the unused branches are not in the machine code):

- ``"plain"``: the four-observation groups transposed in registers and written with vector
  stores (``vmovupd``); serial and parallel;
- ``"stream16"``: the same transposes, written with non-temporal ``movntpd`` / ``vmovntpd``,
  which skip reading the lines they overwrite; needs xy, A and B to start on 16 bytes (every
  row is a multiple of 16 bytes: 2, 2 (3 + p) and 6 columns), checked before the call;
- ``"stream"``: non-temporal at any alignment: one scalar ``movnti`` per element, no transposes
  (for a caller's buffer that is not 16-byte aligned).
"""

from __future__ import annotations

import threading

import numba
import numpy as np

from .simd import BLOCK_KINDS, prefetch, v4gather3, v4mask_not_negative, v4store_block
from .stores import store_fence

__all__ = ["AHEAD", "CHUNK", "observation_blocks", "variant"]

#: observations per work unit (a numba thread's share is whole chunks)
CHUNK = 4096

#: observations by which the prefetch of the object points runs ahead of their use: far enough
#: for a miss to the last-level cache to be served in time, near enough for the lines to still
#: be in L1 (at 1e6 observations 16 to 64 gave the same, 256 was slower than no prefetch)
AHEAD = 32

@numba.njit(inline="always")
def _rotation_block(T, c, b):  # pragma: no cover - jitted
    """Nine entries of camera c's table row from column b: K R^T (b = 0) or one
    K dR^T/dtheta_q block (b = 9 + 9 q), row-major."""
    return (T[c, b], T[c, b + 1], T[c, b + 2], T[c, b + 3], T[c, b + 4], T[c, b + 5],
            T[c, b + 6], T[c, b + 7], T[c, b + 8])

@numba.njit(inline="always")
def _rotation_columns(N, d1, d2, d3, xr, yr, inv):  # pragma: no cover - jitted
    """eq 9 x eqs 11-13 for one rotation parameter: D_r = (K dR^T)[r, :] . (X - Xs), then
    ((D_0 - x D_2) / lambda, (D_1 - y D_2) / lambda); scalars or f64x4 lanes alike."""
    D0 = N[0] * d1 + N[1] * d2 + N[2] * d3
    D1 = N[3] * d1 + N[4] * d2 + N[5] * d3
    D2 = N[6] * d1 + N[7] * d2 + N[8] * d3
    return (D0 - xr * D2) * inv, (D1 - yr * D2) * inv

@numba.njit(inline="always")
def _projection(Mc, d1, d2, d3):  # pragma: no cover - jitted
    """eq 5 and eq 14 from K R^T (``Mc``, row-major) and X - Xs: lambda, 1/lambda, reduced
    x and y, and B's six entries (m_ri - xy_r m_3i) / lambda; scalars or f64x4 lanes alike."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = Mc
    U = m0 * d1 + m1 * d2 + m2 * d3
    V = m3 * d1 + m4 * d2 + m5 * d3
    L = m6 * d1 + m7 * d2 + m8 * d3
    inv = 1.0 / L
    xr = U * inv
    yr = V * inv
    return (L, inv, xr, yr, (m0 - xr * m6) * inv, (m1 - xr * m7) * inv, (m2 - xr * m8) * inv,
            (m3 - yr * m6) * inv, (m4 - yr * m7) * inv, (m5 - yr * m8) * inv)

@numba.njit(inline="always")
def _scalar_run(T, p, c, X, pt_idx, k0, k1, xy, A, B, bad, ch):  # pragma: no cover - jitted
    """Observations k0..k1-1 of camera c, one at a time (the scalar form of the kernel's
    arithmetic)."""
    P = 3 + p
    o = 9 + 9 * p
    Mc = _rotation_block(T, c, 0)
    for k in range(k0, k1):
        j = pt_idx[k]
        d1 = X[j, 0] - T[c, o]
        d2 = X[j, 1] - T[c, o + 1]
        d3 = X[j, 2] - T[c, o + 2]
        L, inv, xr, yr, b0, b1, b2, b3, b4, b5 = _projection(Mc, d1, d2, d3)
        if not L < 0.0 and bad[ch] < 0:
            bad[ch] = k
        xy[k, 0] = xr + T[c, o + 3]
        xy[k, 1] = yr + T[c, o + 4]
        B[k, 0], B[k, 1], B[k, 2], B[k, 3], B[k, 4], B[k, 5] = b0, b1, b2, b3, b4, b5
        A[k, 0], A[k, 1], A[k, 2] = -b0, -b1, -b2
        A[k, P], A[k, P + 1], A[k, P + 2] = -b3, -b4, -b5
        for q in range(p):
            A[k, 3 + q], A[k, P + 3 + q] = _rotation_columns(
                _rotation_block(T, c, 9 + 9 * q), d1, d2, d3, xr, yr, inv)


def _compile(stores: str, parallel: bool, cache: bool = True):
    """One compiled variant of the kernel: ``stores`` a kind of :func:`.simd.v4store_block`
    (the closure's string is a compile-time literal there), ``parallel`` the numba option. The
    closure holds only a string (numba's cache key includes the closure's values: they must
    pickle the same in every process), and its qualified name names the variant, which keeps
    the on-disk caches apart (``cache=False``: compiled afresh, whose machine code numba can
    show; it shows none for code loaded from its cache). error_model="numpy": 1/lambda at lambda = 0 gives inf (that
    observation is reported through ``bad``) instead of raising."""
    if stores not in BLOCK_KINDS:
        raise ValueError(f"stores must be one of {BLOCK_KINDS}, got {stores!r}")
    stream = stores != "plain"

    def observation_blocks(T, p, X, cam_idx, pt_idx, xy, A, B):  # pragma: no cover - jitted
        """Fused eq 9 x eqs 10-13 and eq 14, the arithmetic of
        :func:`conventions.matrix_model._observation_blocks_numpy`.

        T ``(C, 9 + 9 p + 5)``: per camera K R^T (row-major), K dR^T/dtheta_q (q-major, each
        row-major), Xs, x0, y0 (see ``matrix_model._camera_table``). Writes xy ``(K, 2)``
        (principal point added), A ``(K, 2 (3 + p))``, B ``(K, 6)`` (row-major views of the
        (K, 2, n) outputs). Returns, per chunk, the first observation with lambda >= 0 (or NaN),
        -1 if none, and the first observation whose camera or point index is out of range, -1 if
        none (checked here, in the pass that reads them, rather than by separate reductions
        before the call). Parallel over chunks of ``CHUNK`` observations in the parallel variants.

        Per chunk: (1) check the index ranges; (2) per run of observations of one camera, the
        camera's constants are hoisted and four observations at a time, from a multiple of four
        on, are evaluated in registers (:mod:`.simd`: no intermediate goes through memory, so
        the arithmetic overlaps the draining of the stores) and written row after row in address
        order by :func:`.simd.v4store_block` of this variant's kind ``stores`` (with outputs
        starting on a cache line, each group writes whole lines). The object points are read
        where they are, prefetched ``AHEAD`` observations before their use: a prefetch retires
        at once, so the misses of the random access are in flight while the arithmetic and the
        stores go on (a separate gather pass into a buffer costs about a third of the kernel's
        time). The observations of a run before its first and after its last group, and every
        observation of a system with other than 3 or 4 parameters, take the scalar form
        (:func:`_scalar_run`, ordinary stores). Both forms evaluate the same expressions (:func:`_projection`, :func:`_rotation_columns`).
        """
        K = cam_idx.shape[0]
        nC = T.shape[0]
        nP = X.shape[0]
        P = 3 + p
        o = 9 + 9 * p
        nch = (K + CHUNK - 1) // CHUNK
        Xf = X.reshape(-1)  # (X, Y, Z) after (X, Y, Z)
        bad = np.full(nch, -1, np.int64)
        bad_index = np.full(nch, -1, np.int64)
        for ch in numba.prange(nch):
            s = ch * CHUNK
            e = min(s + CHUNK, K)
            for k in range(s, e):  # the index ranges, before any is used
                j = pt_idx[k]
                c = cam_idx[k]
                if j < 0 or j >= nP or c < 0 or c >= nC:
                    if bad_index[ch] < 0:
                        bad_index[ch] = k
                elif k < s + AHEAD:
                    prefetch(Xf, 3 * j)
                    prefetch(Xf, 3 * j + 2)
            if bad_index[ch] >= 0:
                continue
            a = s
            while a < e:
                c = cam_idx[a]
                r = a + 1
                while r < e and cam_idx[r] == c:
                    r += 1
                i = a
                if p == 3 or p == 4:
                    Mc = _rotation_block(T, c, 0)
                    N0 = _rotation_block(T, c, 9)
                    N1 = _rotation_block(T, c, 18)
                    N2 = _rotation_block(T, c, 27)
                    N3 = _rotation_block(T, c, 9 + 9 * (p - 1))  # p = 3: N2 again, unused
                    X0, X1, X2 = T[c, o], T[c, o + 1], T[c, o + 2]
                    px, py = T[c, o + 3], T[c, o + 4]
                    i = min((a + 3) & ~3, r)  # groups start at multiples of 4 (cache-line aligned rows)
                    _scalar_run(T, p, c, X, pt_idx, a, i, xy, A, B, bad, ch)
                    while i + 4 <= r:
                        if i + AHEAD + 4 <= e:  # the points of the group AHEAD observations on
                            for q in range(i + AHEAD, i + AHEAD + 4):
                                prefetch(Xf, 3 * pt_idx[q])
                                prefetch(Xf, 3 * pt_idx[q] + 2)  # a point may straddle two lines
                        Px, Py, Pz = v4gather3(Xf, 3 * pt_idx[i], 3 * pt_idx[i + 1], 3 * pt_idx[i + 2], 3 * pt_idx[i + 3])
                        d1 = Px - X0
                        d2 = Py - X1
                        d3 = Pz - X2
                        L, inv, xr, yr, b0, b1, b2, b3, b4, b5 = _projection(Mc, d1, d2, d3)
                        nonneg = v4mask_not_negative(L)
                        if nonneg != 0 and bad[ch] < 0:
                            lane = 0
                            while not (nonneg >> lane) & 1:
                                lane += 1
                            bad[ch] = i + lane
                        x0_, y0_ = _rotation_columns(N0, d1, d2, d3, xr, yr, inv)
                        x1_, y1_ = _rotation_columns(N1, d1, d2, d3, xr, yr, inv)
                        x2_, y2_ = _rotation_columns(N2, d1, d2, d3, xr, yr, inv)
                        # each output's rows of the four observations in address order
                        v4store_block(stores, xy, i, (xr + px, yr + py))
                        v4store_block(stores, B, i, (b0, b1, b2, b3, b4, b5))
                        if p == 3:  # A rows: -b_x (3), x rotation (p), -b_y (3), y rotation (p)
                            v4store_block(stores, A, i, (-b0, -b1, -b2, x0_, x1_, x2_, -b3, -b4, -b5, y0_, y1_, y2_))
                        else:
                            x3_, y3_ = _rotation_columns(N3, d1, d2, d3, xr, yr, inv)
                            v4store_block(stores, A, i, (-b0, -b1, -b2, x0_, x1_, x2_, x3_, -b3, -b4, -b5, y0_, y1_, y2_, y3_))
                        i += 4
                _scalar_run(T, p, c, X, pt_idx, i, r, xy, A, B, bad, ch)
                a = r
            if stream:
                store_fence()
        return bad, bad_index


    observation_blocks.__name__ = observation_blocks.__qualname__ = (
        f"observation_blocks_{stores}_{'parallel' if parallel else 'serial'}")
    return numba.njit(parallel=parallel, cache=cache, boundscheck=False, nogil=True, error_model="numpy")(
        observation_blocks)


# threads pay off only for large batches (a resection's few points must not wake a thread
# pool); streaming stores only for large outputs into buffers the caller passed (reused, already
# faulted in: a fresh allocation's pages are zeroed through the cache on first touch, and a
# small output is read back soon from the cache that non-temporal stores bypass)
_VARIANTS = {(stores, parallel): _compile(stores, parallel) for stores, parallel in (
    ("plain", False), ("plain", True), ("stream16", True), ("stream", True))}

# one parallel launch at a time: numba's workqueue layer (the fallback where neither TBB nor
# OpenMP is present) aborts on concurrent launches from several Python threads
_PARALLEL_LOCK = threading.Lock()


def _aligned16(*arrays) -> bool:
    """Every row of every array starts on 16 bytes (what ``movntpd`` needs, or it faults)."""
    return all(a.ctypes.data % 16 == 0 and a.strides[0] % 16 == 0 for a in arrays)


def variant(parallel: bool, stream: bool, xy, A, B):
    """The compiled variant :func:`observation_blocks` runs for these arguments (outputs as
    passed to it): ``stream`` needs ``parallel``; its vector form needs 16-byte aligned
    outputs."""
    if stream and not parallel:
        raise ValueError("the streaming variants are parallel only: stream=True needs parallel=True")
    stores = ("stream16" if _aligned16(xy, A, B) else "stream") if stream else "plain"
    return _VARIANTS[stores, parallel]


def observation_blocks(T, p, X, cam_idx, pt_idx, xy, A, B, *, parallel: bool, stream: bool):
    """Run the kernel (see :func:`_compile`'s function for the arguments and the returned
    ``(bad, bad_index)``); ``parallel``: over chunks on numba's threads; ``stream``:
    non-temporal stores (``movntpd`` where xy, A and B start on 16 bytes, else ``movnti``)."""
    kernel = variant(parallel, stream, xy, A, B)
    if not parallel:
        return kernel(T, p, X, cam_idx, pt_idx, xy, A, B)
    with _PARALLEL_LOCK:
        return kernel(T, p, X, cam_idx, pt_idx, xy, A, B)
