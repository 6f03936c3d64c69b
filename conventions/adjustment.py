"""Bundle block adjustment on the matrix model: reduced normal equations, solved sparsely.

The seed paper's error equation (eq 7) for every image point of a block::

    V = A X_EoP + B X_Tie - L,    weight P = I / sigma_xy^2

with ``A`` (2 x 6, or 2 x (6 + n_interior)) and ``B`` (2 x 3) from
:func:`conventions.matrix_model.jacobians_batch` (never re-derived here). The normal equations ::

    [ U   W ] [dc]   [b_c]        U = sum A^T P A  (block diagonal, one block per camera)
    [ W^T V ] [dX] = [b_p]        V = sum B^T P B  (block diagonal, 3 x 3 per point)

are reduced onto the exterior orientations by the Schur complement (the classical "reduced normal
equations" of Brown 1958 / Triggs et al. 2000, "Bundle adjustment - a modern synthesis", sec 6.1)::

    S = U - W V^-1 W^T,   S dc = b_c - W V^-1 b_p,   dX = V^-1 (b_p - W^T dc)

``V^-1`` is a batch of closed-form 3 x 3 inverses; ``S`` is assembled as a sparse block matrix
(a block for every pair of images sharing a point) and factorised by SuperLU
(``scipy.sparse.linalg.splu``). Iterations are Levenberg-Marquardt (Marquardt's diagonal scaling,
Nielsen's damping update; ``method="gn"`` turns damping off). A robust loss (Huber, Cauchy,
soft-L1) on the squared normalised 2-D residual of each observation is applied by iteratively
re-weighted least squares.

Observations: image points (mm, ``block.sigma_xy``); GCPs weighted by ``block.gcp_sigma`` or
fixed; GNSS-like camera-centre priors. Unknowns: exterior orientations (``Xs, Ys, Zs`` and the
rotation parameters), tie points, optionally ``f, x0, y0`` per camera.

Units: object coordinates in metres, photo coordinates in mm, angles in radians. The cost is
``0.5 * sum rho(|v / sigma|^2)`` (dimensionless, Ceres' convention); ``sigma0 = sqrt(2 cost / dof)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import rotations as _rot
from . import interior as _interior
from .blocks import Block
from .camera import Camera, Exterior, project_observations
from .matrix_model import jacobians_batch

__all__ = ["adjust", "AdjustmentResult", "AdjustmentError", "LOSSES", "INTERIOR_PARAMS"]

LOSSES = ("trivial", "huber", "cauchy", "soft_l1")
INTERIOR_PARAMS = ("f", "x0", "y0")
#: Smallest factor by which a successful step shrinks the LM damping. Nielsen (1999) uses 1/3; the
#: bundle problem is nearly linear near its solution and 0.1 reaches it in 7 instead of 11
#: iterations on the 400-image bench block, with the same final cost.
LM_MIN_DECREASE = 0.1


class _DatumDefect(Exception):
    def __init__(self, weak):
        self.weak = weak


class AdjustmentError(RuntimeError):
    """The adjustment diverged or stalled (the message says how; ``.result`` holds the state)."""

    def __init__(self, message: str, result: "AdjustmentResult | None" = None):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True, eq=False)
class AdjustmentResult:
    """Outcome of :func:`adjust`.

    block : the adjusted :class:`~conventions.blocks.Block` (cameras in the input's rotation system,
        points adjusted, observations, control and truth carried over).
    sigma0 : a-posteriori std dev of unit weight, ``sqrt(2 cost / dof)``.
    cost : final ``0.5 * sum rho(s)`` over all observations (image points, GCPs, priors).
    image_cost_px : ``0.5 * sum |v_px|^2`` over the image points only, unweighted, pixels^2
        (the quantity COLMAP's Ceres bundle adjuster reports as its cost).
    dof : redundancy (observation equations - unknowns).
    exterior_std : (C, 6) std devs ``sigma0 * sqrt(diag Q)`` of Xs, Ys, Zs (m) and the three
        rotation parameters (rad) in ``parameter_names`` order; NaN for fixed cameras; None when
        ``covariance=False``.
    interior_std : (C, n) std devs of the refined interior parameters, or None.
    parameter_names : names of the per-camera unknowns, in column order.
    check_rmse : {"X", "Y", "Z", "horizontal", "3d", "n"} RMSE of adjusted minus surveyed check
        points (m), or None without check points.
    residuals : statistics of the image residuals (mm, px, normalised), GCP residuals (m) and
        prior residuals (m).
    history : one dict per iteration: cost, lambda, accepted, max position / angle step, time.
    converged, status, iterations, wall_s.
    """

    block: Block
    sigma0: float
    cost: float
    image_cost_px: float
    dof: int
    exterior_std: np.ndarray | None
    interior_std: np.ndarray | None
    parameter_names: tuple
    check_rmse: dict | None
    residuals: dict
    history: list
    converged: bool
    status: str
    iterations: int
    wall_s: float
    options: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# small kernels


def _inv3(M: np.ndarray) -> np.ndarray:
    """Batched closed-form inverse of (..., 3, 3) matrices (adjugate / determinant)."""
    a, b, c = M[..., 0, 0], M[..., 0, 1], M[..., 0, 2]
    d, e, f = M[..., 1, 0], M[..., 1, 1], M[..., 1, 2]
    g, h, i = M[..., 2, 0], M[..., 2, 1], M[..., 2, 2]
    A = e * i - f * h
    B = -(d * i - f * g)
    Cc = d * h - e * g
    det = a * A + b * B + c * Cc
    out = np.empty_like(M)
    out[..., 0, 0] = A
    out[..., 1, 0] = B
    out[..., 2, 0] = Cc
    out[..., 0, 1] = -(b * i - c * h)
    out[..., 1, 1] = a * i - c * g
    out[..., 2, 1] = -(a * h - b * g)
    out[..., 0, 2] = b * f - c * e
    out[..., 1, 2] = -(a * f - c * d)
    out[..., 2, 2] = a * e - b * d
    return out / det[..., None, None], det


def _loss(s: np.ndarray, kind: str, c: float) -> tuple[np.ndarray, np.ndarray]:
    """``rho(s)`` and ``rho'(s)`` of a squared normalised residual ``s`` (Ceres' loss functions)."""
    if kind == "trivial":
        return s, np.ones_like(s)
    c2 = c * c
    if kind == "huber":
        r = np.sqrt(s)
        big = s > c2
        return np.where(big, 2.0 * c * r - c2, s), np.where(big, c / np.maximum(r, 1e-300), 1.0)
    if kind == "cauchy":
        return c2 * np.log1p(s / c2), 1.0 / (1.0 + s / c2)
    if kind == "soft_l1":
        t = np.sqrt(1.0 + s / c2)
        return 2.0 * c2 * (t - 1.0), 1.0 / t
    raise ValueError(f"loss must be one of {LOSSES}, got {kind!r}")


def _segment_starts(sorted_idx: np.ndarray, n: int) -> np.ndarray:
    return np.searchsorted(sorted_idx, np.arange(n))


# --------------------------------------------------------------------------------------------
# problem structure (depends only on the indices: computed once)


class _Structure:
    """Index bookkeeping for the normal equations of one block.

    Observations are grouped by camera (``perm_c``) for the U blocks and the reduced right-hand
    side, and by point (``perm_p``) for V and the point updates. ``pair_a``, ``pair_b`` list every
    ordered pair of observations of the same (free) point with ``cam[a] <= cam[b]``, sorted by the
    S block ``(cam[a], cam[b])`` they contribute to; ``block_row``, ``block_col`` the distinct blocks
    of the upper triangle.
    """

    def __init__(self, cam_idx, pt_idx, n_cams, n_pts, free_obs):
        self.C, self.P = n_cams, n_pts
        self.pt_idx = np.ascontiguousarray(pt_idx, dtype=np.intp)
        self.cam_idx = np.ascontiguousarray(cam_idx, dtype=np.intp)
        self.perm_c = np.argsort(cam_idx, kind="stable")
        self.starts_c = _segment_starts(cam_idx[self.perm_c], n_cams)
        self.perm_p = np.argsort(pt_idx, kind="stable")
        self.starts_p = _segment_starts(pt_idx[self.perm_p], n_pts)
        # pairs of observations of the same point (only observations of free points on free cameras)
        obs = self.perm_p[free_obs[self.perm_p]]
        pts = pt_idx[obs]
        cnt = np.bincount(pts, minlength=n_pts)
        start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
        m = cnt[pts]
        a = np.repeat(np.arange(obs.size), m)
        first = start[pts][a]
        within = np.arange(a.size) - np.repeat(np.cumsum(m) - m, m)
        b = first + within
        ka, kb = obs[a], obs[b]
        ca, cb = cam_idx[ka], cam_idx[kb]
        keep = ca <= cb
        ka, kb, ca, cb = ka[keep], kb[keep], ca[keep], cb[keep]
        # always include the diagonal blocks (every camera, fixed ones too, gets U)
        key = ca.astype(np.int64) * n_cams + cb
        diag_key = np.arange(n_cams, dtype=np.int64) * (n_cams + 1)
        ukeys, inv = np.unique(np.concatenate([key, diag_key]), return_inverse=True)
        inv = inv[: key.size]
        # point-major order (as generated): the numba kernel walks the points and their observations
        self.pm_obs = np.ascontiguousarray(obs, dtype=np.intp)
        self.pm_start = np.concatenate([[0], np.cumsum(cnt)]).astype(np.intp)
        self.pm_block = np.ascontiguousarray(inv, dtype=np.intp)
        # block-major order for the NumPy reference (contiguous reductions per S block)
        order = np.argsort(inv, kind="stable")
        self.pair_a, self.pair_b, self.pair_block = ka[order], kb[order], inv[order]
        self.block_row = (ukeys // n_cams).astype(np.intp)
        self.block_col = (ukeys % n_cams).astype(np.intp)
        self.diag_block = np.searchsorted(ukeys, diag_key)
        self.n_blocks = ukeys.size
        self.n_pairs = self.pair_a.size
        self._pattern_nc = None

    def csc_pattern(self, nc: int):
        """(indices, indptr, perm): the CSC layout of S, and the map from the block data
        ``concat(S_upper_blocks, S_strict_upper_blocks^T).ravel()`` to CSC order (computed once)."""
        if self._pattern_nc != nc:
            off = self.block_row != self.block_col
            self._off = off
            rows = np.concatenate([self.block_row, self.block_col[off]])
            cols = np.concatenate([self.block_col, self.block_row[off]])
            shape = (rows.size, nc, nc)
            ii = np.broadcast_to(rows[:, None, None] * nc + np.arange(nc)[None, :, None], shape).ravel()
            jj = np.broadcast_to(cols[:, None, None] * nc + np.arange(nc)[None, None, :], shape).ravel()
            # entries are distinct, so the COO -> CSC conversion is a pure permutation
            order = np.lexsort((ii, jj))
            indptr = np.concatenate([[0], np.cumsum(np.bincount(jj, minlength=nc * self.C))])
            self._pattern = (ii[order].astype(np.int32), indptr.astype(np.int32), order)
            self._pattern_nc = nc
        return self._pattern


def _chunks(n: int, size: int):
    for s in range(0, n, size):
        yield s, min(n, s + size)


def _reduced_matrix(st: _Structure, U: np.ndarray, Wk: np.ndarray, Yk: np.ndarray, nc: int) -> sp.csc_matrix:
    """``S = U - sum_points W V^-1 W^T`` as a sparse (nc C, nc C) matrix.

    U : (C, nc, nc) camera blocks (damped). Wk : (K, nc, 3) ``A^T P B`` per observation.
    Yk : (K, nc, 3) ``W_k V^-1`` of its point. Pairs are processed in chunks to bound memory.
    """
    S_data = np.zeros((st.n_blocks, nc, nc))
    for a0, a1 in _chunks(st.n_pairs, 400_000):
        ka, kb, blk = st.pair_a[a0:a1], st.pair_b[a0:a1], st.pair_block[a0:a1]
        contrib = np.einsum("kij,klj->kil", Yk[ka], Wk[kb])
        ub, first = np.unique(blk, return_index=True)
        S_data[ub] -= np.add.reduceat(contrib, first, axis=0)
    S_data[st.diag_block] += U
    return _assemble(st, S_data, nc)


def _assemble(st: _Structure, S_data: np.ndarray, nc: int) -> sp.csc_matrix:
    """The full symmetric sparse S from its upper-triangle blocks (n_blocks, nc, nc)."""
    indices, indptr, perm = st.csc_pattern(nc)
    data = np.concatenate([S_data.ravel(), np.swapaxes(S_data[st._off], 1, 2).ravel()])[perm]
    n = nc * st.C
    return sp.csc_matrix((data, indices, indptr), shape=(n, n))


try:  # fused loops for the normal equations and the Schur complement (numba is a declared dependency)
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

if _numba is not None:

    @_numba.njit(cache=True, boundscheck=False, nogil=True)
    def _nb_normal(A, B, r, w, cam_idx, pt_idx, free_obs, U, V, Wk, bc, bp):  # pragma: no cover - jitted
        """Accumulate U += A^T w A, V += B^T w B, b_c += A^T w r, b_p += B^T w r; Wk = A^T w B.

        Same arithmetic as :func:`_normal_equations` (the NumPy reference); U, V, bc, bp must be
        zero on entry (or hold the prior / GCP terms).
        """
        K = A.shape[0]
        nc = A.shape[2]
        for k in range(K):
            c = cam_idx[k]
            p = pt_idx[k]
            wk = w[k]
            r0 = r[k, 0]
            r1 = r[k, 1]
            for i in range(nc):
                a0 = A[k, 0, i] * wk
                a1 = A[k, 1, i] * wk
                bc[c, i] += a0 * r0 + a1 * r1
                for j in range(i, nc):
                    U[c, i, j] += a0 * A[k, 0, j] + a1 * A[k, 1, j]
                if free_obs[k]:
                    for j in range(3):
                        Wk[k, i, j] = a0 * B[k, 0, j] + a1 * B[k, 1, j]
                else:
                    for j in range(3):
                        Wk[k, i, j] = 0.0
            for i in range(3):
                b0 = B[k, 0, i] * wk
                b1 = B[k, 1, i] * wk
                bp[p, i] += b0 * r0 + b1 * r1
                for j in range(i, 3):
                    V[p, i, j] += b0 * B[k, 0, j] + b1 * B[k, 1, j]
        for c in range(U.shape[0]):
            for i in range(nc):
                for j in range(i + 1, nc):
                    U[c, j, i] = U[c, i, j]
        for p in range(V.shape[0]):
            for i in range(3):
                for j in range(i + 1, 3):
                    V[p, j, i] = V[p, i, j]

    @_numba.njit(cache=True, boundscheck=False, nogil=True)
    def _nb_schur(Wk, Vinv, bp, cam_idx, pt_idx, pm_obs, pm_start, pm_block, S_data, rhs):  # pragma: no cover
        """Point by point: Y_k = W_k V_p^-1 for the point's observations, rhs_c -= Y_k b_p, and
        S[blk] -= Y_a W_b^T over its observation pairs with cam[a] <= cam[b], in the order
        :class:`_Structure` generated ``pm_block`` (S_data holds the diagonal U blocks on entry,
        rhs = b_c). Walking points keeps a point's few observations in cache."""
        nc = Wk.shape[1]
        P = pm_start.shape[0] - 1
        mmax = 0
        for p in range(P):
            mmax = max(mmax, pm_start[p + 1] - pm_start[p])
        Y = np.empty((mmax, nc, 3))
        t = 0
        for p in range(P):
            s0 = pm_start[p]
            s1 = pm_start[p + 1]
            for ia in range(s0, s1):
                a = pm_obs[ia]
                c = cam_idx[a]
                for i in range(nc):
                    s = 0.0
                    for j in range(3):
                        y = Wk[a, i, 0] * Vinv[p, 0, j] + Wk[a, i, 1] * Vinv[p, 1, j] + Wk[a, i, 2] * Vinv[p, 2, j]
                        Y[ia - s0, i, j] = y
                        s += y * bp[p, j]
                    rhs[c, i] -= s
            for ia in range(s0, s1):
                a = pm_obs[ia]
                ca = cam_idx[a]
                for ib in range(s0, s1):
                    b = pm_obs[ib]
                    if ca <= cam_idx[b]:
                        blk = pm_block[t]
                        t += 1
                        for i in range(nc):
                            y0 = Y[ia - s0, i, 0]
                            y1 = Y[ia - s0, i, 1]
                            y2 = Y[ia - s0, i, 2]
                            for j in range(nc):
                                S_data[blk, i, j] -= y0 * Wk[b, j, 0] + y1 * Wk[b, j, 1] + y2 * Wk[b, j, 2]


def _normal_equations_fast(A, B, v, wobs, st, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt, free_obs):
    """:func:`_normal_equations` through the fused numba loop (identical results to rounding)."""
    if _numba is None:
        return _normal_equations(A, B, v, wobs, st, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt, free_obs)
    K, _, nc = A.shape
    C, P = st.C, st.P
    U = np.zeros((C, nc, nc))
    V = np.zeros((P, 3, 3))
    Wk = np.empty((K, nc, 3))
    bc = np.zeros((C, nc))
    bp = np.zeros((P, 3))
    _nb_normal(np.ascontiguousarray(A), np.ascontiguousarray(B), np.ascontiguousarray(-v), np.ascontiguousarray(wobs),
               st.cam_idx, st.pt_idx, free_obs, U, V, Wk, bc, bp)
    _add_control_and_fixed(U, V, bc, bp, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt)
    return U, V, Wk, bc, bp


def _reduce(st: _Structure, Ud, Wk, Vinv, bc, bp, nc, backend: str):
    """(S sparse, rhs (C, nc)) of the reduced normal equations."""
    if backend == "numba" and _numba is not None:
        S_data = np.zeros((st.n_blocks, nc, nc))
        S_data[st.diag_block] = Ud
        rhs = bc.copy()
        _nb_schur(Wk, Vinv, bp, st.cam_idx, st.pt_idx, st.pm_obs, st.pm_start, st.pm_block, S_data, rhs)
        return _assemble(st, S_data, nc), rhs
    Yk = np.einsum("kij,kjl->kil", Wk, Vinv[st.pt_idx])
    rhs = bc - np.add.reduceat(np.einsum("kij,kj->ki", Yk, bp[st.pt_idx])[st.perm_c], st.starts_c, axis=0)
    return _reduced_matrix(st, Ud, Wk, Yk, nc), rhs


#: Smallest ratio of an LU pivot of S to its diagonal entry accepted as "determined": below it the
#: unknown is a combination of the others to ~10 significant digits of float64 (a datum defect of
#: part of the block). Well-posed blocks of the tests and benches stay above 1e-6, defective ones
#: fall to ~1e-14.
PIVOT_RATIO_MIN = 1e-10


def _weak_unknowns(lu, S: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    """Original indices of the unknowns of S whose LU pivot / diagonal ratio is below PIVOT_RATIO_MIN,
    and all ratios. SuperLU: Pr S Pc = L U, original column i sits at position ``perm_c[i]``."""
    ratio = lu.U.diagonal()[lu.perm_c] / S.diagonal()
    return np.flatnonzero(~(ratio > PIVOT_RATIO_MIN)), ratio


def _factor(S: sp.csc_matrix):
    """SuperLU of the symmetric positive definite S (symmetric mode, no pivoting off the diagonal)."""
    try:
        return spla.splu(S, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise ValueError(
            f"the reduced normal matrix is singular ({exc}): a datum defect or an image not connected "
            "to the rest of the block"
        ) from None


def _normal_equations(A, B, v, wobs, st, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt, free_obs):
    """Blocks of the normal equations: U (C, nc, nc), V (P, 3, 3), Wk (K, nc, 3), b_c, b_p.

    A (K, 2, nc), B (K, 2, 3) Jacobians; v (K, 2) residuals computed - observed; wobs (K,) weights.
    prior : None or (pr_X (C, 3), pr_w (C, 3)).
    """
    w = wobs[:, None, None]
    r = -v  # l = observed - computed
    wA, wB = A * w, B * w
    U = np.add.reduceat(np.einsum("kij,kil->kjl", wA, A)[st.perm_c], st.starts_c, axis=0)
    V = np.add.reduceat(np.einsum("kij,kil->kjl", wB, B)[st.perm_p], st.starts_p, axis=0)
    Wk = np.einsum("kij,kil->kjl", wA, B)
    bc = np.add.reduceat(np.einsum("kij,ki->kj", wA, r)[st.perm_c], st.starts_c, axis=0)
    bp = np.add.reduceat(np.einsum("kij,ki->kj", wB, r)[st.perm_p], st.starts_p, axis=0)
    _add_control_and_fixed(U, V, bc, bp, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt)
    Wk[~free_obs] = 0.0  # fixed unknowns: no coupling
    return U, V, Wk, bc, bp


def _add_control_and_fixed(U, V, bc, bp, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt) -> None:
    """Add the GCP and camera-centre prior pseudo-observations to the normal-equation blocks and
    make the fixed unknowns identity blocks with a zero right-hand side (in place)."""
    # GCP pseudo-observations X = X_gcp, weight 1 / sigma^2 per coordinate
    V[wg_idx, 0, 0] += wg_w[:, 0]
    V[wg_idx, 1, 1] += wg_w[:, 1]
    V[wg_idx, 2, 2] += wg_w[:, 2]
    bp[wg_idx] += wg_w * (wg_X - X[wg_idx])
    if prior is not None:  # camera-centre priors Xs = X_prior
        pr_X, pr_w = prior
        for j in range(3):
            U[:, j, j] += pr_w[:, j]
        bc[:, :3] += pr_w * (pr_X - pos)
    U[fixed_cam] = np.eye(U.shape[-1])
    bc[fixed_cam] = 0.0
    V[fixed_pt] = np.eye(3)
    bp[fixed_pt] = 0.0


# --------------------------------------------------------------------------------------------
# the adjustment


def _validate(block: Block, gcp_mode: str, fixed_cams: np.ndarray, use_priors: bool):
    C, P = block.n_cameras, block.n_points
    distorted = [i for i, c in enumerate(block.cameras) if c.interior.distortion is not None]
    if distorted:
        raise ValueError(
            f"image(s) {[block.names[i] for i in distorted[:5]]} have lens distortion, which the adjustment does "
            "not model: correct the image coordinates first (conventions.distortion) and give undistorted interiors"
        )
    per_cam = block.observations_per_camera()
    if np.any(per_cam < 3):
        bad = np.flatnonzero(per_cam < 3)
        raise ValueError(
            f"image(s) {[block.names[i] for i in bad[:5]]} (index {bad[:5].tolist()}) see fewer than "
            f"3 points ({per_cam[bad[:5]].tolist()} observations): their orientation is not determined; "
            "remove them or add observations"
        )
    tracks = block.track_lengths()
    is_gcp = np.zeros(P, dtype=bool)
    is_gcp[block.gcp_idx] = True
    lone = np.flatnonzero((tracks < 2) & ~is_gcp)
    if lone.size:
        raise ValueError(
            f"{lone.size} tie point(s) are seen in fewer than 2 images (point index {lone[:5].tolist()}, "
            f"observations {tracks[lone[:5]].tolist()}): a tie point needs two rays; drop them or make them GCPs"
        )
    # datum (gauge): 7 degrees of freedom of a similarity transform must be fixed
    control = [block.gcp_X_world] if block.gcp_idx.size else []
    if use_priors and block.camera_prior_position is not None:
        control.append(block.camera_prior_position)
    n_fixed = fixed_cams.size
    if not control and n_fixed == 0:
        raise ValueError(
            "no datum (gauge) for the adjustment: the block has no GCPs, no camera-centre priors "
            "(or camera_priors=False) and no fixed cameras; give GCPs (Block.gcp_idx / gcp_X_world), "
            "camera priors, or fixed_cameras=[...]"
        )
    if n_fixed == 0:
        pts = np.concatenate(control)
        if pts.shape[0] < 3:
            raise ValueError(
                f"datum defect: only {pts.shape[0]} control position(s) (GCPs + camera priors) and no fixed "
                "camera; at least 3 non-collinear GCPs / camera centres are needed to fix the 7-parameter gauge"
            )
        centred = pts - pts.mean(axis=0)
        sv = np.linalg.svd(centred, compute_uv=False)
        if sv[1] <= 1e-9 * max(sv[0], 1e-300):
            raise ValueError(
                "datum defect: the GCPs and camera-centre priors are collinear, so the rotation about their "
                "line is free; add control off that line or fix a camera"
            )
    elif n_fixed == 1 and not control:
        raise ValueError("datum defect: one fixed camera leaves the scale free; fix a second camera or add GCPs / priors")


#: Smallest ``det(V) / (trace(V) / 3)^3`` of a point's 3 x 3 normal block accepted: 0 for rays that
#: all pass through one projection centre (or are parallel), ~1e-16 after rounding; a 1:100 base to
#: distance ratio still gives ~1e-5.
POINT_CONDITION_MIN = 1e-12


def _check_point_geometry(V: np.ndarray, fixed_pt: np.ndarray) -> None:
    """Raise naming the tie points whose rays do not intersect (singular 3 x 3 normal block)."""
    tr = np.trace(V, axis1=1, axis2=2) / 3.0
    rel = np.linalg.det(V) / np.maximum(tr, 1e-300) ** 3
    bad = np.flatnonzero(~(rel > POINT_CONDITION_MIN) & ~fixed_pt)
    if bad.size:
        raise ValueError(
            f"{bad.size} point(s) are not determined by their rays (index {bad[:5].tolist()}, "
            f"det(V)/(tr V/3)^3 = {rel[bad[:5]].tolist()}): all their observations come from one projection "
            "centre or the rays are parallel; drop them or observe them from another station"
        )


def adjust(
    block: Block,
    *,
    gcp: str = "weighted",
    camera_priors: bool = True,
    interior: Sequence[str] = (),
    fixed_cameras: Sequence[int] = (),
    parametrisation: str = "system",
    method: str = "lm",
    loss: str = "trivial",
    loss_scale: float = 3.0,
    max_iterations: int = 100,
    ftol: float = 1e-10,
    xtol: float = 1e-12,
    step_tol: float = 1e-5,
    initial_lambda: float = 1e-4,
    covariance: bool = True,
    on_divergence: str = "raise",
    backend: str = "numba",
) -> AdjustmentResult:
    """Bundle block adjustment of ``block`` (its cameras and points are the approximations).

    Parameters
    ----------
    block : the :class:`~conventions.blocks.Block`; nothing in it is modified.
    gcp : ``"weighted"`` (GCP coordinates are observations with ``block.gcp_sigma``; a sigma of 0
        fixes that coordinate's point) or ``"fixed"`` (GCPs are constants at their surveyed values).
    camera_priors : use ``block.camera_prior_position`` / ``camera_prior_sigma`` when present.
    interior : subset of ``("f", "x0", "y0")`` refined per camera (self-calibration).
    fixed_cameras : indices of cameras whose exterior orientation is held at its given value.
    parametrisation : ``"system"``: additive updates of the rotation parameters of the block's
        system (3-parameter systems only; std devs come in that system); ``"local"``: the right
        perturbation ``R = R0 Exp(delta)`` re-centred every iteration (no singularities; std devs are
        small rotations about the image axes, rad).
    method : ``"lm"`` (Levenberg-Marquardt) or ``"gn"`` (Gauss-Newton, no damping).
    loss : ``"trivial"``, ``"huber"``, ``"cauchy"`` or ``"soft_l1"``, on ``s = |v|^2 / sigma^2`` of
        each image point; ``loss_scale`` is the knee in units of sigma.
    max_iterations, ftol (relative cost decrease), xtol (relative step size), step_tol (largest
        step of an unknown in units of its a-priori conditional std dev ``1 / sqrt(N_ii)``; the
        iteratively re-weighted robust losses converge linearly and stop on this one): stopping rules.
    covariance : compute ``exterior_std`` (diagonal blocks of ``S^-1``; costs one multi-RHS solve).
    on_divergence : ``"raise"`` an :class:`AdjustmentError`, or ``"return"`` the result with
        ``converged=False`` and ``status`` saying why.
    backend : ``"numba"`` (fused loops for the normal equations and the Schur complement) or
        ``"numpy"`` (the vectorised reference; same results to rounding).

    Raises
    ------
    ValueError : an image sees fewer than 3 points, a tie point is seen once, the block has no
        datum (no GCPs, priors or fixed cameras), bad options.
    AdjustmentError : the iterations diverged (cost growing or non-finite, points behind cameras,
        damping exhausted) and ``on_divergence="raise"``.
    """
    t_start = time.perf_counter()
    if not isinstance(block, Block):
        raise TypeError(f"block must be a conventions.blocks.Block, got {type(block).__name__}")
    if gcp not in ("weighted", "fixed"):
        raise ValueError(f"gcp must be 'weighted' or 'fixed', got {gcp!r}")
    if method not in ("lm", "gn"):
        raise ValueError(f"method must be 'lm' or 'gn', got {method!r}")
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
    if not (np.isfinite(loss_scale) and loss_scale > 0):
        raise ValueError(f"loss_scale must be > 0 (units of sigma), got {loss_scale!r}")
    if parametrisation not in ("system", "local"):
        raise ValueError(f"parametrisation must be 'system' or 'local', got {parametrisation!r}")
    if backend not in ("numba", "numpy"):
        raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    if on_divergence not in ("raise", "return"):
        raise ValueError(f"on_divergence must be 'raise' or 'return', got {on_divergence!r}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
        raise ValueError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    interior = tuple(interior)
    for name in interior:
        if name not in INTERIOR_PARAMS:
            raise ValueError(f"interior parameters must be among {INTERIOR_PARAMS}, got {name!r}")
    if len(set(interior)) != len(interior):
        raise ValueError(f"interior lists a parameter twice: {interior}")
    int_cols = [INTERIOR_PARAMS.index(n) for n in interior]
    C, P, K = block.n_cameras, block.n_points, block.n_observations
    fixed = np.unique(np.asarray(list(fixed_cameras), dtype=np.intp)) if len(fixed_cameras) else np.zeros(0, np.intp)
    if fixed.size and (fixed.min() < 0 or fixed.max() >= C):
        raise ValueError(f"fixed_cameras out of range [0, {C}): {fixed.tolist()}")
    use_priors = camera_priors and block.camera_prior_position is not None
    _validate(block, gcp, fixed, camera_priors)

    user_system = block.system
    if parametrisation == "system" and _rot.get(user_system).n_params != 3:
        raise ValueError(
            f"parametrisation='system' needs a 3-parameter rotation system, the block uses {user_system!r} "
            f"({_rot.get(user_system).n_params} parameters); use parametrisation='local'"
        )
    rot_names = _rot.get(user_system).params if parametrisation == "system" else ("delta_x", "delta_y", "delta_z")
    param_names = ("Xs", "Ys", "Zs") + tuple(rot_names) + interior
    nc = 6 + len(interior)

    # ---- state (copies: the user's block is never touched) ----
    pos = block.positions().copy()
    R_cur = block.R_world_from_cam().copy()
    rot = block.rotations().copy() if parametrisation == "system" else np.zeros((C, 3))
    f = np.array([c.interior.f for c in block.cameras])
    x0 = np.array([c.interior.x0 for c in block.cameras])
    y0 = np.array([c.interior.y0 for c in block.cameras])
    X = np.array(block.X_world, dtype=np.float64)
    cam_idx, pt_idx, xy_obs = block.cam_idx, block.pt_idx, block.xy_photo
    sigma = block.sigma_xy
    w_img = 1.0 / sigma**2

    # GCPs: weighted -> pseudo-observations; fixed (or sigma 0) -> constants
    G = block.gcp_idx.size
    gsig = np.array(block.gcp_sigma)
    fixed_gcp = np.zeros(G, dtype=bool) if gcp == "weighted" else np.ones(G, dtype=bool)
    fixed_gcp |= np.any(gsig == 0, axis=1)
    fixed_pt = np.zeros(P, dtype=bool)
    fixed_pt[block.gcp_idx[fixed_gcp]] = True
    X[block.gcp_idx[fixed_gcp]] = block.gcp_X_world[fixed_gcp]
    wg_idx = block.gcp_idx[~fixed_gcp]
    wg_X = block.gcp_X_world[~fixed_gcp]
    wg_w = 1.0 / gsig[~fixed_gcp] ** 2  # (Gw, 3)
    fixed_cam = np.zeros(C, dtype=bool)
    fixed_cam[fixed] = True
    if use_priors:
        pr_X = np.array(block.camera_prior_position)
        pr_w = 1.0 / np.array(block.camera_prior_sigma) ** 2
        pr_w[fixed_cam] = 0.0
    prior = (pr_X, pr_w) if use_priors else None

    free_obs = ~fixed_pt[pt_idx] & ~fixed_cam[cam_idx]
    st = _Structure(cam_idx, pt_idx, C, P, free_obs)
    n_unknowns = nc * int((~fixed_cam).sum()) + 3 * int((~fixed_pt).sum())
    n_eq = 2 * K + 3 * wg_idx.size + (3 * int((~fixed_cam).sum()) if use_priors else 0)
    dof = n_eq - n_unknowns
    if dof <= 0:
        raise ValueError(f"no redundancy: {n_eq} observation equations for {n_unknowns} unknowns")

    normal_equations = _normal_equations_fast if backend == "numba" else _normal_equations

    def system_for(Rc):
        return user_system if parametrisation == "system" else _rot.right_perturbation(Rc)

    def rotation_matrix(rot_p, Rc):
        return _rot.get(user_system).matrix(rot_p) if parametrisation == "system" else Rc @ _rot.get("axis-angle").matrix(rot_p)

    def evaluate(pos_, R_, f_, x0_, y0_, X_):
        """Residuals v = computed - observed (K, 2), s, cost; None if a point is behind a camera."""
        d = X_[pt_idx] - pos_[cam_idx]
        Zbar = np.einsum("kj,kj->k", R_[cam_idx][:, :, 2], d)
        if not np.all(Zbar < 0) or not np.all(np.isfinite(Zbar)):
            return None
        v = project_observations(_interior.PINHOLE, np.stack([f_, x0_, y0_], -1), pos_, R_, X_, cam_idx, pt_idx,
                                 require_in_front=False) - xy_obs
        s = np.einsum("ki,ki->k", v, v) * w_img
        rho, drho = _loss(s, loss, loss_scale)
        cost = 0.5 * rho.sum()
        vg = X_[wg_idx] - wg_X
        cost += 0.5 * np.sum(vg * vg * wg_w)
        if use_priors:
            vp = pos_ - pr_X
            cost += 0.5 * np.sum(vp * vp * pr_w)
        return v, s, drho, float(cost)

    ev = evaluate(pos, R_cur, f, x0, y0, X)
    if ev is None:
        raise ValueError("the approximations put points behind their cameras (Zbar >= 0): give better starting values")
    v, s, drho, cost = ev
    if not np.isfinite(cost):
        raise ValueError("the cost at the approximations is not finite")
    lam = float(initial_lambda) if method == "lm" else 0.0
    nu = 2.0
    history = [dict(iteration=0, cost=cost, lambda_=lam, accepted=True, max_dpos=0.0, max_dang=0.0,
                    time_s=time.perf_counter() - t_start)]
    status, converged = "max_iterations", False

    it = 0
    need_lin = True
    while it < max_iterations:
        it += 1
        if need_lin:
            # ---- linearise at the current state (the matrix model's batched Jacobians) ----
            sysc = system_for(R_cur)
            out = jacobians_batch(f, pos, rot, sysc, X, cam_idx, pt_idx, x0=x0, y0=y0, with_interior=bool(interior))
            A, B = out[1], out[2]
            if interior:
                A = np.concatenate([A, out[3][:, :, int_cols]], axis=2)
            U, V, Wk, bc, bp = normal_equations(A, B, v, w_img * drho, st, wg_idx, wg_w, wg_X, X, prior, pos,
                                                 fixed_cam, fixed_pt, free_obs)
            if it == 1:
                _check_point_geometry(V, fixed_pt)
            Udiag = np.diagonal(U, axis1=1, axis2=2).copy()
            Vdiag = np.diagonal(V, axis1=1, axis2=2).copy()
            need_lin = False

        # ---- damped reduced system ----
        Ud = U.copy()
        Vd = V.copy()
        if lam > 0:
            Ud[:, np.arange(nc), np.arange(nc)] += lam * np.maximum(Udiag, 1e-12)
            Vd[:, [0, 1, 2], [0, 1, 2]] += lam * np.maximum(Vdiag, 1e-12)
        Vinv, det = _inv3(Vd)
        if not np.all(np.abs(det) > 0) or not np.all(np.isfinite(Vinv)):
            bad = np.flatnonzero(~(np.abs(det) > 0))[:5]
            raise ValueError(f"point(s) {bad.tolist()} are not determined (singular 3 x 3 normal block): check their rays")
        S, rhs = _reduce(st, Ud, Wk, Vinv, bc, bp, nc, backend)
        lu = _factor(S)
        dc = lu.solve(rhs.ravel()).reshape(C, nc)
        if not np.all(np.isfinite(dc)):
            raise ValueError("the reduced normal equations gave a non-finite step: datum defect or disconnected block")
        dc[fixed_cam] = 0.0
        WTdc = np.einsum("kij,ki->kj", Wk, dc[cam_idx])
        dX = np.einsum("pij,pj->pi", Vinv, bp - np.add.reduceat(WTdc[st.perm_p], st.starts_p, axis=0))
        dX[fixed_pt] = 0.0

        # ---- trial state ----
        pos_t = pos + dc[:, :3]
        rot_t = rot + dc[:, 3:6]
        R_t = rotation_matrix(rot_t, R_cur)
        f_t, x0_t, y0_t = f.copy(), x0.copy(), y0.copy()
        for j, name in enumerate(interior):
            {"f": f_t, "x0": x0_t, "y0": y0_t}[name][:] += dc[:, 6 + j]
        X_t = X + dX
        ev_t = evaluate(pos_t, R_t, f_t, x0_t, y0_t, X_t) if np.all(f_t > 0) else None
        # predicted decrease of the linear model: 0.5 h^T (lambda D h + g)
        pred = 0.5 * (np.sum(dc * (bc + (lam * np.maximum(Udiag, 1e-12) * dc))) +
                      np.sum(dX * (bp + (lam * np.maximum(Vdiag, 1e-12) * dX))))
        new_cost = ev_t[3] if ev_t is not None else np.inf
        actual = cost - new_cost
        step_sig = max(float(np.max(np.abs(dc) * np.sqrt(np.maximum(Udiag, 0.0)))),
                       float(np.max(np.abs(dX) * np.sqrt(np.maximum(Vdiag, 0.0)))))
        step_rel = max(np.abs(dc[:, :3]).max() / max(np.abs(pos).max(), 1.0) if C else 0.0,
                       np.abs(dc[:, 3:6]).max(), np.abs(dX).max() / max(np.abs(X).max(), 1.0))
        accepted = np.isfinite(new_cost) and (actual >= 0 or method == "gn")
        rec = dict(iteration=it, cost=float(new_cost), lambda_=lam, accepted=bool(accepted), step_sigma=step_sig,
                   max_dpos=float(np.abs(dc[:, :3]).max()), max_dang=float(np.abs(dc[:, 3:6]).max()),
                   time_s=time.perf_counter() - t_start)
        history.append(rec)
        if accepted:
            rel_dec = actual / max(cost, 1e-300)
            pos, rot, f, x0, y0, X = pos_t, rot_t, f_t, x0_t, y0_t, X_t
            R_cur = R_t
            if parametrisation == "local":
                rot = np.zeros((C, 3))
            v, s, drho, cost = ev_t
            need_lin = True
            if method == "lm":
                rho_gain = actual / pred if pred > 0 else 0.0
                lam = max(lam * max(LM_MIN_DECREASE, 1.0 - (2.0 * rho_gain - 1.0) ** 3), 1e-15)
                nu = 2.0
            if method == "gn" and actual < -1e-6 * abs(cost):
                # Gauss-Newton without damping: a growing cost three times running is divergence
                if len(history) >= 4 and all(history[-j]["cost"] > history[-j - 1]["cost"] for j in (1, 2, 3)):
                    status = "diverged: the Gauss-Newton cost grew three iterations running"
                    break
            if abs(rel_dec) <= ftol or step_rel <= xtol or step_sig <= step_tol:
                status = ("converged: relative cost decrease below ftol" if abs(rel_dec) <= ftol else
                          "converged: relative step below xtol" if step_rel <= xtol else
                          "converged: step below step_tol standard deviations")
                converged = True
                break
        else:
            if method == "gn":
                status = ("diverged: Gauss-Newton step put points behind cameras" if ev_t is None
                          else "diverged: Gauss-Newton step gave a non-finite cost")
                break
            if step_rel <= xtol or (np.isfinite(new_cost) and abs(actual) <= ftol * cost):
                status, converged = "converged: no further decrease at machine precision", True
                break
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                status = "diverged: damping exhausted without a decrease of the cost"
                break

    # ---- results ----
    if parametrisation == "system":
        cams = tuple(
            Camera(c.interior.with_(f=float(f[i]), x0=float(x0[i]), y0=float(y0[i])) if interior else c.interior,
                   Exterior(pos[i], rot[i], user_system))
            for i, c in enumerate(block.cameras)
        )
    else:
        rot_user = _rot.from_matrix(user_system, R_cur)
        cams = tuple(
            Camera(c.interior.with_(f=float(f[i]), x0=float(x0[i]), y0=float(y0[i])) if interior else c.interior,
                   Exterior(pos[i], rot_user[i], user_system))
            for i, c in enumerate(block.cameras)
        )
    out_block = replace(block, cameras=cams, X_world=X)
    sigma0 = float(np.sqrt(2.0 * cost / dof))

    ext_std = int_std = None
    if covariance and not status.startswith("diverged"):
        # Q_cc = S^-1 of the undamped system, linearised at the solution
        out = jacobians_batch(f, pos, rot, system_for(R_cur), X, cam_idx, pt_idx, x0=x0, y0=y0, with_interior=bool(interior))
        A = np.concatenate([out[1], out[3][:, :, int_cols]], axis=2) if interior else out[1]
        try:
            Qdiag = _reduced_inverse_diag(A, out[2], v, w_img * drho, st, wg_idx, wg_w, wg_X, X, prior, pos,
                                          fixed_cam, fixed_pt, free_obs)
        except _DatumDefect as d:
            cams_bad = np.unique(d.weak // nc)
            what = sorted({param_names[i % nc] for i in d.weak})
            raise ValueError(
                f"datum defect in part of the block: the orientation of {cams_bad.size} image(s) "
                f"{[block.names[c] for c in cams_bad[:6]]} (index {cams_bad[:6].tolist()}) is not determined "
                f"(parameters {what}; reduced normal matrix numerically singular, pivot ratio < {PIVOT_RATIO_MIN:g}); "
                "these images are tied to the block or its control too weakly: add GCPs or priors there, "
                "or tie points shared with the rest of the block"
            ) from None
        std = sigma0 * np.sqrt(np.maximum(Qdiag, 0.0))
        std[fixed_cam] = np.nan
        ext_std = std[:, :6]
        int_std = std[:, 6:] if interior else None

    vpx = v / np.array([c.interior.pixel_size or np.nan for c in block.cameras])[cam_idx, None]
    image_cost_px = float(0.5 * np.sum(vpx * vpx)) if np.all(np.isfinite(vpx)) else float("nan")
    norm = np.sqrt(s) / max(sigma0, 1e-300)
    residuals = {
        "image_rms_mm": float(np.sqrt(np.mean(v * v))),
        "image_rms_x_mm": float(np.sqrt(np.mean(v[:, 0] ** 2))),
        "image_rms_y_mm": float(np.sqrt(np.mean(v[:, 1] ** 2))),
        "image_max_mm": float(np.sqrt(np.max(np.sum(v * v, axis=1)))),
        "image_rms_px": float(np.sqrt(np.mean(vpx * vpx))),
        "image_max_px": float(np.sqrt(np.max(np.sum(vpx * vpx, axis=1)))),
        "normalised_max": float(norm.max()),
        "n_flagged_3sigma": int(np.sum(norm > 3.0 * np.sqrt(2.0))),  # |v|/(sigma0 sigma) > 3 per coordinate
        "gcp_rms_m": np.sqrt(np.mean((X[block.gcp_idx] - block.gcp_X_world) ** 2, axis=0)).tolist() if G else None,
        "prior_rms_m": np.sqrt(np.mean((pos - pr_X) ** 2, axis=0)).tolist() if use_priors else None,
        "n_observations": int(K),
        "n_unknowns": int(n_unknowns),
    }
    check = None
    if block.check_idx.size:
        d = X[block.check_idx] - block.check_X_world
        check = {
            "X": float(np.sqrt(np.mean(d[:, 0] ** 2))), "Y": float(np.sqrt(np.mean(d[:, 1] ** 2))),
            "Z": float(np.sqrt(np.mean(d[:, 2] ** 2))),
            "horizontal": float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))),
            "3d": float(np.sqrt(np.mean(np.sum(d * d, axis=1)))), "n": int(d.shape[0]),
        }
    result = AdjustmentResult(
        block=out_block, sigma0=sigma0, cost=float(cost), image_cost_px=image_cost_px, dof=int(dof),
        exterior_std=ext_std, interior_std=int_std, parameter_names=param_names, check_rmse=check,
        residuals=residuals, history=history, converged=converged, status=status, iterations=it,
        wall_s=time.perf_counter() - t_start,
        options=dict(gcp=gcp, camera_priors=bool(use_priors), interior=interior, fixed_cameras=fixed.tolist(),
                     parametrisation=parametrisation, method=method, loss=loss, loss_scale=loss_scale),
    )
    if not converged and status.startswith("diverged") and on_divergence == "raise":
        raise AdjustmentError(
            f"bundle adjustment {status} after {it} iteration(s); cost {history[0]['cost']:.6g} -> "
            f"{cost:.6g}; pass on_divergence='return' to inspect the state", result)
    return result


def _reduced_inverse_diag(A, B, v, wobs, st, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt, free_obs):
    """(C, nc) diagonal of ``S^-1`` = the exterior block of ``N^-1``, undamped, at the linearisation point."""
    U, V, Wk, bc, bp = _normal_equations_fast(A, B, v, wobs, st, wg_idx, wg_w, wg_X, X, prior, pos, fixed_cam, fixed_pt,
                                              free_obs)
    nc, C = A.shape[2], st.C
    Vinv, _ = _inv3(V)
    S, _ = _reduce(st, U, Wk, Vinv, bc, bp, nc, "numba")
    lu = _factor(S)
    weak, _ = _weak_unknowns(lu, S)
    if weak.size:
        raise _DatumDefect(weak)
    diag = np.empty((C, nc))
    chunk = max(1, 3000 // nc)  # cameras per multi-right-hand-side solve
    for c0, c1 in _chunks(C, chunk):
        n = nc * (c1 - c0)
        E = np.zeros((nc * C, n))
        E[np.arange(nc * c0, nc * c1), np.arange(n)] = 1.0
        Z = lu.solve(E)
        diag[c0:c1] = Z[np.arange(nc * c0, nc * c1), np.arange(n)].reshape(c1 - c0, nc)
    return diag
