"""Space resection: the exterior orientation of images from control points, on the matrix model.

The observation equations are the collinearity equations of the seed paper in matrix form
(``conventions.matrix_model``)::

    (x - x0, y - y0) = (U / lambda, V / lambda),  (U, V, lambda) = M [X, Y, Z, 1],  M = K R^T [I | -Xs]

linearised with ``matrix_model.jacobians_batch`` (eq 8: ``dxy_dM . dM_dparams``; the Jacobian is
not derived again here) and solved by Gauss-Newton with Levenberg-Marquardt damping
(Marquardt 1963, damping ``mu diag(N)``). Every camera of a call is solved at once: the normal
matrices of all cameras are formed and solved as one ``(C, u, u)`` batch, with no Python loop over
images inside the iterations. That NumPy path is the reference (``backend="numpy"``).

The default ``backend="numba"`` runs the same algorithm compiled (``_nb_solve_image``): for every
image, the duplicate / collinearity checks, the DLT start, the in-front check, the whole
Gauss-Newton / Levenberg-Marquardt loop (the same steps, damping, convergence rule and reasons),
the covariance and the conversion to the requested rotation system happen in one compiled call,
with the per-point Jacobian written out as the seed paper's ``dxy_dM`` (eq 9) contracted with
``dM/dparams`` (eqs 10-13) and the normal equations accumulated directly (no 2N x 6 matrix). The
planar, near-vertical and P3P starts stay in NumPy (vectorised once across images), and
self-calibration, systems outside the kernel (e.g. ``right_perturbation(R0)``) and every input that
the reference path refuses or treats specially go to the reference path, which then raises its own
error word for word. tests/test_resection_fast.py checks that both paths agree to rounding.

Starting values with no user guess (``start="auto"``):

- ``"dlt"``: the direct linear transformation, ``M`` solved linearly from ``U - x lambda = 0``,
  ``V - y lambda = 0`` (Abdel-Aziz & Karara 1971; Hartley & Zisserman, *Multiple View Geometry*,
  2nd ed., sec. 7.1, with their point normalisation), then decomposed into ``K R^T [I | -Xs]``:
  ``Xs = -M[:, :3]^-1 M[:, 3]`` and ``R^T`` the nearest rotation (polar decomposition) to
  ``K^-1 M[:, :3]`` (the link the seed paper draws between DLT and collinearity). Needs >= 6
  non-coplanar points.
- ``"planar"``: coplanar (or nearly flat) control: the plane-to-image homography decomposed into
  ``R`` and ``Xs`` (Zhang 2000, "A flexible new technique for camera calibration", sec. 3.1),
  >= 4 points.
- ``"vertical"``: a near-vertical aerial photograph (phi = omega = 0): a 2-D similarity of the
  photo to the ground gives kappa, the flying height and (Xs, Ys), as in the Chinese textbooks'
  starting values (Wang Zhizhuo, *Principles of Photogrammetry*, ch. on space resection).
- ``"p3p"``: Grunert's three-point solution (Haralick, Lee, Ottenberg & Noelle 1994, "Review and
  analysis of solutions of the three point perspective pose estimation problem", IJCV 13(3),
  sec. 2.1), the root agreeing best with the other points; used for 4-5 non-coplanar points and
  as the minimal solver of :func:`resect_robust` (RANSAC, Fischler & Bolles 1981).

Conventions: photo coordinates in mm, x right, y up (``conventions.camera``); object coordinates
in metres (or any object unit); angles in radians; residuals are observed minus computed, mm.
Large (UTM-sized) object coordinates are shifted by their centroid internally (an exact change
of origin that keeps the normal equations well conditioned); results are in the caller's frame.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from . import rotations as _rot
from .camera import BehindCameraError, Exterior, Interior
from .matrix_model import jacobians_batch, projection_matrix
from ._arrays import as_float_array

__all__ = [
    "ResectionResult",
    "BatchResectionResult",
    "ResectionError",
    "resect",
    "resect_batch",
    "resect_robust",
    "dlt_start",
    "p3p",
    "COPLANAR_RATIO",
    "COLLINEAR_RATIO",
]

#: Smallest-to-largest singular value ratio of the centred control points below which they count
#: as coplanar: the DLT refuses them and ``start="auto"`` uses the planar start.
COPLANAR_RATIO = 1e-3
#: Ratio below which ``start="auto"`` still prefers the planar start (nearly flat terrain makes the
#: 11-parameter DLT ill-conditioned long before it is singular).
FLAT_RATIO = 0.05
#: Middle-to-largest singular value ratio below which the control points count as collinear (the
#: pose is then not determined: rotation about the line is free).
COLLINEAR_RATIO = 1e-6
#: |correlation| of a self-calibrated interior parameter with another parameter above which the
#: result carries a warning that the geometry does not separate them (flat ground: f and Zs).
CORRELATION_WARNING = 0.99

_INTERIOR_NAMES = ("f", "x0", "y0")
#: Convergence: Gauss-Newton predicted cost decrease relative to the cost (see ``_lm_batch``).
_RTOL_COST = 1e-12
_RTOL_FLOOR = 1e-9


class ResectionError(ValueError):
    """Resection could not produce an answer (no valid start, no converged solution on request)."""


@dataclass(frozen=True, eq=False)
class ResectionResult:
    """Outcome of one image's resection.

    Attributes
    ----------
    exterior : the estimated exterior orientation, rotation in the requested system.
    interior : the interior used; with self-calibration, the estimated one.
    sigma0 : a-posteriori standard deviation of unit weight, ``sqrt(v^T P v / r)``: mm when
        ``sigma_xy`` is not given (unit weights), otherwise dimensionless (1 = as assumed).
        None when the redundancy r is 0 (3 points, nothing to estimate it from).
    covariance : ``(6, 6)`` covariance of (Xs, Ys, Zs, rotation params of ``covariance_system``),
        ``sigma0^2 N^-1`` (object unit^2, rad^2); None when sigma0 is None.
    covariance_full : ``(u, u)``: as ``covariance`` plus the self-calibrated interior (mm).
    std : ``(u,)`` standard deviations, ``sqrt(diag(covariance_full))``.
    parameter_names : the ``u`` names, in the order of ``covariance_full``.
    covariance_system : rotation system of the covariance: the requested one, except for the
        4-parameter quaternion whose pose is estimated (and its covariance given) in axis-angle.
    residuals : ``(N, 2)`` observed minus computed photo coordinates, mm (all points, inliers or not).
    iterations, converged, reason : the iteration count, whether the convergence test was met,
        and why the iteration stopped (a non-converged result says so and is never silent).
    redundancy : ``2 n_used - u``.
    inliers : ``(N,)`` bool, the observations used (all for a plain resection).
    start : the starting-value method used (``"dlt"``, ``"planar"``, ``"vertical"``, ``"p3p"``,
        ``"user"``).
    warnings : notes on the geometry (high correlations, poor determination).
    """

    exterior: Exterior
    interior: Interior
    sigma0: float | None
    covariance: np.ndarray | None
    covariance_full: np.ndarray | None
    std: np.ndarray | None
    parameter_names: tuple[str, ...]
    covariance_system: str
    residuals: np.ndarray
    iterations: int
    converged: bool
    reason: str
    redundancy: int
    inliers: np.ndarray
    start: str
    warnings: tuple[str, ...] = field(default=())

    @property
    def rms(self) -> float:
        """RMS of the inlier residuals (both coordinates), mm."""
        v = self.residuals[self.inliers]
        return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")

    @property
    def correlation(self) -> np.ndarray | None:
        """``(u, u)`` correlation matrix of the estimated parameters."""
        if self.covariance_full is None:
            return None
        d = np.sqrt(np.diag(self.covariance_full))
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.covariance_full / np.outer(d, d)

    def __repr__(self) -> str:
        e = self.exterior
        return (
            f"ResectionResult(position={e.position.tolist()}, rotation={e.rotation.tolist()} "
            f"({e.system}), sigma0={self.sigma0}, iterations={self.iterations}, "
            f"converged={self.converged}, reason={self.reason!r})"
        )


# --------------------------------------------------------------------------------------------
# input validation


def _check_points(xy_photo, X_world) -> tuple[np.ndarray, np.ndarray]:
    xy = as_float_array(xy_photo, "xy_photo (mm)", (2,))
    X = as_float_array(X_world, "X_world", (3,))
    if xy.ndim != 2 or X.ndim != 2:
        raise ValueError(f"xy_photo must be (N, 2) and X_world (N, 3), got shapes {xy.shape} and {X.shape}")
    if xy.shape[0] != X.shape[0]:
        raise ValueError(f"xy_photo has {xy.shape[0]} points but X_world has {X.shape[0]}; they must pair up")
    if xy.shape[0] < 3:
        raise ValueError(f"space resection needs at least 3 control points, got {xy.shape[0]}")
    return xy, X


def _check_duplicates(X: np.ndarray, offset_idx: np.ndarray | None = None) -> None:
    _, first, counts = np.unique(X, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = X[first[counts > 1][0]]
        idx = np.flatnonzero(np.all(X == dup, axis=1))
        if offset_idx is not None:
            idx = offset_idx[idx]
        raise ValueError(
            f"duplicated control point: X_world rows {idx.tolist()} are the same point {dup.tolist()}; "
            "a point used twice fakes redundancy, give each control point once"
        )


def _shape_ratios(X: np.ndarray) -> tuple[float, float]:
    """Singular value ratios ``(s2/s1, s3/s1)`` of the centred points (collinear, coplanar)."""
    s = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    if s[0] == 0:
        return 0.0, 0.0
    return float(s[1] / s[0]), float(s[2] / s[0])


def _check_geometry(X: np.ndarray) -> tuple[float, float]:
    lin, plan = _shape_ratios(X)
    if lin < COLLINEAR_RATIO:
        raise ValueError(
            f"control points are collinear (spread ratio s2/s1 = {lin:.3g} < {COLLINEAR_RATIO:g}): "
            "the rotation about their line is not determined; add points off the line"
        )
    return lin, plan


def _interior_arrays(interior, C: int) -> list[Interior]:
    if isinstance(interior, Interior):
        return [interior] * C
    if isinstance(interior, (list, tuple)) and all(isinstance(i, Interior) for i in interior):
        if len(interior) != C:
            raise ValueError(f"{len(interior)} interiors given for {C} cameras")
        return list(interior)
    raise TypeError(f"interior must be a conventions.Interior (or one per camera), got {type(interior).__name__}")


def _check_distortion(interiors: Sequence[Interior]) -> None:
    for i in interiors:
        if i.distortion is not None:
            raise ValueError(
                "resection works on distortion-free photo coordinates; correct the observations "
                "for lens distortion first (interior.distortion is set)"
            )


# --------------------------------------------------------------------------------------------
# segment helpers (observations sorted by camera)


def _segment_sum(values: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Sum of ``values`` (K, ...) over each camera's contiguous run of observations."""
    out = np.add.reduceat(values, starts, axis=0)
    out[counts == 0] = 0.0
    return out


# accumulation kernels: per-camera sums of observation blocks (J^T W J, J^T W v) and the
# residuals of the collinearity projection. numba is a declared dependency; the NumPy branch is the
# reference with the same arithmetic.

try:
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

if _numba is not None:

    @_numba.njit(cache=True, nogil=True)
    def _nb_normals(J, v, w, cam, C):  # pragma: no cover - jitted
        K, r, u = J.shape
        N = np.zeros((C, u, u))
        g = np.zeros((C, u))
        for k in range(K):
            c = cam[k]
            for q in range(r):
                wq = w[k, q]
                for i in range(u):
                    a = J[k, q, i] * wq
                    g[c, i] += a * v[k, q]
                    for j in range(i, u):
                        N[c, i, j] += a * J[k, q, j]
        for c in range(C):
            for i in range(u):
                for j in range(i):
                    N[c, i, j] = N[c, j, i]
        return N, g

    @_numba.njit(cache=True, nogil=True)
    def _nb_residuals(M, X, xy_obs, x0, y0, w, cam, C):  # pragma: no cover - jitted
        """v = xy_obs - (x0 + U / lambda, y0 + V / lambda) with (U, V, lambda) = M [X, 1]."""
        K = X.shape[0]
        v = np.empty((K, 2))
        cost = np.zeros(C)
        behind = np.zeros(C, dtype=np.int64)
        for k in range(K):
            c = cam[k]
            U = M[c, 0, 0] * X[k, 0] + M[c, 0, 1] * X[k, 1] + M[c, 0, 2] * X[k, 2] + M[c, 0, 3]
            V = M[c, 1, 0] * X[k, 0] + M[c, 1, 1] * X[k, 1] + M[c, 1, 2] * X[k, 2] + M[c, 1, 3]
            L = M[c, 2, 0] * X[k, 0] + M[c, 2, 1] * X[k, 1] + M[c, 2, 2] * X[k, 2] + M[c, 2, 3]
            if not (L < 0.0):
                behind[c] += 1
                v[k, 0] = np.nan
                v[k, 1] = np.nan
                continue
            v[k, 0] = xy_obs[k, 0] - (x0[c] + U / L)
            v[k, 1] = xy_obs[k, 1] - (y0[c] + V / L)
            cost[c] += w[k, 0] * v[k, 0] ** 2 + w[k, 1] * v[k, 1] ** 2
        return v, cost, behind


def _normals(J, v, w, cam, starts, counts, C, uniform=False):
    """``N = sum J^T W J`` (C, u, u) and ``g = sum J^T W v`` (C, u) per camera.

    ``uniform``: every camera has the same number of consecutive observations, so the sums are
    one batched matrix product.
    """
    if uniform:
        sw = np.sqrt(w)
        Jw = (J * sw[:, :, None]).reshape(C, -1, J.shape[-1])
        JwT = np.ascontiguousarray(np.swapaxes(Jw, 1, 2))  # contiguous operands: batched BLAS
        return JwT @ Jw, (JwT @ (v * sw).reshape(C, -1, 1))[..., 0]
    if _numba is not None:
        return _nb_normals(np.ascontiguousarray(J), np.ascontiguousarray(v), np.ascontiguousarray(w), cam, C)
    Jw = J * w[:, :, None]  # pragma: no cover
    return (_segment_sum(np.einsum("kri,krj->kij", Jw, J), starts, counts),
            _segment_sum(np.einsum("kri,kr->ki", Jw, v), starts, counts))


def _gram(rows, cam, starts, counts, C):
    """``sum rows^T rows`` per camera: (K, r, m) -> (C, m, m)."""
    K, r, m = rows.shape
    if _numba is not None:
        return _nb_normals(np.ascontiguousarray(rows), np.zeros((K, r)), np.ones((K, r)), cam, C)[0]
    return _segment_sum(np.einsum("kri,krj->kij", rows, rows), starts, counts)  # pragma: no cover


def _residuals(M, X, xy_obs, x0, y0, w, cam, starts, counts, C):
    """Residuals (K, 2) (NaN where lambda >= 0), weighted cost (C,), points behind (C,)."""
    if _numba is not None:
        return _nb_residuals(np.ascontiguousarray(M), X, xy_obs, x0, y0, w, cam, C)
    Xh = np.concatenate([X, np.ones((X.shape[0], 1))], axis=1)  # pragma: no cover
    UVL = np.einsum("kij,kj->ki", M[cam], Xh)
    lam = UVL[:, 2]
    ok = lam < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        v = xy_obs - (UVL[:, :2] / lam[:, None] + np.stack([x0[cam], y0[cam]], axis=1))
    v[~ok] = np.nan
    cost = _segment_sum(np.where(ok, np.sum(w * v**2, axis=1), 0.0), starts, counts)
    return v, cost, _segment_sum((~ok).astype(np.int64), starts, counts)


# --------------------------------------------------------------------------------------------
# starting values


def _rotation_from_RT(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest rotation to ``B`` (..., 3, 3) (polar decomposition) and ``det(B)``."""
    U, _, Vt = np.linalg.svd(B)
    Q = U @ Vt
    d = np.linalg.det(Q)
    U = U.copy()
    U[..., :, 2] *= np.sign(d)[..., None]
    return U @ Vt, np.linalg.det(B)


def _dlt_M(xy_red, X, cam, starts, counts, C):
    """Batched DLT: ``M`` (C, 3, 4) from reduced photo coords and (shifted) object points.

    Hartley normalisation per camera; the null vector of the 2n x 12 design from the normal
    matrix ``A^T A`` (12 x 12, per camera, by ``eigh``), which is accurate enough for a start.
    """
    n = np.maximum(counts, 1)[:, None]
    cX = _segment_sum(X, starts, counts) / n
    cx = _segment_sum(xy_red, starts, counts) / n
    dX = X - cX[cam]
    dx = xy_red - cx[cam]
    sX = np.sqrt(3.0) / np.maximum(np.sqrt(_segment_sum(np.sum(dX**2, axis=1), starts, counts) / n[:, 0]), 1e-300)
    sx = np.sqrt(2.0) / np.maximum(np.sqrt(_segment_sum(np.sum(dx**2, axis=1), starts, counts) / n[:, 0]), 1e-300)
    Xn = dX * sX[cam, None]
    xn = dx * sx[cam, None]
    K = X.shape[0]
    Xh = np.concatenate([Xn, np.ones((K, 1))], axis=1)
    rows = np.zeros((K, 2, 12))
    rows[:, 0, 0:4] = Xh
    rows[:, 1, 4:8] = Xh
    rows[:, 0, 8:12] = -xn[:, 0:1] * Xh
    rows[:, 1, 8:12] = -xn[:, 1:2] * Xh
    AtA = _gram(rows, cam, starts, counts, C)
    _, vec = np.linalg.eigh(AtA)
    Mn = vec[:, :, 0].reshape(C, 3, 4)
    # undo the normalisation: x_n = Tx x, X_n = TX X  =>  M = Tx^-1 Mn TX
    TX = np.zeros((C, 4, 4))
    TX[:, [0, 1, 2], [0, 1, 2]] = sX[:, None]
    TX[:, :3, 3] = -sX[:, None] * cX
    TX[:, 3, 3] = 1.0
    Txi = np.zeros((C, 3, 3))
    Txi[:, [0, 1], [0, 1]] = 1.0 / sx[:, None]
    Txi[:, :2, 2] = cx
    Txi[:, 2, 2] = 1.0
    return Txi @ Mn @ TX


def _decompose_M(M, f, X, cam, counts):
    """``M`` (C, 3, 4) -> (R_world_from_cam (C, 3, 3), Xs (C, 3), ok (C,)) with ``K = diag(-f, -f, 1)``."""
    A = M[:, :, :3]
    b = M[:, :, 3]
    ok = np.abs(np.linalg.det(A)) > 0
    A_safe = np.where(ok[:, None, None], A, np.eye(3))
    Xs = -np.linalg.solve(A_safe, b[..., None])[..., 0]
    # the sign of M is arbitrary: choose it so that lambda < 0 (points in front, PG frame)
    lam = np.einsum("kj,kj->k", M[cam, 2, :3], X) + M[cam, 2, 3]
    neg = _segment_sum((lam < 0).astype(float), np.r_[0, np.cumsum(counts)[:-1]], counts)
    flip = neg < counts / 2.0
    A = np.where(flip[:, None, None], -A, A)
    Kinv = np.zeros((M.shape[0], 3, 3))
    Kinv[:, 0, 0] = -1.0 / f
    Kinv[:, 1, 1] = -1.0 / f
    Kinv[:, 2, 2] = 1.0
    RT, det = _rotation_from_RT(Kinv @ A)
    ok &= det > 0  # a negative determinant is a mirrored camera: no valid start
    return np.swapaxes(RT, -1, -2), Xs, ok


def _planar_start(xy_red, X, f, cam, starts, counts, C):
    """Batched homography start for (nearly) coplanar points: (R, Xs, ok)."""
    n = np.maximum(counts, 1)[:, None]
    cX = _segment_sum(X, starts, counts) / n
    dX = X - cX[cam]
    cov = _segment_sum(np.einsum("ki,kj->kij", dX, dX), starts, counts)
    _, evec = np.linalg.eigh(cov)  # ascending: last two span the plane, first is its normal
    u_ax, v_ax = evec[:, :, 2], evec[:, :, 1]
    w_ax = np.cross(u_ax, v_ax)
    ab = np.stack([np.einsum("ki,ki->k", dX, u_ax[cam]), np.einsum("ki,ki->k", dX, v_ax[cam])], axis=1)
    # image rays in the PG frame: r = (x, y, -f) / f  ~  [R^T u, R^T v, R^T (O - Xs)] [a, b, 1]
    sab = np.sqrt(2.0) / np.maximum(np.sqrt(_segment_sum(np.sum(ab**2, axis=1), starts, counts) / n[:, 0]), 1e-300)
    abn = ab * sab[cam, None]
    r = np.concatenate([xy_red / f[cam, None], -np.ones((X.shape[0], 1))], axis=1)
    h = np.concatenate([abn, np.ones((X.shape[0], 1))], axis=1)
    # r x (H h) = 0: two independent rows per point, 9 unknowns
    rows = np.zeros((X.shape[0], 2, 9))
    # row 1: r3 * (H h)_1 - r1 * (H h)_3 ; row 2: r3 * (H h)_2 - r2 * (H h)_3
    rows[:, 0, 0:3] = r[:, 2:3] * h
    rows[:, 0, 6:9] = -r[:, 0:1] * h
    rows[:, 1, 3:6] = r[:, 2:3] * h
    rows[:, 1, 6:9] = -r[:, 1:2] * h
    AtA = _gram(rows, cam, starts, counts, C)
    _, vec = np.linalg.eigh(AtA)
    Hn = vec[:, :, 0].reshape(C, 3, 3)
    S = np.zeros((C, 3, 3))
    S[:, 0, 0] = sab
    S[:, 1, 1] = sab
    S[:, 2, 2] = 1.0
    H = Hn @ S
    # sign: r and H h point the same way (both along +ray)
    Hh = np.einsum("kij,kj->ki", H[cam], np.concatenate([ab, np.ones((X.shape[0], 1))], axis=1))
    agree = _segment_sum((np.einsum("ki,ki->k", Hh, r) > 0).astype(float), starts, counts)
    H = np.where((agree < counts / 2.0)[:, None, None], -H, H)
    scale = 0.5 * (np.linalg.norm(H[:, :, 0], axis=1) + np.linalg.norm(H[:, :, 1], axis=1))
    ok = scale > 0
    scale = np.where(ok, scale, 1.0)
    r1 = H[:, :, 0] / scale[:, None]
    r2 = H[:, :, 1] / scale[:, None]
    t = H[:, :, 2] / scale[:, None]
    B = np.stack([r1, r2, np.cross(r1, r2)], axis=2)  # ~ R^T [u v w]
    UVW = np.stack([u_ax, v_ax, w_ax], axis=2)
    RT, det = _rotation_from_RT(B @ np.swapaxes(UVW, -1, -2))
    R = np.swapaxes(RT, -1, -2)
    Xs = cX - np.einsum("kij,kj->ki", R, t)  # t = R^T (O - Xs)
    return R, Xs, ok & (det > 0)


def _vertical_start(xy_red, X, f, cam, starts, counts, C):
    """Batched near-vertical start (phi = omega = 0): similarity photo -> ground gives kappa, H."""
    n = np.maximum(counts, 1)
    z = xy_red[:, 0] + 1j * xy_red[:, 1]
    w = X[:, 0] + 1j * X[:, 1]
    zc = _segment_sum(z, starts, counts) / n
    wc = _segment_sum(w, starts, counts) / n
    dz = z - zc[cam]
    dw = w - wc[cam]
    a = _segment_sum(np.conj(dz) * dw, starts, counts) / np.maximum(_segment_sum(np.abs(dz) ** 2, starts, counts), 1e-300)
    kappa = np.angle(a)
    Hgt = np.abs(a) * f
    b = wc - a * zc
    Zm = _segment_sum(X[:, 2], starts, counts) / n
    Xs = np.stack([b.real, b.imag, Zm + Hgt], axis=1)
    R = _rot.rz(kappa)
    return R, Xs, np.abs(a) > 0


def p3p(bearings_cam, X_world) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grunert's P3P, batched over leading dims.

    Parameters
    ----------
    bearings_cam : ``(..., 3, 3)`` unit ray directions (rows) in the camera (PG) frame, towards
        the three points (for photo coordinates: ``(x - x0, y - y0, -f)`` normalised).
    X_world : ``(..., 3, 3)`` the three object points (rows).

    Returns
    -------
    R_world_from_cam : ``(..., 4, 3, 3)``, Xs : ``(..., 4, 3)``, valid : ``(..., 4)`` bool
        (up to four real solutions; invalid slots hold the identity and zeros).

    Source: Haralick et al. 1994 (IJCV 13(3)), sec. 2.1, Grunert's quartic in ``v = s3 / s1``;
    roots from the eigenvalues of the companion matrix, batched.
    """
    j = np.asarray(bearings_cam, dtype=np.float64)
    P = np.asarray(X_world, dtype=np.float64)
    lead = j.shape[:-2]
    j = j.reshape(-1, 3, 3)
    P = P.reshape(-1, 3, 3)
    S = j.shape[0]
    j = j / np.linalg.norm(j, axis=-1, keepdims=True)
    a2 = np.sum((P[:, 1] - P[:, 2]) ** 2, axis=-1)
    b2 = np.sum((P[:, 0] - P[:, 2]) ** 2, axis=-1)
    c2 = np.sum((P[:, 0] - P[:, 1]) ** 2, axis=-1)
    ca = np.sum(j[:, 1] * j[:, 2], axis=-1)  # cos alpha: between rays 2 and 3
    cb = np.sum(j[:, 0] * j[:, 2], axis=-1)  # cos beta: rays 1 and 3
    cg = np.sum(j[:, 0] * j[:, 1], axis=-1)  # cos gamma: rays 1 and 2
    with np.errstate(divide="ignore", invalid="ignore"):
        q = (a2 - c2) / b2
        p = (a2 + c2) / b2
        A4 = (q - 1) ** 2 - 4 * c2 / b2 * ca**2
        A3 = 4 * (q * (1 - q) * cb - (1 - p) * ca * cg + 2 * c2 / b2 * ca**2 * cb)
        A2 = 2 * (q**2 - 1 + 2 * q**2 * cb**2 + 2 * (b2 - c2) / b2 * ca**2 - 4 * p * ca * cb * cg + 2 * (b2 - a2) / b2 * cg**2)
        A1 = 4 * (-q * (1 + q) * cb + 2 * a2 / b2 * cg**2 * cb - (1 - p) * ca * cg)
        A0 = (1 + q) ** 2 - 4 * a2 / b2 * cg**2
        coef = np.stack([A3, A2, A1, A0], axis=-1) / A4[:, None]
    good = np.all(np.isfinite(coef), axis=-1)
    coef = np.where(good[:, None], coef, 0.0)
    comp = np.zeros((S, 4, 4))
    comp[:, 0, :] = -coef
    comp[:, 1, 0] = comp[:, 2, 1] = comp[:, 3, 2] = 1.0
    roots = np.linalg.eigvals(comp)  # (S, 4)
    scale = np.maximum(1.0, np.abs(roots))
    real = (np.abs(roots.imag) <= 1e-8 * scale) & good[:, None]
    v = roots.real
    with np.errstate(divide="ignore", invalid="ignore"):
        s1sq = b2[:, None] / (1 + v**2 - 2 * v * cb[:, None])
        num = (-1 + q[:, None]) * v**2 - 2 * q[:, None] * cb[:, None] * v + 1 + q[:, None]
        u = num / (2 * (cg[:, None] - v * ca[:, None]))
        s1 = np.sqrt(s1sq)
    valid = real & np.isfinite(u) & np.isfinite(s1) & (s1sq > 0) & (u > 0) & (v > 0)
    dist = np.stack([s1, u * s1, v * s1], axis=-1)  # (S, 4, 3)
    dist = np.where(valid[..., None], dist, 1.0)
    Pc = dist[..., None] * j[:, None, :, :]  # (S, 4, 3, 3): points in the camera frame
    Pw = np.broadcast_to(P[:, None], Pc.shape)
    # absolute orientation Pw = R Pc + Xs (Kabsch / Horn 1987)
    mc = Pc.mean(axis=-2, keepdims=True)
    mw = Pw.mean(axis=-2, keepdims=True)
    Hm = np.swapaxes(Pc - mc, -1, -2) @ (Pw - mw)  # sum p_c p_w^T
    U, _, Vt = np.linalg.svd(Hm)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)))
    D = np.zeros(d.shape + (3, 3))
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = d
    R = np.swapaxes(Vt, -1, -2) @ D @ np.swapaxes(U, -1, -2)
    Xs = mw[..., 0, :] - np.einsum("...ij,...j->...i", R, mc[..., 0, :])
    R = np.where(valid[..., None, None], R, np.eye(3))
    Xs = np.where(valid[..., None], Xs, 0.0)
    return R.reshape(lead + (4, 3, 3)), Xs.reshape(lead + (4, 3)), valid.reshape(lead + (4,))


def _project_many(R, Xs, f, X, xy_red_obs=None):
    """Reduced photo coords of X (N, 3) for many poses R (H, 3, 3), Xs (H, 3): (H, N, 2), Zbar (H, N)."""
    d = np.einsum("hji,hnj->hni", R, X[None] - Xs[:, None, :])  # R^T (X - Xs)
    Zbar = d[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = -f * d[..., :2] / Zbar[..., None]
    return xy, Zbar


def _spread_triple(X: np.ndarray) -> np.ndarray:
    """Three indices of well-spread points: farthest from the centroid, farthest from it, then
    largest triangle area."""
    c = X.mean(axis=0)
    i = int(np.argmax(np.sum((X - c) ** 2, axis=1)))
    j = int(np.argmax(np.sum((X - X[i]) ** 2, axis=1)))
    area = np.linalg.norm(np.cross(X - X[i], X[j] - X[i]), axis=1)
    k = int(np.argmax(area))
    return np.array([i, j, k])


def _p3p_start(xy_red, X, f):
    """Single image: P3P on three spread points, the solution with least error on all points."""
    idx = _spread_triple(X)
    rays = np.concatenate([xy_red[idx], -np.full((3, 1), f)], axis=1)
    R, Xs, valid = p3p(rays, X[idx])
    if not np.any(valid):
        return None
    R, Xs = R[valid], Xs[valid]
    xy, Zbar = _project_many(R, Xs, f, X)
    err = np.sum((xy - xy_red[None]) ** 2, axis=(1, 2))
    err = np.where(np.all(Zbar < 0, axis=1) & np.isfinite(err), err, np.inf)
    best = int(np.argmin(err))
    if not np.isfinite(err[best]):
        return None
    return R[best], Xs[best]


def dlt_start(xy_photo, X_world, interior: Interior, *, system: str = "phi-omega-kappa") -> Exterior:
    """Exterior orientation from the DLT alone (>= 6 non-coplanar points), no iteration.

    ``M`` is solved linearly (normalised, Hartley & Zisserman sec. 4.4) and decomposed into
    ``K R^T [I | -Xs]`` with the known ``f``; see the module docstring.
    """
    xy, X = _check_points(xy_photo, X_world)
    if not isinstance(interior, Interior):
        raise TypeError(f"interior must be a conventions.Interior, got {type(interior).__name__}")
    _check_duplicates(X)
    _, plan = _check_geometry(X)
    _require_dlt(X.shape[0], plan)
    origin = X.mean(axis=0)
    Xl = X - origin
    xy_red = xy - np.array([interior.x0, interior.y0])
    n = X.shape[0]
    cam = np.zeros(n, dtype=np.intp)
    starts, counts = np.array([0]), np.array([n])
    M = _dlt_M(xy_red, Xl, cam, starts, counts, 1)
    R, Xs, ok = _decompose_M(M, np.array([interior.f]), Xl, cam, counts)
    if not ok[0]:
        raise ResectionError("the DLT gave a degenerate or mirrored camera (det <= 0): check the data")
    return Exterior.from_matrix(Xs[0] + origin, R[0], system)


def _require_dlt(n: int, plan: float) -> None:
    if n < 6:
        raise ValueError(f"the DLT start needs at least 6 control points, got {n}")
    if plan < COPLANAR_RATIO:
        raise ValueError(
            f"the DLT start needs non-coplanar control points, but they are coplanar (spread ratio "
            f"s3/s1 = {plan:.3g} < {COPLANAR_RATIO:g}); use start='planar' (or 'auto')"
        )


# --------------------------------------------------------------------------------------------
# the batched Gauss-Newton / Levenberg-Marquardt core


@dataclass
class _Solution:
    params: np.ndarray  # (C, u) estimation parameters (positions in the shifted frame)
    N: np.ndarray  # (C, u, u) normal matrices at the solution (undamped)
    v: np.ndarray  # (K, 2) residuals, observed - computed
    cost: np.ndarray  # (C,) sum of weighted squared residuals
    iterations: np.ndarray
    converged: np.ndarray
    reason: list


def _split(params, f, x0, y0, calib_idx):
    """(f, x0, y0) per camera with the self-calibrated columns of ``params`` substituted."""
    vals = [f, x0, y0]
    for j, which in enumerate(calib_idx):
        vals[which] = np.ascontiguousarray(params[:, 6 + j])
    return vals


def _residual_eval(params, system, f, x0, y0, calib_idx, X, xy_obs, w, cam, starts, counts):
    """Residuals, cost and number of points behind the camera, per camera, at ``params``."""
    ff, xx, yy = _split(params, f, x0, y0, calib_idx)
    M = projection_matrix(ff, params[:, :3], _rot.get(system).matrix(params[:, 3:6]))
    return _residuals(M, X, xy_obs, xx, yy, w, cam, starts, counts, params.shape[0])


def _jacobian_eval(params, system, f, x0, y0, calib_idx, X, cam, pt):
    """Model photo coordinates (K, 2) and Jacobian (K, 2, u) from ``matrix_model.jacobians_batch``."""
    ff, xx, yy = _split(params, f, x0, y0, calib_idx)
    if calib_idx:
        xy, A, _, Ci = jacobians_batch(ff, params[:, :3], params[:, 3:6], system, X, cam, pt, x0=xx, y0=yy,
                                       with_interior=True)
        return xy, np.concatenate([A, Ci[:, :, list(calib_idx)]], axis=2)
    xy, A, _ = jacobians_batch(ff, params[:, :3], params[:, 3:6], system, X, cam, pt, x0=xx, y0=yy)
    return xy, A


def _lm_batch(xy_obs, X, w, cam, starts, counts, params0, system, f, x0, y0, calib_idx, *, max_iterations, tol_mm,
              n_real, uniform, mu0=1e-4):
    """Solve all cameras together; observations sorted by camera (``starts``, ``counts``).

    Each iteration: one ``jacobians_batch`` call for all cameras at their accepted parameters,
    the per-camera normal equations ``N dx = g`` (Jacobi-scaled), one batched solve for the
    undamped Gauss-Newton step and one for the damped step ``(N + mu diag N) dx = g``, and one
    residual evaluation of the trial parameters; per camera, the trial is accepted when the cost
    decreases (mu / 10) and rejected otherwise (mu * 10; Marquardt 1963).

    Convergence (per camera): the RMS image-space effect of the undamped Gauss-Newton step,
    ``sqrt(|J dx|^2 / K)``, is at most ``tol_mm``, or the cost decrease it predicts is at most
    1e-12 of the cost (then the parameters are within ``sqrt(1e-12 r)`` standard deviations of
    the optimum, r the redundancy), or a rejected step predicted less than 1e-9 of the cost
    (below the cost's own rounding). A camera whose damping grows past 1e12 without
    a decrease of the cost is reported as stalled, one at ``max_iterations`` as not converged.
    """
    C, u = params0.shape
    K = X.shape[0]
    pt = np.arange(K)
    params = params0.copy()
    mu = np.full(C, mu0)
    iters = np.zeros(C, dtype=int)
    converged = np.zeros(C, dtype=bool)
    done = np.zeros(C, dtype=bool)
    reason = [""] * C
    nobs = np.maximum(2 * n_real, 1)
    eye = np.eye(u)
    _, cost, _ = _residual_eval(params, system, f, x0, y0, calib_idx, X, xy_obs, w, cam, starts, counts)
    need_jac = True
    N = np.zeros((C, u, u))
    for _it in range(max_iterations):
        if need_jac:
            # (re-)linearise at the accepted parameters, all cameras in one call
            xy, J = _jacobian_eval(params, system, f, x0, y0, calib_idx, X, cam, pt)
            N, g = _normals(J, xy_obs - xy, w, cam, starts, counts, C, uniform)
        active = ~done
        iters[active] += 1
        dN = np.einsum("cii->ci", N)
        sc = np.sqrt(np.where(dN > 0, dN, 1.0))
        Ns = N / (sc[:, :, None] * sc[:, None, :])  # Jacobi scaling
        gs = g / sc
        with np.errstate(all="ignore"):
            try:
                dgn = np.linalg.solve(Ns + 1e-15 * eye, gs[..., None])[..., 0] / sc
            except np.linalg.LinAlgError:  # an exactly singular camera: least-norm steps
                dgn = np.stack([np.linalg.lstsq(Ns[c], gs[c], rcond=None)[0] for c in range(C)]) / sc
            dlm = np.linalg.solve(Ns + mu[:, None, None] * eye, gs[..., None])[..., 0] / sc
        pred = np.maximum(np.einsum("ci,ci->c", dgn, g), 0.0)  # GN-predicted cost decrease dx^T N dx
        step_rms = np.sqrt(pred / nobs)
        finite = np.all(np.isfinite(dgn), axis=1)
        small = active & finite & ((step_rms <= tol_mm) | (pred <= _RTOL_COST * cost))
        delta = np.where(small[:, None], dgn, dlm)
        delta = np.where((active & np.all(np.isfinite(delta), axis=1))[:, None], delta, 0.0)
        trial = params + delta
        _, cost_t, behind = _residual_eval(trial, system, f, x0, y0, calib_idx, X, xy_obs, w, cam, starts, counts)
        cost_t = np.where((behind > 0) | ~np.isfinite(cost_t), np.inf, cost_t)
        accept = active & ((cost_t < cost) | (small & (cost_t <= cost * (1 + 1e-12) + 1e-30)))
        params = np.where(accept[:, None], trial, params)
        cost = np.where(accept, cost_t, cost)
        mu = np.where(accept, np.maximum(mu * 0.1, 1e-12), mu * 10.0)
        # a rejected step whose predicted gain is below what the cost can resolve (its rounding is
        # ~1e-13 relative: sums of squares of residuals computed from ~10 mm coordinates) is the optimum
        floor = active & ~small & ~accept & finite & (pred <= _RTOL_FLOOR * cost)
        for c in np.flatnonzero(small):
            reason[c] = (f"converged: Gauss-Newton step {step_rms[c]:.2e} mm (tol {tol_mm:g} mm), "
                         f"predicted cost decrease {pred[c] / max(cost[c], 1e-300):.1e} relative")
        for c in np.flatnonzero(floor):
            reason[c] = (f"converged: the Gauss-Newton step ({step_rms[c]:.2e} mm) predicts a cost decrease of "
                         f"{pred[c] / max(cost[c], 1e-300):.1e} relative, below the cost's rounding")
        newly = small | floor
        converged |= newly
        stalled = active & ~newly & (mu > 1e12)
        for c in np.flatnonzero(stalled):
            reason[c] = f"stalled: no cost decrease with damping mu = {mu[c]:.1e} (step {step_rms[c]:.2e} mm)"
        done |= newly | stalled
        if done.all():
            break
        need_jac = bool(np.any(accept & ~done))
    if not done.all():
        # out of iterations: linearise at the final parameters for the covariance
        xy, J = _jacobian_eval(params, system, f, x0, y0, calib_idx, X, cam, pt)
        N, _ = _normals(J, xy_obs - xy, w, cam, starts, counts, C, uniform)
    # (converged cameras: N is from the linearisation before their last step, which moved the
    # image by less than the tolerance, so the covariance is that of the final parameters)
    v, cost, _ = _residual_eval(params, system, f, x0, y0, calib_idx, X, xy_obs, w, cam, starts, counts)
    for c in np.flatnonzero(~done):
        reason[c] = f"not converged: max_iterations = {max_iterations} reached"
    return _Solution(params, N, v, cost, iters, converged, reason)


# --------------------------------------------------------------------------------------------
# the compiled fast path (numba): the whole Gauss-Newton / Levenberg-Marquardt loop of every
# image in compiled code, the same algorithm, convergence rule, damping and covariance as the
# NumPy reference path above (``_lm_batch`` / ``_results``), without per-iteration Python.
#
# Rotation systems the kernel knows (codes); any other system (a user-registered one, a
# ``right_perturbation(R0)`` instance) and self-calibration run on the reference path. The
# kernel evaluates the registry's own formulas (conventions.rotations), written out for one
# camera; tests/test_resection_fast.py checks them against the registry.

_ROT_CODES = {"phi-omega-kappa": 0, "omega-phi-kappa": 1, "axis-angle": 2, "cayley": 3, "opencv-rvec": 4,
              "local-perturbation": 2}  # registered local-perturbation has R0 = I: R = I @ Exp(d), exactly axis-angle
_OUT_QUATERNION = 5
# status codes of the kernel per image: anything but OK sends the whole call to the reference path,
# which then raises its own error (or handles the case) exactly as without the fast path
_ST_OK, _ST_START_FAILED, _ST_BEHIND, _ST_SINGULAR, _ST_CONVERT, _ST_BAD_INPUT, _ST_NEED_START = 0, 1, 2, 3, 4, 5, 6
# start methods of the kernel per image: the DLT (compiled), a given start (params0), the rule of
# start="auto" (the DLT where it applies, else _ST_NEED_START: the start is made in NumPy and the
# image solved in a second call), and skip (an image solved in the first call)
_M_DLT, _M_GIVEN, _M_AUTO, _M_SKIP, _M_PLANAR = 0, 1, 2, 3, 4
_M_NAMES = {_M_DLT: "dlt", _M_PLANAR: "planar"}  # the starts the kernel makes
# per-image output layout of the kernel: floats F (C, _F_SIZE) and ints I (C, _I_SIZE); F[_F_COND] is
# the normal matrix's condition number where it reaches the warning level 1e12, an upper bound below it
_F_PARAMS, _F_COV, _F_STD, _F_SIGMA0, _F_COND, _F_COST, _F_INFO, _F_ROT, _F_LIN, _F_PLAN, _F_SIZE = (
    0, 6, 42, 48, 49, 50, 51, 54, 58, 59, 60)
_I_ITERATIONS, _I_CONVERGED, _I_REASON, _I_STATUS, _I_BEHIND, _I_METHOD, _I_SIZE = 0, 1, 2, 3, 4, 5, 6
# reason codes (strings formatted in Python, as the reference path words them)
_RS_SMALL, _RS_FLOOR, _RS_STALLED, _RS_MAXIT = 0, 1, 2, 3


def _rot_code(system) -> int | None:
    """The kernel's code of a registered system (by identity with the registry entry), else None."""
    sys_ = _rot.get(system)
    code = _ROT_CODES.get(sys_.name)
    if code is None or _rot.get(sys_.name) is not sys_:
        return None
    return code


if _numba is not None:
    _njit = _numba.njit(cache=True, nogil=True, boundscheck=False)
    _njit_inline = _numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
    from numba import uintp as _uintp

    @_njit
    def _nb_elementary(a, axis, R, D, sign):  # pragma: no cover - jitted
        """rotations._elementary(a, axis) into R, D (D scaled by ``sign``, the chain rule of -a)."""
        c = np.cos(a)
        s = np.sin(a)
        for i in range(3):
            for j in range(3):
                R[i, j] = 0.0
                D[i, j] = 0.0
        if axis == 0:
            i, j = 1, 2
        elif axis == 1:
            i, j = 2, 0
        else:
            i, j = 0, 1
        R[axis, axis] = 1.0
        R[i, i] = c
        R[j, j] = c
        R[i, j] = -s
        R[j, i] = s
        D[i, i] = -s * sign
        D[j, j] = -s * sign
        D[i, j] = -c * sign
        D[j, i] = c * sign

    @_njit
    def _nb_mm(A, B, out):  # pragma: no cover - jitted
        for i in range(3):
            for j in range(3):
                out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]

    @_njit
    def _nb_mmm(A, B, C, out, tmp):  # pragma: no cover - jitted
        _nb_mm(A, B, tmp)
        _nb_mm(tmp, C, out)

    @_njit
    def _nb_quat_poly(q, P, dP):  # pragma: no cover - jitted
        """rotations._quat_poly: P(q) (3, 3) and dP/dq (4, 3, 3)."""
        w, x, y, z = q[0], q[1], q[2], q[3]
        P[0, 0] = w * w + x * x - y * y - z * z
        P[0, 1] = 2 * (x * y - w * z)
        P[0, 2] = 2 * (x * z + w * y)
        P[1, 0] = 2 * (x * y + w * z)
        P[1, 1] = w * w - x * x + y * y - z * z
        P[1, 2] = 2 * (y * z - w * x)
        P[2, 0] = 2 * (x * z - w * y)
        P[2, 1] = 2 * (y * z + w * x)
        P[2, 2] = w * w - x * x - y * y + z * z
        dP[0, 0, 0], dP[0, 0, 1], dP[0, 0, 2] = w, -z, y
        dP[0, 1, 0], dP[0, 1, 1], dP[0, 1, 2] = z, w, -x
        dP[0, 2, 0], dP[0, 2, 1], dP[0, 2, 2] = -y, x, w
        dP[1, 0, 0], dP[1, 0, 1], dP[1, 0, 2] = x, y, z
        dP[1, 1, 0], dP[1, 1, 1], dP[1, 1, 2] = y, -x, -w
        dP[1, 2, 0], dP[1, 2, 1], dP[1, 2, 2] = z, w, -x
        dP[2, 0, 0], dP[2, 0, 1], dP[2, 0, 2] = -y, x, w
        dP[2, 1, 0], dP[2, 1, 1], dP[2, 1, 2] = x, y, z
        dP[2, 2, 0], dP[2, 2, 1], dP[2, 2, 2] = -w, z, -y
        dP[3, 0, 0], dP[3, 0, 1], dP[3, 0, 2] = -z, -w, x
        dP[3, 1, 0], dP[3, 1, 1], dP[3, 1, 2] = w, -z, y
        dP[3, 2, 0], dP[3, 2, 1], dP[3, 2, 2] = x, y, z
        for k in range(4):
            for i in range(3):
                for j in range(3):
                    dP[k, i, j] *= 2.0

    @_njit
    def _nb_axis_angle(r, R, D):  # pragma: no cover - jitted
        """rotations._axis_angle_matrix / _axis_angle_d_matrix (through the unit quaternion)."""
        theta = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        if theta < 1e-2:
            s = 0.5 - theta**2 / 48 + theta**4 / 3840
            ds = -1.0 / 24 + theta**2 / 960 - theta**4 / 107520
        else:
            h = theta / 2
            s = np.sin(h) / theta
            ds = (h * np.cos(h) - np.sin(h)) / theta**3
        q = np.empty(4)
        q[0] = np.cos(theta / 2)
        for i in range(3):
            q[1 + i] = s * r[i]
        dq = np.zeros((4, 3))  # dq_k / dr_i
        for i in range(3):
            dq[0, i] = -(s / 2) * r[i]
            for k in range(3):
                dq[1 + k, i] = (s if k == i else 0.0) + ds * r[k] * r[i]
        dP = np.empty((4, 3, 3))
        _nb_quat_poly(q, R, dP)
        for i in range(3):
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for k in range(4):
                        acc += dq[k, i] * dP[k, a, b]
                    D[i, a, b] = acc

    @_njit
    def _nb_elem_t(a, axis):  # pragma: no cover - jitted
        """The elementary rotation about ``axis`` by ``a`` and its derivative d/da, as row-major
        9-tuples (the same matrices as :func:`_nb_elementary`)."""
        c, s = np.cos(a), np.sin(a)
        if axis == 0:
            return (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c), (0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)
        if axis == 1:
            return (c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c), (-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)
        return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0), (-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)

    @_njit
    def _nb_mm_t(A, B):  # pragma: no cover - jitted
        """Product of two row-major 3 x 3 matrices held as 9-tuples."""
        return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
                A[0] * B[2] + A[1] * B[5] + A[2] * B[8], A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
                A[3] * B[1] + A[4] * B[4] + A[5] * B[7], A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
                A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
                A[6] * B[2] + A[7] * B[5] + A[8] * B[8])

    @_njit
    def _nb_euler(code, a0, a1, a2, R, D):  # pragma: no cover - jitted
        """:func:`_nb_rotation` for phi-omega-kappa (code 0: Ry(-phi) Rx(omega) Rz(kappa)) and
        omega-phi-kappa (code 1: Rx(omega) Ry(phi) Rz(kappa)): R = A B C, dR/dp = (dA B C, A dB C,
        A B dC), the same products as the array form, held in tuples (registers, no allocation)."""
        if code == 0:
            A, dA = _nb_elem_t(-a0, 1)
            dA = (-dA[0], -dA[1], -dA[2], -dA[3], -dA[4], -dA[5], -dA[6], -dA[7], -dA[8])  # d(-phi)/dphi
            B, dB = _nb_elem_t(a1, 0)
        else:
            A, dA = _nb_elem_t(a0, 0)
            B, dB = _nb_elem_t(a1, 1)
        C, dC = _nb_elem_t(a2, 2)
        BC = _nb_mm_t(B, C)
        AB = _nb_mm_t(A, B)
        Rt = _nb_mm_t(A, BC)
        D0 = _nb_mm_t(dA, BC)
        D1 = _nb_mm_t(_nb_mm_t(A, dB), C)
        D2 = _nb_mm_t(AB, dC)
        for i in range(3):
            for j in range(3):
                R[i, j] = Rt[3 * i + j]
                D[0, i, j] = D0[3 * i + j]
                D[1, i, j] = D1[3 * i + j]
                D[2, i, j] = D2[3 * i + j]

    @_njit
    def _nb_rotation(code, p, R, D):  # pragma: no cover - jitted
        """R_world_from_cam (3, 3) and dR/dp (3, 3, 3) of the system ``code`` at ``p`` (3,)."""
        if code == 0 or code == 1:  # products of three elementary rotations, in scalars (no arrays)
            _nb_euler(code, p[0], p[1], p[2], R, D)
        elif code == 2:
            _nb_axis_angle(p, R, D)
        elif code == 4:  # opencv-rvec: R = exp([r]x)^T F, F = diag(1, -1, -1)
            Ra = np.empty((3, 3))
            Da = np.empty((3, 3, 3))
            _nb_axis_angle(p, Ra, Da)
            for i in range(3):
                for j in range(3):
                    Fj = 1.0 if j == 0 else -1.0
                    R[i, j] = Ra[j, i] * Fj
                    for k in range(3):
                        D[k, i, j] = Da[k, j, i] * Fj
        else:  # cayley: R = (I + S)(I - S)^-1, dR = (I + R) dS (I - S)^-1
            tmp = np.empty((3, 3))
            a, b, c = p[0], p[1], p[2]
            S = np.zeros((3, 3))
            S[0, 1], S[0, 2], S[1, 0], S[1, 2], S[2, 0], S[2, 1] = -c, -b, c, -a, b, a
            ImS = np.eye(3) - S
            inv = np.empty((3, 3))
            _nb_inverse(ImS, inv)  # I - S is never singular (S skew-symmetric)
            IpS = np.eye(3) + S
            _nb_mm(IpS, inv, R)
            IpR = np.eye(3) + R
            for k in range(3):
                basis = np.zeros((3, 3))
                if k == 0:
                    basis[1, 2], basis[2, 1] = -1.0, 1.0
                elif k == 1:
                    basis[0, 2], basis[2, 0] = -1.0, 1.0
                else:
                    basis[0, 1], basis[1, 0] = -1.0, 1.0
                _nb_mmm(IpR, basis, inv, D[k], tmp)

    @_njit
    def _nb_quat_from_matrix(m, q):  # pragma: no cover - jitted
        """rotations._quaternion_from_matrix (Shepperd, unit, canonical sign) into q (4,)."""
        t = m[0, 0] + m[1, 1] + m[2, 2]
        k = 0
        best = t
        if m[0, 0] > best:
            k, best = 1, m[0, 0]
        if m[1, 1] > best:
            k, best = 2, m[1, 1]
        if m[2, 2] > best:
            k, best = 3, m[2, 2]
        if k == 0:
            r = np.sqrt(max(1.0 + t, 0.0))
            s = 0.5 / (r if r > 0 else 1.0)
            q[0], q[1], q[2], q[3] = 0.5 * r, (m[2, 1] - m[1, 2]) * s, (m[0, 2] - m[2, 0]) * s, (m[1, 0] - m[0, 1]) * s
        elif k == 1:
            r = np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
            s = 0.5 / (r if r > 0 else 1.0)
            q[0], q[1], q[2], q[3] = (m[2, 1] - m[1, 2]) * s, 0.5 * r, (m[0, 1] + m[1, 0]) * s, (m[0, 2] + m[2, 0]) * s
        elif k == 2:
            r = np.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
            s = 0.5 / (r if r > 0 else 1.0)
            q[0], q[1], q[2], q[3] = (m[0, 2] - m[2, 0]) * s, (m[0, 1] + m[1, 0]) * s, 0.5 * r, (m[1, 2] + m[2, 1]) * s
        else:
            r = np.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
            s = 0.5 / (r if r > 0 else 1.0)
            q[0], q[1], q[2], q[3] = (m[1, 0] - m[0, 1]) * s, (m[0, 2] + m[2, 0]) * s, (m[1, 2] + m[2, 1]) * s, 0.5 * r
        nrm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for i in range(4):
            q[i] /= nrm
        lead = 0
        for i in range(4):
            if abs(q[i]) > 1e-12:
                lead = i
                break
        if q[lead] < 0:
            for i in range(4):
                q[i] = -q[i]

    @_njit
    def _nb_axis_angle_from_matrix(m, out):  # pragma: no cover - jitted
        q = np.empty(4)
        _nb_quat_from_matrix(m, q)
        sin_half = np.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        theta = 2.0 * np.arctan2(sin_half, q[0])
        scale = theta / sin_half if sin_half > 1e-300 else 2.0
        for i in range(3):
            out[i] = q[1 + i] * scale

    @_njit
    def _nb_from_matrix(code, R, out):  # pragma: no cover - jitted
        """Parameters of ``R`` in system ``code`` (5 = quaternion), the registry's from_matrix with
        gimbal_lock='kappa-zero'. Returns False where the registry would raise (Cayley at 180 deg)."""
        if code == 0:
            cos_omega = np.hypot(R[0, 2], R[2, 2])
            locked = cos_omega < 1e-10  # rotations.GIMBAL_LOCK_TOL
            phi = np.arctan2(R[2, 0], R[0, 0]) if locked else np.arctan2(-R[0, 2], R[2, 2])
            E = np.empty((3, 3))
            dE = np.empty((3, 3))
            _nb_elementary(-phi, 1, E, dE, 1.0)
            Q = np.empty((3, 3))
            _nb_mm(E.T.copy(), R, Q)
            out[0] = phi
            out[1] = np.arctan2(-Q[1, 2], Q[2, 2])
            out[2] = 0.0 if locked else np.arctan2(-Q[0, 1], Q[0, 0])
        elif code == 1:
            cos_phi = np.hypot(R[1, 2], R[2, 2])
            locked = cos_phi < 1e-10
            omega = np.arctan2(R[2, 1], R[1, 1]) if locked else np.arctan2(-R[1, 2], R[2, 2])
            E = np.empty((3, 3))
            dE = np.empty((3, 3))
            _nb_elementary(omega, 0, E, dE, 1.0)
            Q = np.empty((3, 3))
            _nb_mm(E.T.copy(), R, Q)
            out[0] = omega
            out[1] = np.arctan2(Q[0, 2], Q[2, 2])
            out[2] = 0.0 if locked else np.arctan2(Q[1, 0], Q[1, 1])
        elif code == 2:
            _nb_axis_angle_from_matrix(R, out)
        elif code == 4:  # opencv-rvec: axis-angle of F R^T
            m = np.empty((3, 3))
            for i in range(3):
                Fi = 1.0 if i == 0 else -1.0
                for j in range(3):
                    m[i, j] = Fi * R[j, i]
            _nb_axis_angle_from_matrix(m, out)
        elif code == 3:
            q = np.empty(4)
            _nb_quat_from_matrix(R, q)
            if q[0] < 1e-12:
                return False
            out[0] = q[1] / q[0]
            out[1] = -(q[2] / q[0])
            out[2] = q[3] / q[0]
        else:
            _nb_quat_from_matrix(R, out)
        return True

    @_njit
    def _nb_check_image(X, s, n):  # pragma: no cover - jitted
        """One image: (duplicated control point, s2/s1, s3/s1) of its centred points, as
        ``_check_duplicates_batch`` / ``_check_geometry_batch`` (which word the errors)."""
        cX = np.zeros(3)
        for k in range(s, s + n):
            for i in range(3):
                cX[i] += X[k, i]
        for i in range(3):
            cX[i] /= n
        c0, c1, c2 = cX[0], cX[1], cX[2]
        g00 = g01 = g02 = g11 = g12 = g22 = 0.0  # in registers, not in G: no store-load chains
        for k in range(s, s + n):
            d0, d1, d2 = X[k, 0] - c0, X[k, 1] - c1, X[k, 2] - c2
            g00 += d0 * d0
            g01 += d0 * d1
            g02 += d0 * d2
            g11 += d1 * d1
            g12 += d1 * d2
            g22 += d2 * d2
        G = np.empty((3, 3))
        G[0, 0], G[1, 1], G[2, 2] = g00, g11, g22
        G[0, 1] = G[1, 0] = g01
        G[0, 2] = G[2, 0] = g02
        G[1, 2] = G[2, 1] = g12
        ev = np.empty(3)
        if not _nb_jacobi_eig(G, ev, np.empty((3, 3))):
            return True, 0.0, 0.0  # (not reached for finite points; the reference path decides)
        e0, e1, e2 = np.sqrt(max(ev[0], 0.0)), np.sqrt(max(ev[1], 0.0)), np.sqrt(max(ev[2], 0.0))
        lin = e1 / e2 if e2 > 0 else 0.0
        plan = e0 / e2 if e2 > 0 else 0.0
        # duplicates: equal rows have equal keys (a fixed projection of the point; "+ 0.0" makes a
        # -0.0 key +0.0, so rows equal under == always give the same bits). The keys go into an
        # open-addressing hash table (O(n), no sort); rows whose keys collide exactly are compared
        key = np.empty(n)
        for k in range(n):
            key[k] = (X[s + k, 0] + np.pi * X[s + k, 1] + np.e * X[s + k, 2]) + 0.0
        bits = key.view(np.uint64)
        logt = 4
        while (1 << logt) < 2 * n:
            logt += 1
        mask = (1 << logt) - 1
        table = np.full(1 << logt, -1, np.int64)
        for k in range(n):
            h = ((bits[k] * _uintp(0x9E3779B97F4A7C15)) >> _uintp(64 - logt)) & _uintp(mask)
            while table[h] >= 0:
                j = table[h]
                if key[j] == key[k]:
                    kj, kk = s + j, s + k
                    if X[kj, 0] == X[kk, 0] and X[kj, 1] == X[kk, 1] and X[kj, 2] == X[kk, 2]:
                        return True, lin, plan
                h = (h + _uintp(1)) & _uintp(mask)
            table[h] = k
        return False, lin, plan
        o = np.argsort(key)
        a = 0
        while a < n:
            b = a + 1
            while b < n and key[o[b]] == key[o[a]]:
                b += 1
            for i in range(a, b):
                for j in range(i + 1, b):
                    ki, kj = s + o[i], s + o[j]
                    if X[ki, 0] == X[kj, 0] and X[ki, 1] == X[kj, 1] and X[ki, 2] == X[kj, 2]:
                        return True, lin, plan
            a = b
        return False, lin, plan

    @_njit
    def _nb_solve6(A, b, x):  # pragma: no cover - jitted
        """x = A^-1 b by Gaussian elimination with partial pivoting (LAPACK gesv's algorithm);
        False on an exactly zero pivot (the reference path then takes its least-norm branch)."""
        return _nb_solve6_inplace(A.copy(), b.copy(), x)

    @_njit
    def _nb_inverse(A, out):  # pragma: no cover - jitted
        """out = A^-1 by Gauss-Jordan elimination with partial pivoting; False on a zero pivot."""
        n = A.shape[0]
        M = A.copy()
        for i in range(n):
            for j in range(n):
                out[i, j] = 1.0 if i == j else 0.0
        for col in range(n):
            piv = col
            big = abs(M[col, col])
            for r in range(col + 1, n):
                if abs(M[r, col]) > big:
                    big = abs(M[r, col])
                    piv = r
            if big == 0.0:
                return False
            if piv != col:
                for j in range(n):
                    M[col, j], M[piv, j] = M[piv, j], M[col, j]
                    out[col, j], out[piv, j] = out[piv, j], out[col, j]
            d = M[col, col]
            for j in range(n):
                M[col, j] /= d
                out[col, j] /= d
            for r in range(n):
                if r != col:
                    fct = M[r, col]
                    if fct != 0.0:
                        for j in range(n):
                            M[r, j] -= fct * M[col, j]
                            out[r, j] -= fct * out[col, j]
        return True

    @_njit_inline
    def _nb_solve6_inplace(M, y, x):  # pragma: no cover - jitted
        """:func:`_nb_solve6` overwriting ``M`` and ``y``."""
        n = y.shape[0]
        for col in range(n):
            piv = col
            big = abs(M[col, col])
            for r in range(col + 1, n):
                if abs(M[r, col]) > big:
                    big = abs(M[r, col])
                    piv = r
            if big == 0.0:
                return False
            if piv != col:
                for j in range(n):
                    M[col, j], M[piv, j] = M[piv, j], M[col, j]
                y[col], y[piv] = y[piv], y[col]
            ipiv = 1.0 / M[col, col]
            for r in range(col + 1, n):
                fct = M[r, col] * ipiv
                if fct != 0.0:
                    for j in range(col, n):
                        M[r, j] -= fct * M[col, j]
                    y[r] -= fct * y[col]
        for r in range(n - 1, -1, -1):
            acc = y[r]
            for j in range(r + 1, n):
                acc -= M[r, j] * x[j]
            x[r] = acc / M[r, r]
        return True

    @_njit
    def _nb_cost(p, code, xy, X, w, s, n, f, x0, y0, v):  # pragma: no cover - jitted
        """Weighted cost and points behind the camera at ``p``; residuals into ``v`` (rows s..s+n)."""
        R = np.empty((3, 3))
        D = np.empty((3, 3, 3))
        _nb_rotation(code, p[3:6], R, D)
        # K R^T with K = diag(-f, -f, 1) (eq 4); M [X, 1] = K R^T (X - Xs)
        A = np.empty((3, 3))
        for i in range(3):
            Ki = -f if i < 2 else 1.0
            for j in range(3):
                A[i, j] = Ki * R[j, i]
        cost = 0.0
        behind = 0
        for k in range(s, s + n):
            t0, t1, t2 = X[k, 0] - p[0], X[k, 1] - p[1], X[k, 2] - p[2]
            U = A[0, 0] * t0 + A[0, 1] * t1 + A[0, 2] * t2
            V = A[1, 0] * t0 + A[1, 1] * t1 + A[1, 2] * t2
            L = A[2, 0] * t0 + A[2, 1] * t1 + A[2, 2] * t2
            if not (L < 0.0):
                behind += 1
                v[k, 0] = np.nan
                v[k, 1] = np.nan
                continue
            v0 = xy[k, 0] - (x0 + U / L)
            v1 = xy[k, 1] - (y0 + V / L)
            v[k, 0] = v0
            v[k, 1] = v1
            cost += w[k, 0] * v0 * v0 + w[k, 1] * v1 * v1
        return cost, behind

    #: points per block of :func:`_nb_eval`'s column-wise passes
    _EVAL_BLOCK = 64

    @_numba.njit(cache=True, nogil=True, boundscheck=False, fastmath={"reassoc"})
    def _nb_gram(W, m, G):  # pragma: no cover - jitted
        """``G[r1, r2] += sum_i W[r1, i] W[r2, i] + W[7 + r1, i] W[7 + r2, i]`` (r1 <= r2 < 7) over
        the first ``m`` columns of the rows of ``W`` (flat, row stride ``_EVAL_BLOCK``): one loop over
        the columns with the 28 sums in registers, which LLVM vectorises ("reassoc": summed in SIMD
        lanes; written out, as 28 short loops would each pay their own setup and remainder)."""
        B = _uintp(_EVAL_BLOCK)
        g00 = g01 = g02 = g03 = g04 = g05 = g06 = g11 = g12 = g13 = g14 = g15 = g16 = g22 = g23 = g24 = g25 = g26 = g33 = g34 = g35 = g36 = g44 = g45 = g46 = g55 = g56 = g66 = 0.0
        for i in range(m):
            w0 = W[i]
            w1 = W[_uintp(1) * B + i]
            w2 = W[_uintp(2) * B + i]
            w3 = W[_uintp(3) * B + i]
            w4 = W[_uintp(4) * B + i]
            w5 = W[_uintp(5) * B + i]
            w6 = W[_uintp(6) * B + i]
            w7 = W[_uintp(7) * B + i]
            w8 = W[_uintp(8) * B + i]
            w9 = W[_uintp(9) * B + i]
            w10 = W[_uintp(10) * B + i]
            w11 = W[_uintp(11) * B + i]
            w12 = W[_uintp(12) * B + i]
            w13 = W[_uintp(13) * B + i]
            g00 += w0 * w0 + w7 * w7
            g01 += w0 * w1 + w7 * w8
            g02 += w0 * w2 + w7 * w9
            g03 += w0 * w3 + w7 * w10
            g04 += w0 * w4 + w7 * w11
            g05 += w0 * w5 + w7 * w12
            g06 += w0 * w6 + w7 * w13
            g11 += w1 * w1 + w8 * w8
            g12 += w1 * w2 + w8 * w9
            g13 += w1 * w3 + w8 * w10
            g14 += w1 * w4 + w8 * w11
            g15 += w1 * w5 + w8 * w12
            g16 += w1 * w6 + w8 * w13
            g22 += w2 * w2 + w9 * w9
            g23 += w2 * w3 + w9 * w10
            g24 += w2 * w4 + w9 * w11
            g25 += w2 * w5 + w9 * w12
            g26 += w2 * w6 + w9 * w13
            g33 += w3 * w3 + w10 * w10
            g34 += w3 * w4 + w10 * w11
            g35 += w3 * w5 + w10 * w12
            g36 += w3 * w6 + w10 * w13
            g44 += w4 * w4 + w11 * w11
            g45 += w4 * w5 + w11 * w12
            g46 += w4 * w6 + w11 * w13
            g55 += w5 * w5 + w12 * w12
            g56 += w5 * w6 + w12 * w13
            g66 += w6 * w6 + w13 * w13
        G[0, 0] += g00
        G[0, 1] += g01
        G[0, 2] += g02
        G[0, 3] += g03
        G[0, 4] += g04
        G[0, 5] += g05
        G[0, 6] += g06
        G[1, 1] += g11
        G[1, 2] += g12
        G[1, 3] += g13
        G[1, 4] += g14
        G[1, 5] += g15
        G[1, 6] += g16
        G[2, 2] += g22
        G[2, 3] += g23
        G[2, 4] += g24
        G[2, 5] += g25
        G[2, 6] += g26
        G[3, 3] += g33
        G[3, 4] += g34
        G[3, 5] += g35
        G[3, 6] += g36
        G[4, 4] += g44
        G[4, 5] += g45
        G[4, 6] += g46
        G[5, 5] += g55
        G[5, 6] += g56
        G[6, 6] += g66

    @_njit
    def _nb_eval(p, code, xy, X, w, s, n, f, x0, y0, v, N, g):  # pragma: no cover - jitted
        """:func:`_nb_eval_into` with fresh scratch arrays."""
        return _nb_eval_into(p, code, xy.reshape(-1), X.reshape(-1), w.reshape(-1), s, n, f, x0, y0, v.reshape(-1),
                             N, g, np.empty((3, 3)), np.empty((3, 3, 3)), np.empty(17 * _EVAL_BLOCK), np.empty((7, 7)))

    @_njit_inline
    def _nb_eval_into(p, code, xyf, Xf, wf, s, n, f, x0, y0, vf, N, g, R, D, W, G):  # pragma: no cover - jitted
        """One pass over an image's points at ``p``: residuals ``v`` (observed - computed; NaN for
        points behind), the weighted cost, the number of points behind the camera (lambda >= 0),
        and the normal equations ``N = J^T W J`` (6, 6), ``g = J^T W v`` of the matrix-model
        Jacobian: ``dxy_dM`` (eq 9) contracted with ``dM/dparams`` (eqs 10-13).

        Per point, with Xh = [X, 1] and (U, V, lambda) = M Xh = K R^T (X - Xs), x = U / lambda,
        y = V / lambda: eq 9 is ``dxy_dM = [[Xh, 0, -x Xh], [0, Xh, -y Xh]] / lambda``, so
        ``dx/dp_j = ((dM_j Xh)_U - x (dM_j Xh)_lambda) / lambda`` (and y with V), where
        ``dM/dXs_j Xh = -K R^T e_j`` (eq 10: the same for every point) and
        ``dM/dtheta_j Xh = K dR_j^T (X - Xs)`` (eqs 11-13, dR_j the registry's d_matrix).

        Evaluated column-wise in blocks of ``_EVAL_BLOCK`` points: a branch-free loop (a point
        behind the camera counts in ``behind``, gets NaN residuals and weight 0) writes the
        weighted rows ``a = sqrt(w_x) [dx/dp, v_x]`` and ``b = sqrt(w_y) [dy/dp, v_y]``, and
        ``[N g; g^T cost]`` is their Gram matrix (:func:`_nb_gram`); both loops run in SIMD lanes.
        The sums therefore come in another order than on the NumPy path: equal to rounding.
        """
        _nb_rotation(code, p[3:6], R, D)
        # the pose's constants in scalars (the point loop reads only the point arrays):
        # A = K R^T, Q_m = K dR_m^T with K = diag(-f, -f, 1) (eq 4)
        nf = -f
        a00, a01, a02 = nf * R[0, 0], nf * R[1, 0], nf * R[2, 0]
        a10, a11, a12 = nf * R[0, 1], nf * R[1, 1], nf * R[2, 1]
        a20, a21, a22 = R[0, 2], R[1, 2], R[2, 2]
        # dM/dXs_j Xh = -K R^T e_j (eq 10)
        at0, at1, at2 = -a00, -a01, -a02
        bt0, bt1, bt2 = -a10, -a11, -a12
        ct0, ct1, ct2 = -a20, -a21, -a22
        q000, q001, q002 = nf * D[0, 0, 0], nf * D[0, 1, 0], nf * D[0, 2, 0]
        q010, q011, q012 = nf * D[0, 0, 1], nf * D[0, 1, 1], nf * D[0, 2, 1]
        q020, q021, q022 = D[0, 0, 2], D[0, 1, 2], D[0, 2, 2]
        q100, q101, q102 = nf * D[1, 0, 0], nf * D[1, 1, 0], nf * D[1, 2, 0]
        q110, q111, q112 = nf * D[1, 0, 1], nf * D[1, 1, 1], nf * D[1, 2, 1]
        q120, q121, q122 = D[1, 0, 2], D[1, 1, 2], D[1, 2, 2]
        q200, q201, q202 = nf * D[2, 0, 0], nf * D[2, 1, 0], nf * D[2, 2, 0]
        q210, q211, q212 = nf * D[2, 0, 1], nf * D[2, 1, 1], nf * D[2, 2, 1]
        q220, q221, q222 = D[2, 0, 2], D[2, 1, 2], D[2, 2, 2]
        px, py, pz = p[0], p[1], p[2]
        Bk = _uintp(_EVAL_BLOCK)
        # W: rows 0-6 a, 7-13 b, 14-15 v, 16 in front (1.0) or not (0.0), of one block
        for i in range(7):
            for j in range(7):
                G[i, j] = 0.0
        behind = 0
        # xyf, Xf, wf, vf: the (K, 2), (K, 3) point arrays as flat views, read with unsigned indices
        # (constant strides 3 and 2, no wraparound: affine accesses whose bounds LLVM can check, so
        # it vectorises the loop; a signed*unsigned product would be a float index in numba)
        u1, u2, u3 = _uintp(1), _uintp(2), _uintp(3)
        for b0 in range(0, n, _EVAL_BLOCK):
            m = _uintp(min(_EVAL_BLOCK, n - b0))
            base = _uintp(s + b0)
            nb = 0
            for i in range(m):
                k = base + i
                t0, t1, t2 = Xf[u3 * k] - px, Xf[u3 * k + u1] - py, Xf[u3 * k + u2] - pz
                U = a00 * t0 + a01 * t1 + a02 * t2
                V = a10 * t0 + a11 * t1 + a12 * t2
                L = a20 * t0 + a21 * t1 + a22 * t2
                front = L < 0.0
                nb += 0 if front else 1
                L = L if front else -1.0
                x = U / L
                y = V / L
                v0 = xyf[u2 * k] - (x0 + x)
                v1 = xyf[u2 * k + u1] - (y0 + y)
                s0 = np.sqrt(wf[u2 * k])  # loaded unconditionally: a select, not a branch
                s1 = np.sqrt(wf[u2 * k + u1])
                s0 = s0 if front else 0.0
                s1 = s1 if front else 0.0
                # dM/dtheta_m Xh = K dR_m^T (X - Xs) (eqs 11-13); then eq 9: (dU - x dlambda) / lambda
                ar0 = q000 * t0 + q001 * t1 + q002 * t2
                br0 = q010 * t0 + q011 * t1 + q012 * t2
                cr0 = q020 * t0 + q021 * t1 + q022 * t2
                ar1 = q100 * t0 + q101 * t1 + q102 * t2
                br1 = q110 * t0 + q111 * t1 + q112 * t2
                cr1 = q120 * t0 + q121 * t1 + q122 * t2
                ar2 = q200 * t0 + q201 * t1 + q202 * t2
                br2 = q210 * t0 + q211 * t1 + q212 * t2
                cr2 = q220 * t0 + q221 * t1 + q222 * t2
                e0 = s0 / L
                e1 = s1 / L
                W[i] = (at0 - x * ct0) * e0
                W[Bk + i] = (at1 - x * ct1) * e0
                W[_uintp(2) * Bk + i] = (at2 - x * ct2) * e0
                W[_uintp(3) * Bk + i] = (ar0 - x * cr0) * e0
                W[_uintp(4) * Bk + i] = (ar1 - x * cr1) * e0
                W[_uintp(5) * Bk + i] = (ar2 - x * cr2) * e0
                W[_uintp(6) * Bk + i] = s0 * v0
                W[_uintp(7) * Bk + i] = (bt0 - y * ct0) * e1
                W[_uintp(8) * Bk + i] = (bt1 - y * ct1) * e1
                W[_uintp(9) * Bk + i] = (bt2 - y * ct2) * e1
                W[_uintp(10) * Bk + i] = (br0 - y * cr0) * e1
                W[_uintp(11) * Bk + i] = (br1 - y * cr1) * e1
                W[_uintp(12) * Bk + i] = (br2 - y * cr2) * e1
                W[_uintp(13) * Bk + i] = s1 * v1
                W[_uintp(14) * Bk + i] = v0
                W[_uintp(15) * Bk + i] = v1
                W[_uintp(16) * Bk + i] = 1.0 if front else 0.0
            behind += nb
            for i in range(m):
                k = base + i
                ok = W[_uintp(16) * Bk + i] > 0.0
                r0, r1 = W[_uintp(14) * Bk + i], W[_uintp(15) * Bk + i]
                vf[u2 * k] = r0 if ok else np.nan
                vf[u2 * k + u1] = r1 if ok else np.nan
            _nb_gram(W, m, G)
        for i in range(6):
            g[i] = G[i, 6]
            for j in range(i, 6):
                N[i, j] = G[i, j]
                N[j, i] = G[i, j]
        return G[6, 6], behind

    @_njit
    def _nb_null_vector(A, out):  # pragma: no cover - jitted
        """Unit eigenvector of the smallest eigenvalue of the symmetric positive semi-definite ``A``
        (n, n), by inverse iteration on its Cholesky factor (pivots below 1e-14 of the largest
        diagonal are raised to it: the tiny shift that keeps an exactly singular A factorable).
        The DLT's null vector is separated from the rest of the spectrum by the data's
        signal-to-noise ratio, so a few iterations reach rounding level; where they do not (a
        degenerate configuration), Jacobi's eigenvalue method gives it. False if that fails."""
        n = A.shape[0]
        big = 0.0
        for i in range(n):
            big = max(big, A[i, i])
        tiny = 1e-14 * big if big > 0 else 1e-300
        L = np.zeros((n, n))
        inv_d = np.empty(n)  # 1 / L[j, j]: the solves multiply (a chain of divisions is slow)
        for j in range(n):
            d = A[j, j]
            for k in range(j):
                d -= L[j, k] * L[j, k]
            if d < tiny:
                d = tiny
            L[j, j] = np.sqrt(d)
            inv_d[j] = 1.0 / L[j, j]
            for i in range(j + 1, n):
                acc = A[i, j]
                for k in range(j):
                    acc -= L[i, k] * L[j, k]
                L[i, j] = acc * inv_d[j]
        v = np.empty(n)
        for i in range(n):
            v[i] = 1.0 + 0.1 * i  # not orthogonal to a null vector of a DLT normal matrix in practice
        nv = 0.0
        for i in range(n):
            nv += v[i] * v[i]
        nv = np.sqrt(nv)
        for i in range(n):
            v[i] /= nv
        y = np.empty(n)
        for _ in range(60):
            for i in range(n):  # L y = v
                acc = v[i]
                for k in range(i):
                    acc -= L[i, k] * y[k]
                y[i] = acc * inv_d[i]
            for i in range(n - 1, -1, -1):  # L^T z = y (in place)
                acc = y[i]
                for k in range(i + 1, n):
                    acc -= L[k, i] * y[k]
                y[i] = acc * inv_d[i]
            ny = 0.0
            for i in range(n):
                ny += y[i] * y[i]
            ny = np.sqrt(ny)
            if not (ny > 0) or not np.isfinite(ny):
                break
            dot = 0.0
            for i in range(n):
                dot += y[i] * v[i]
            sgn = 1.0 if dot >= 0 else -1.0
            change = 0.0
            sny = sgn / ny
            for i in range(n):
                z = y[i] * sny
                change = max(change, abs(z - v[i]))
                v[i] = z
            if change < 1e-15:
                for i in range(n):
                    out[i] = v[i]
                return True
        ev = np.empty(n)
        vec = np.empty((n, n))
        if not _nb_jacobi_eig(A, ev, vec):
            return False
        for i in range(n):
            out[i] = vec[i, 0]
        return True

    @_njit
    def _nb_jacobi_eig(A, ev, V):  # pragma: no cover - jitted
        """Eigenvalues ``ev`` (n,, ascending) and eigenvectors (the columns of ``V``) of the symmetric
        A (n, n) by cyclic Jacobi rotations (Golub & Van Loan, Matrix Computations, 4th ed., alg.
        8.5.3); accurate to rounding relative to the largest eigenvalue, as LAPACK's eigh. False
        if 50 sweeps do not converge (the reference path then takes the case)."""
        n = A.shape[0]
        M = A.copy()
        for i in range(n):
            for j in range(n):
                V[i, j] = 1.0 if i == j else 0.0
        for sweep in range(50):
            off = 0.0
            diag = 0.0
            for i in range(n):
                diag += M[i, i] * M[i, i]
                for j in range(i + 1, n):
                    off += M[i, j] * M[i, j]
            if off <= 1e-34 * diag or off == 0.0:
                d = np.empty(n)
                for i in range(n):
                    d[i] = M[i, i]
                o = np.argsort(d)
                W = V.copy()
                for i in range(n):
                    ev[i] = d[o[i]]
                    for k in range(n):
                        V[k, i] = W[k, o[i]]
                return True
            for pp in range(n - 1):
                for q in range(pp + 1, n):
                    apq = M[pp, q]
                    if apq == 0.0:
                        continue
                    theta = (M[q, q] - M[pp, pp]) / (2.0 * apq)
                    t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    cs = 1.0 / np.sqrt(t * t + 1.0)
                    sn = t * cs
                    for k in range(n):  # columns pp, q
                        mkp, mkq = M[k, pp], M[k, q]
                        M[k, pp] = cs * mkp - sn * mkq
                        M[k, q] = sn * mkp + cs * mkq
                    for k in range(n):  # rows pp, q
                        mpk, mqk = M[pp, k], M[q, k]
                        M[pp, k] = cs * mpk - sn * mqk
                        M[q, k] = sn * mpk + cs * mqk
                    for k in range(n):
                        vkp, vkq = V[k, pp], V[k, q]
                        V[k, pp] = cs * vkp - sn * vkq
                        V[k, q] = sn * vkp + cs * vkq
        return False

    @_njit
    def _nb_det3(B):  # pragma: no cover - jitted
        return (B[0, 0] * (B[1, 1] * B[2, 2] - B[1, 2] * B[2, 1]) - B[0, 1] * (B[1, 0] * B[2, 2] - B[1, 2] * B[2, 0])
                + B[0, 2] * (B[1, 0] * B[2, 1] - B[1, 1] * B[2, 0]))

    @_njit
    def _nb_polar(B, RT):  # pragma: no cover - jitted
        """``_rotation_from_RT`` where it gives a start: for det(B) > 0 the nearest rotation to B
        (3, 3) is its orthogonal polar factor U V^T, computed here by Higham's scaled Newton
        iteration X <- (g X + X^-T / g) / 2 (Higham 1986, "Computing the polar decomposition",
        SIAM J. Sci. Stat. Comput. 7(4)). Returns det(B) (the start fails for det(B) <= 0, and RT
        is then not used), or 0 if the iteration does not converge (then, too)."""
        det = _nb_det3(B)
        if not (det > 0):
            return det
        Xk = B.copy()
        Xn = np.empty((3, 3))
        Cf = np.empty((3, 3))
        for it in range(100):
            d = _nb_det3(Xk)
            # X^-T = cofactor(X) / det(X)
            C00 = Xk[1, 1] * Xk[2, 2] - Xk[1, 2] * Xk[2, 1]
            C01 = Xk[1, 2] * Xk[2, 0] - Xk[1, 0] * Xk[2, 2]
            C02 = Xk[1, 0] * Xk[2, 1] - Xk[1, 1] * Xk[2, 0]
            C10 = Xk[0, 2] * Xk[2, 1] - Xk[0, 1] * Xk[2, 2]
            C11 = Xk[0, 0] * Xk[2, 2] - Xk[0, 2] * Xk[2, 0]
            C12 = Xk[0, 1] * Xk[2, 0] - Xk[0, 0] * Xk[2, 1]
            C20 = Xk[0, 1] * Xk[1, 2] - Xk[0, 2] * Xk[1, 1]
            C21 = Xk[0, 2] * Xk[1, 0] - Xk[0, 0] * Xk[1, 2]
            C22 = Xk[0, 0] * Xk[1, 1] - Xk[0, 1] * Xk[1, 0]
            Cf[0, 0], Cf[0, 1], Cf[0, 2] = C00 / d, C01 / d, C02 / d
            Cf[1, 0], Cf[1, 1], Cf[1, 2] = C10 / d, C11 / d, C12 / d
            Cf[2, 0], Cf[2, 1], Cf[2, 2] = C20 / d, C21 / d, C22 / d
            nx = 0.0
            ni = 0.0
            for i in range(3):
                for j in range(3):
                    nx += Xk[i, j] * Xk[i, j]
                    ni += Cf[i, j] * Cf[i, j]
            nx = np.sqrt(nx)
            ni = np.sqrt(ni)
            gam = np.sqrt(ni / nx) if it < 8 else 1.0  # Frobenius-norm scaling while far from converged
            change = 0.0
            for i in range(3):
                for j in range(3):
                    Xn[i, j] = 0.5 * (gam * Xk[i, j] + Cf[i, j] / gam)
                    change = max(change, abs(Xn[i, j] - Xk[i, j]))
            Xk[:, :] = Xn
            if change < 1e-10:  # quadratic convergence: the error of this iterate is ~1e-20
                RT[:, :] = Xk
                return det
        return 0.0

    @_njit
    def _nb_planar_start(xy, x0, y0, X, s, n, f, code, out_p):  # pragma: no cover - jitted
        """``_planar_start`` for one image: the plane-to-image homography (Zhang 2000, sec. 3.1)
        decomposed into R and Xs; parameters into ``out_p``; False when the start fails."""
        cX = np.zeros(3)
        for k in range(s, s + n):
            for i in range(3):
                cX[i] += X[k, i]
        for i in range(3):
            cX[i] /= n
        G = np.zeros((3, 3))
        for k in range(s, s + n):
            for i in range(3):
                for j in range(3):
                    G[i, j] += (X[k, i] - cX[i]) * (X[k, j] - cX[j])
        evec = np.empty((3, 3))
        if not _nb_jacobi_eig(G, np.empty(3), evec):  # ascending: the last two span the plane
            return False
        u = np.ascontiguousarray(evec[:, 2])
        vv = np.ascontiguousarray(evec[:, 1])
        wx = np.array([u[1] * vv[2] - u[2] * vv[1], u[2] * vv[0] - u[0] * vv[2], u[0] * vv[1] - u[1] * vv[0]])
        ab = np.empty((n, 2))
        sab2 = 0.0
        for kk in range(n):
            k = s + kk
            d0, d1, d2 = X[k, 0] - cX[0], X[k, 1] - cX[1], X[k, 2] - cX[2]
            ab[kk, 0] = d0 * u[0] + d1 * u[1] + d2 * u[2]
            ab[kk, 1] = d0 * vv[0] + d1 * vv[1] + d2 * vv[2]
            sab2 += ab[kk, 0] ** 2 + ab[kk, 1] ** 2
        sab = np.sqrt(2.0) / max(np.sqrt(sab2 / n), 1e-300)
        # r x (H h) = 0 for the ray r = (x, y, -f) / f and h = (a, b, 1) normalised: 2 rows, 9 unknowns
        AtA = np.zeros((9, 9))
        r0 = np.zeros(9)
        r1 = np.zeros(9)
        for kk in range(n):
            k = s + kk
            rx = (xy[k, 0] - x0) / f
            ry = (xy[k, 1] - y0) / f
            rz = -1.0
            h0, h1, h2 = ab[kk, 0] * sab, ab[kk, 1] * sab, 1.0
            r0[0], r0[1], r0[2] = rz * h0, rz * h1, rz * h2
            r0[6], r0[7], r0[8] = -rx * h0, -rx * h1, -rx * h2
            r1[3], r1[4], r1[5] = rz * h0, rz * h1, rz * h2
            r1[6], r1[7], r1[8] = -ry * h0, -ry * h1, -ry * h2
            for i in range(9):
                for j in range(i, 9):
                    AtA[i, j] += r0[i] * r0[j] + r1[i] * r1[j]
        for i in range(9):
            for j in range(i):
                AtA[i, j] = AtA[j, i]
        hv = np.empty(9)
        if not _nb_null_vector(AtA, hv):
            return False
        H = np.empty((3, 3))
        for i in range(3):
            H[i, 0] = hv[3 * i] * sab
            H[i, 1] = hv[3 * i + 1] * sab
            H[i, 2] = hv[3 * i + 2]
        # sign: r and H h point the same way (both along +ray)
        agree = 0
        for kk in range(n):
            k = s + kk
            rx = (xy[k, 0] - x0) / f
            ry = (xy[k, 1] - y0) / f
            a, b = ab[kk, 0], ab[kk, 1]
            dot = (rx * (H[0, 0] * a + H[0, 1] * b + H[0, 2]) + ry * (H[1, 0] * a + H[1, 1] * b + H[1, 2])
                   - (H[2, 0] * a + H[2, 1] * b + H[2, 2]))
            if dot > 0:
                agree += 1
        if agree < n / 2.0:
            for i in range(3):
                for j in range(3):
                    H[i, j] = -H[i, j]
        scale = 0.5 * (np.sqrt(H[0, 0] ** 2 + H[1, 0] ** 2 + H[2, 0] ** 2) + np.sqrt(H[0, 1] ** 2 + H[1, 1] ** 2 + H[2, 1] ** 2))
        if not (scale > 0):
            return False
        c1 = H[:, 0] / scale
        c2 = H[:, 1] / scale
        t = H[:, 2] / scale
        c3 = np.array([c1[1] * c2[2] - c1[2] * c2[1], c1[2] * c2[0] - c1[0] * c2[2], c1[0] * c2[1] - c1[1] * c2[0]])
        # B UVW^T with B = [c1 c2 c1 x c2] (~ R^T [u v w]) and UVW = [u v w]
        B = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                B[i, j] = c1[i] * u[j] + c2[i] * vv[j] + c3[i] * wx[j]
        RT = np.empty((3, 3))
        if not (_nb_polar(B, RT) > 0):
            return False
        R = np.ascontiguousarray(RT.T)
        for i in range(3):
            out_p[i] = cX[i] - (R[i, 0] * t[0] + R[i, 1] * t[1] + R[i, 2] * t[2])  # t = R^T (O - Xs)
        rot = np.empty(3)
        if not _nb_from_matrix(code, R, rot):
            return False
        for i in range(3):
            out_p[3 + i] = rot[i]
        return True

    @_numba.njit(cache=True, nogil=True, boundscheck=False, fastmath={"reassoc"})
    def _nb_dlt_moments(xy, x0, y0, X, s, n, cX, cx, S, Sx, Sy, Sr):  # pragma: no cover - jitted
        """The normalisation of the DLT (H&Z sec. 4.4: centroids cX, cx of the points and of the
        reduced photo coordinates, scales sX = sqrt(3) / rms distance, sx = sqrt(2) / rms) and the
        4 x 4 blocks of its A^T A (upper triangles): S = sum Xh Xh^T, Sx = sum x Xh Xh^T,
        Sy = sum y Xh Xh^T, Sr = sum (x^2 + y^2) Xh Xh^T of the normalised Xh = [X, 1], x, y.
        Loops over the points with the sums in registers over flat views with unsigned indices,
        vectorised ("reassoc": the sums in SIMD lanes, equal to rounding). Returns (sX, sx)."""
        Xf, xyf = X.reshape(-1), xy.reshape(-1)
        u1, u2, u3 = _uintp(1), _uintp(2), _uintp(3)
        us = _uintp(s)
        m = _uintp(n)
        c0 = c1 = c2 = d0 = d1 = 0.0
        for i in range(m):
            k = us + i
            c0 += Xf[u3 * k]
            c1 += Xf[u3 * k + u1]
            c2 += Xf[u3 * k + u2]
            d0 += xyf[u2 * k] - x0  # reduced photo coordinates (x - x0, y - y0)
            d1 += xyf[u2 * k + u1] - y0
        c0, c1, c2, d0, d1 = c0 / n, c1 / n, c2 / n, d0 / n, d1 / n
        sXX = sxx = 0.0
        for i in range(m):
            k = us + i
            e0, e1, e2 = Xf[u3 * k] - c0, Xf[u3 * k + u1] - c1, Xf[u3 * k + u2] - c2
            f0, f1 = (xyf[u2 * k] - x0) - d0, (xyf[u2 * k + u1] - y0) - d1
            sXX += e0 * e0 + e1 * e1 + e2 * e2
            sxx += f0 * f0 + f1 * f1
        sX = np.sqrt(3.0) / max(np.sqrt(sXX / n), 1e-300)
        sx = np.sqrt(2.0) / max(np.sqrt(sxx / n), 1e-300)
        s00 = s01 = s02 = s03 = s11 = s12 = s13 = s22 = s23 = s33 = 0.0
        sx00 = sx01 = sx02 = sx03 = sx11 = sx12 = sx13 = sx22 = sx23 = sx33 = 0.0
        sy00 = sy01 = sy02 = sy03 = sy11 = sy12 = sy13 = sy22 = sy23 = sy33 = 0.0
        sr00 = sr01 = sr02 = sr03 = sr11 = sr12 = sr13 = sr22 = sr23 = sr33 = 0.0
        for i in range(m):
            k = us + i
            h0 = (Xf[u3 * k] - c0) * sX
            h1 = (Xf[u3 * k + u1] - c1) * sX
            h2 = (Xf[u3 * k + u2] - c2) * sX
            xn0 = ((xyf[u2 * k] - x0) - d0) * sx
            xn1 = ((xyf[u2 * k + u1] - y0) - d1) * sx
            rr = xn0 * xn0 + xn1 * xn1
            hh = h0 * h0
            s00 += hh
            sx00 += xn0 * hh
            sy00 += xn1 * hh
            sr00 += rr * hh
            hh = h0 * h1
            s01 += hh
            sx01 += xn0 * hh
            sy01 += xn1 * hh
            sr01 += rr * hh
            hh = h0 * h2
            s02 += hh
            sx02 += xn0 * hh
            sy02 += xn1 * hh
            sr02 += rr * hh
            hh = h0
            s03 += hh
            sx03 += xn0 * hh
            sy03 += xn1 * hh
            sr03 += rr * hh
            hh = h1 * h1
            s11 += hh
            sx11 += xn0 * hh
            sy11 += xn1 * hh
            sr11 += rr * hh
            hh = h1 * h2
            s12 += hh
            sx12 += xn0 * hh
            sy12 += xn1 * hh
            sr12 += rr * hh
            hh = h1
            s13 += hh
            sx13 += xn0 * hh
            sy13 += xn1 * hh
            sr13 += rr * hh
            hh = h2 * h2
            s22 += hh
            sx22 += xn0 * hh
            sy22 += xn1 * hh
            sr22 += rr * hh
            hh = h2
            s23 += hh
            sx23 += xn0 * hh
            sy23 += xn1 * hh
            sr23 += rr * hh
            hh = 1.0
            s33 += hh
            sx33 += xn0 * hh
            sy33 += xn1 * hh
            sr33 += rr * hh
        cX[0], cX[1], cX[2], cx[0], cx[1] = c0, c1, c2, d0, d1
        S[0, 0], Sx[0, 0], Sy[0, 0], Sr[0, 0] = s00, sx00, sy00, sr00
        S[0, 1], Sx[0, 1], Sy[0, 1], Sr[0, 1] = s01, sx01, sy01, sr01
        S[0, 2], Sx[0, 2], Sy[0, 2], Sr[0, 2] = s02, sx02, sy02, sr02
        S[0, 3], Sx[0, 3], Sy[0, 3], Sr[0, 3] = s03, sx03, sy03, sr03
        S[1, 1], Sx[1, 1], Sy[1, 1], Sr[1, 1] = s11, sx11, sy11, sr11
        S[1, 2], Sx[1, 2], Sy[1, 2], Sr[1, 2] = s12, sx12, sy12, sr12
        S[1, 3], Sx[1, 3], Sy[1, 3], Sr[1, 3] = s13, sx13, sy13, sr13
        S[2, 2], Sx[2, 2], Sy[2, 2], Sr[2, 2] = s22, sx22, sy22, sr22
        S[2, 3], Sx[2, 3], Sy[2, 3], Sr[2, 3] = s23, sx23, sy23, sr23
        S[3, 3], Sx[3, 3], Sy[3, 3], Sr[3, 3] = s33, sx33, sy33, sr33
        return sX, sx

    @_njit
    def _nb_dlt_start(xy, x0, y0, X, s, n, f, code, out_p):  # pragma: no cover - jitted
        """``_dlt_M`` + ``_decompose_M`` for one image: the DLT (normalised, H&Z sec. 4.4), M
        decomposed into K R^T [I | -Xs]; parameters (Xs, rotation of ``code``) into ``out_p``.
        False when the start fails (the reference path raises its ResectionError)."""
        cX = np.empty(3)
        cx = np.empty(2)
        S = np.empty((4, 4))
        Sx = np.empty((4, 4))
        Sy = np.empty((4, 4))
        Sr = np.empty((4, 4))
        sX, sx = _nb_dlt_moments(xy, x0, y0, X, s, n, cX, cx, S, Sx, Sy, Sr)
        AtA = np.zeros((12, 12))
        for i in range(4):
            for j in range(4):
                a, b = (i, j) if i <= j else (j, i)
                AtA[i, j] = S[a, b]
                AtA[4 + i, 4 + j] = S[a, b]
                AtA[i, 8 + j] = -Sx[a, b]
                AtA[8 + j, i] = -Sx[a, b]
                AtA[4 + i, 8 + j] = -Sy[a, b]
                AtA[8 + j, 4 + i] = -Sy[a, b]
                AtA[8 + i, 8 + j] = Sr[a, b]
        m_vec = np.empty(12)
        if not _nb_null_vector(AtA, m_vec):
            return False
        Mn = np.empty((3, 4))
        for i in range(3):
            for j in range(4):
                Mn[i, j] = m_vec[4 * i + j]
        # M = Tx^-1 Mn TX
        TX = np.zeros((4, 4))
        for i in range(3):
            TX[i, i] = sX
            TX[i, 3] = -sX * cX[i]
        TX[3, 3] = 1.0
        Txi = np.zeros((3, 3))
        Txi[0, 0] = 1.0 / sx
        Txi[1, 1] = 1.0 / sx
        Txi[0, 2] = cx[0]
        Txi[1, 2] = cx[1]
        Txi[2, 2] = 1.0
        M = np.zeros((3, 4))
        for i in range(3):
            for j in range(4):
                acc = 0.0
                for k in range(3):
                    for m in range(4):
                        acc += Txi[i, k] * Mn[k, m] * TX[m, j]
                M[i, j] = acc
        A = np.ascontiguousarray(M[:, :3])
        b = np.ascontiguousarray(M[:, 3])
        det = _nb_det3(A)
        if not (abs(det) > 0):
            return False
        Xs = np.empty(3)
        if not _nb_solve6(A, b, Xs):
            return False
        for i in range(3):
            Xs[i] = -Xs[i]
        neg = 0
        for k in range(s, s + n):
            lam = M[2, 0] * X[k, 0] + M[2, 1] * X[k, 1] + M[2, 2] * X[k, 2] + M[2, 3]
            if lam < 0:
                neg += 1
        sign = -1.0 if neg < n / 2.0 else 1.0
        B = np.empty((3, 3))
        for i in range(3):
            Ki = -1.0 / f if i < 2 else 1.0
            for j in range(3):
                B[i, j] = Ki * sign * A[i, j]
        RT = np.empty((3, 3))
        if not (_nb_polar(B, RT) > 0):
            return False
        R = np.ascontiguousarray(RT.T)
        for i in range(3):
            out_p[i] = Xs[i]
        rot = np.empty(3)
        if not _nb_from_matrix(code, R, rot):
            return False
        for i in range(3):
            out_p[3 + i] = rot[i]
        return True

    @_njit_inline
    def _nb_scaled_solve(N, g, mu1, mu2, x1, x2, Nm, Nm2, sv):  # pragma: no cover - jitted
        """(Ns + mu I) xs = gs with Jacobi scaling Ns = N / (sc sc^T), gs = g / sc; x = xs / sc,
        for the two dampings mu1 (the Gauss-Newton step's 1e-15) and mu2 (Levenberg-Marquardt).
        Nm, Nm2 (6, 6) and sv (3, 6) are scratch (overwritten)."""
        for i in range(6):
            sv[0, i] = np.sqrt(N[i, i]) if N[i, i] > 0 else 1.0
        for i in range(6):
            sv[1, i] = g[i] / sv[0, i]
            sv[2, i] = sv[1, i]
            for j in range(6):
                Nm[i, j] = N[i, j] / (sv[0, i] * sv[0, j])
                Nm2[i, j] = Nm[i, j]
            Nm[i, i] += mu1
            Nm2[i, i] += mu2
        ok = _nb_solve6_inplace(Nm, sv[1], x1) and _nb_solve6_inplace(Nm2, sv[2], x2)
        for i in range(6):
            x1[i] /= sv[0, i]
            x2[i] /= sv[0, i]
        return ok

    @_njit
    def _nb_condition(Ns, Qs, inverted):  # pragma: no cover - jitted
        """The 2-norm condition number of the symmetric positive definite ``Ns`` where it reaches
        the warning level 1e12, an upper bound below 1e12 otherwise; and False if the eigenvalue
        iteration failed. The condition only decides the "nearly singular" warning: with ``Qs``
        its inverse, ``cond_2 <= |Ns|_F |Qs|_F <= n cond_2`` (``|A|_2 <= |A|_F <= sqrt(n) |A|_2``),
        so Jacobi's eigenvalues (the exact value) are needed only where that bound reaches 1e12
        or the inversion failed."""
        n = Ns.shape[0]
        fa = 0.0
        fb = 0.0
        for i in range(n):
            for j in range(n):
                fa += Ns[i, j] * Ns[i, j]
                fb += Qs[i, j] * Qs[i, j]
        bound = np.sqrt(fa) * np.sqrt(fb)
        if inverted and bound < 1e12:
            return bound, True
        ev = np.empty(n)
        if not _nb_jacobi_eig(Ns, ev, np.empty((n, n))):
            return np.inf, False
        return (ev[n - 1] / ev[0] if ev[0] > 0 else np.inf), True

    @_njit
    def _nb_solve_image(c, xy, X, w, starts, counts, f, x0, y0, code, out_code, method, params0, max_it, tol,
                        F, I, v):  # pragma: no cover - jitted
        """One image: DLT start (method 0) or the given start, in-front check, LM loop
        (``_lm_batch``'s rules), covariance (``_results``'), output rotation in ``out_code``.

        Results of image c go to row c of ``F`` (floats, layout ``_F_*``), ``I`` (ints, ``_I_*``)
        and its rows of ``v`` (residuals)."""
        status = I[:, _I_STATUS]
        info = F[:, _F_INFO:_F_INFO + 3]
        reason = I[:, _I_REASON]
        s, n = starts[c], counts[c]
        m = method[c]
        if m == _M_SKIP:
            return
        dup, lin, plan = _nb_check_image(X, s, n)
        F[c, _F_LIN] = lin
        F[c, _F_PLAN] = plan
        if dup or lin < COLLINEAR_RATIO:
            status[c] = _ST_BAD_INPUT
            return
        if m == _M_AUTO:  # _start_params' rule; the DLT and planar starts are compiled
            if n >= 6 and plan >= FLAT_RATIO:
                m = _M_DLT
            elif n >= 4 and plan < FLAT_RATIO:
                m = _M_PLANAR
            else:
                status[c] = _ST_NEED_START
                return
        elif (m == _M_DLT and (n < 6 or plan < COPLANAR_RATIO)) or (m == _M_PLANAR and n < 4):
            status[c] = _ST_BAD_INPUT
            return
        I[c, _I_METHOD] = m
        p = np.empty(6)
        if m == _M_DLT or m == _M_PLANAR:
            if m == _M_DLT:
                started = _nb_dlt_start(xy, x0[c], y0[c], X, s, n, f[c], code, p)
            else:
                started = _nb_planar_start(xy, x0[c], y0[c], X, s, n, f[c], code, p)
            if not started:
                status[c] = _ST_START_FAILED
                return
        else:
            for i in range(6):
                p[i] = params0[c, i]
        fc, x0c, y0c = f[c], x0[c], y0[c]
        N = np.zeros((6, 6))
        g = np.zeros(6)
        Nt = np.zeros((6, 6))
        gt = np.zeros(6)
        # the start: cost, in-front check (_check_in_front) and the first linearisation in one pass
        # the passes' and the solves' scratch, allocated once per image
        Rw, Dw, Ww, Gw = np.empty((3, 3)), np.empty((3, 3, 3)), np.empty(17 * _EVAL_BLOCK), np.empty((7, 7))
        Sm, Sm2, Sv = np.empty((6, 6)), np.empty((6, 6)), np.empty((3, 6))
        xyf, Xf, wf, vf = xy.reshape(-1), X.reshape(-1), w.reshape(-1), v.reshape(-1)  # flat views, once
        cost, behind = _nb_eval_into(p, code, xyf, Xf, wf, s, n, fc, x0c, y0c, vf, N, g, Rw, Dw, Ww, Gw)
        if behind > 0:
            status[c] = _ST_BEHIND
            I[c, _I_BEHIND] = behind
            return
        nobs = max(2 * n, 1)
        mu = 1e-4
        dgn = np.empty(6)
        dlm = np.empty(6)
        trial = np.empty(6)
        done = False
        last_accepted = True
        it = 0
        for _it in range(max_it):
            # N, g: the linearisation at the accepted p (the trial's pass, when it was accepted)
            it += 1
            if not _nb_scaled_solve(N, g, 1e-15, mu, dgn, dlm, Sm, Sm2, Sv):
                status[c] = _ST_SINGULAR
                return
            pred = 0.0
            finite = True
            for i in range(6):
                pred += dgn[i] * g[i]
                if not np.isfinite(dgn[i]):
                    finite = False
            pred = max(pred, 0.0)
            step_rms = np.sqrt(pred / nobs)
            small = finite and ((step_rms <= tol) or (pred <= 1e-12 * cost))  # _RTOL_COST
            fin_delta = True
            for i in range(6):
                d = dgn[i] if small else dlm[i]
                trial[i] = d
                if not np.isfinite(d):
                    fin_delta = False
            for i in range(6):
                trial[i] = p[i] + (trial[i] if fin_delta else 0.0)
            # the trial's cost, and its linearisation (used if accepted and not converged: after a
            # small step the loop ends whatever the outcome, so the cost alone is evaluated)
            if small:
                cost_t, behind_t = _nb_cost(trial, code, xy, X, w, s, n, fc, x0c, y0c, v)
            else:
                cost_t, behind_t = _nb_eval_into(trial, code, xyf, Xf, wf, s, n, fc, x0c, y0c, vf, Nt, gt, Rw, Dw,
                                                 Ww, Gw)
            if behind_t > 0 or not np.isfinite(cost_t):
                cost_t = np.inf
            accept = (cost_t < cost) or (small and (cost_t <= cost * (1 + 1e-12) + 1e-30))
            last_accepted = accept
            if accept:
                for i in range(6):
                    p[i] = trial[i]
                cost = cost_t
                mu = max(mu * 0.1, 1e-12)
            else:
                mu = mu * 10.0
            floor = (not small) and (not accept) and finite and (pred <= 1e-9 * cost)  # _RTOL_FLOOR
            info[c, 0] = step_rms
            info[c, 1] = pred / max(cost, 1e-300)
            info[c, 2] = mu
            if small or floor:
                # converged: N stays the linearisation before the last step, as on the reference path
                reason[c] = _RS_SMALL if small else _RS_FLOOR
                I[c, _I_CONVERGED] = 1
                done = True
                break
            if mu > 1e12:
                reason[c] = _RS_STALLED
                done = True
                break
            if accept:
                for i in range(6):
                    g[i] = gt[i]
                    for j in range(6):
                        N[i, j] = Nt[i, j]
        if not done:
            reason[c] = _RS_MAXIT  # N is the linearisation at the final p (the reference relinearises there)
        if not last_accepted:  # residuals and cost at the final parameters
            cost, _ = _nb_cost(p, code, xy, X, w, s, n, fc, x0c, y0c, v)
        I[c, _I_ITERATIONS] = it
        F[c, _F_COST] = cost
        for i in range(6):
            F[c, _F_PARAMS + i] = p[i]
        # covariance as _results: sigma0^2 N^-1 through the Jacobi-scaled inverse
        sc = np.empty(6)
        for i in range(6):
            sc[i] = np.sqrt(N[i, i]) if N[i, i] > 0 else 1.0
        Ns = np.empty((6, 6))
        for i in range(6):
            for j in range(6):
                Ns[i, j] = N[i, j] / (sc[i] * sc[j])
        Qs = np.empty((6, 6))
        inverted = _nb_inverse(Ns, Qs)
        cond, ok = _nb_condition(Ns, Qs, inverted)
        F[c, _F_COND] = cond
        if not (ok and inverted):
            status[c] = _ST_SINGULAR
            return
        red = 2 * n - 6
        s0c = np.sqrt(cost / max(red, 1)) if red > 0 else np.nan
        F[c, _F_SIGMA0] = s0c
        for i in range(6):
            for j in range(6):
                F[c, _F_COV + 6 * i + j] = s0c * s0c * (Qs[i, j] / (sc[i] * sc[j]))
        for i in range(6):
            F[c, _F_STD + i] = np.sqrt(abs(F[c, _F_COV + 7 * i]))
        R = np.empty((3, 3))
        D = np.empty((3, 3, 3))
        _nb_rotation(code, p[3:6], R, D)
        rot = np.zeros(4)
        if not _nb_from_matrix(out_code, R, rot):
            status[c] = _ST_CONVERT
        for i in range(4):
            F[c, _F_ROT + i] = rot[i]

    @_njit
    def _nb_prepare(X, origin, have_origin):  # pragma: no cover - jitted
        """The common origin (the centroid of all points, unless given) and X - origin."""
        K = X.shape[0]
        o = np.zeros(3)
        if have_origin:
            o[:] = origin
        else:
            for k in range(K):
                for i in range(3):
                    o[i] += X[k, i]
            for i in range(3):
                o[i] /= K
        Xl = np.empty((K, 3))
        for k in range(K):
            for i in range(3):
                Xl[k, i] = X[k, i] - o[i]
        return o, Xl

    @_njit
    def _nb_solve_serial(xy, X, w, starts, counts, f, x0, y0, code, out_code, method, params0, origin, have_origin,
                         max_it, tol):  # pragma: no cover - jitted
        """All images, one after the other (small calls: no thread pool to wake)."""
        C = starts.shape[0]
        o, Xl = _nb_prepare(X, origin, have_origin)
        F = np.zeros((C, _F_SIZE))
        I = np.zeros((C, _I_SIZE), dtype=np.int64)
        v = np.empty((X.shape[0], 2))
        for c in range(C):
            _nb_solve_image(c, xy, Xl, w, starts, counts, f, x0, y0, code, out_code, method, params0, max_it,
                            tol, F, I, v)
        return F, I, v, o


# --------------------------------------------------------------------------------------------
# public API


def _lsq_system(system: str) -> str:
    sys_ = _rot.get(system)
    return sys_.name if sys_.n_params == 3 else "axis-angle"


def _parse_calibrate(calibrate) -> tuple[int, ...]:
    if calibrate in (None, False, (), ""):
        return ()
    if calibrate is True:
        calibrate = _INTERIOR_NAMES
    if isinstance(calibrate, str):
        calibrate = (calibrate,)
    out = []
    for name in calibrate:
        if name not in _INTERIOR_NAMES:
            raise ValueError(f"calibrate entries must be among {_INTERIOR_NAMES}, got {name!r}")
        out.append(_INTERIOR_NAMES.index(name))
    return tuple(sorted(set(out)))


def _weights(sigma_xy, K: int) -> np.ndarray:
    """Weights ``1 / sigma^2`` (K, 2) from a scalar, (K,) or (K, 2) a-priori sigma (mm)."""
    if sigma_xy is None:
        return np.ones((K, 2))
    try:
        s = np.asarray(sigma_xy, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"sigma_xy must be numbers (mm), got {type(sigma_xy).__name__}") from exc
    if s.ndim == 1 and s.shape == (K,):
        s = s[:, None]
    if not (s.ndim == 0 or s.shape in ((K, 1), (K, 2))):
        raise ValueError(f"sigma_xy must be a scalar, ({K},) or ({K}, 2), got shape {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"sigma_xy must be finite and > 0 mm, got min {np.min(s)!r}")
    return np.broadcast_to(1.0 / s**2, (K, 2)).copy()


def _start_params(start, xy_red, Xl, f_arr, cam, starts, counts, C, lsq_system, origin, system, ratios):
    """Starting parameters (C, 6) in the shifted frame and the method name per camera."""
    R = np.tile(np.eye(3), (C, 1, 1))
    Xs = np.zeros((C, 3))
    method = [""] * C
    if isinstance(start, (list, tuple)) and start and all(isinstance(s, Exterior) for s in start) or isinstance(start, Exterior):
        exts = [start] * C if isinstance(start, Exterior) else list(start)
        if len(exts) != C:
            raise ValueError(f"{len(exts)} start exteriors given for {C} cameras")
        R = np.stack([e.R for e in exts])
        Xs = np.stack([e.position for e in exts]) - origin
        method = ["user"] * C
        ok = np.ones(C, dtype=bool)
    else:
        if start not in ("auto", "dlt", "planar", "vertical", "p3p"):
            raise ValueError(f"start must be 'auto', 'dlt', 'planar', 'vertical', 'p3p' or an Exterior, got {start!r}")
        want = []
        for c in range(C):
            lin, plan = ratios[c]
            n = counts[c]
            if start == "auto":
                if n >= 6 and plan >= FLAT_RATIO:
                    want.append("dlt")
                elif n >= 4 and plan < FLAT_RATIO:
                    want.append("planar")
                elif n >= 4:
                    want.append("p3p")
                else:
                    want.append("vertical")
            else:
                if start == "dlt":
                    _require_dlt(int(n), plan)
                if start == "planar" and n < 4:
                    raise ValueError(f"the planar start needs at least 4 control points, got {n}")
                want.append(start)
        want = np.array(want)
        ok = np.zeros(C, dtype=bool)
        if np.any(want == "dlt"):
            M = _dlt_M(xy_red, Xl, cam, starts, counts, C)
            Rd, Xd, okd = _decompose_M(M, f_arr, Xl, cam, counts)
            m = want == "dlt"
            R[m], Xs[m], ok[m] = Rd[m], Xd[m], okd[m]
        if np.any(want == "planar"):
            Rp, Xp, okp = _planar_start(xy_red, Xl, f_arr, cam, starts, counts, C)
            m = want == "planar"
            R[m], Xs[m], ok[m] = Rp[m], Xp[m], okp[m]
        if np.any(want == "vertical"):
            Rv, Xv, okv = _vertical_start(xy_red, Xl, f_arr, cam, starts, counts, C)
            m = want == "vertical"
            R[m], Xs[m], ok[m] = Rv[m], Xv[m], okv[m]
        # P3P starts are per camera (only images with 4-5 points need them; outside the iterations)
        for c in np.flatnonzero(want == "p3p"):
            sl = slice(starts[c], starts[c] + counts[c])
            res = _p3p_start(xy_red[sl], Xl[sl], f_arr[c])
            if res is not None:
                R[c], Xs[c] = res
                ok[c] = True
        method = list(want)
    for c in np.flatnonzero(~ok):
        raise ResectionError(f"camera {c}: the {method[c]} start failed (degenerate or mirrored geometry); pass start=Exterior(...)")
    rot = _rot.get(lsq_system).from_matrix(R, **({"gimbal_lock": "kappa-zero"} if "kappa" in lsq_system else {}))
    return np.concatenate([Xs, rot], axis=1), method


def _check_in_front(params, system, f, x0, y0, X, xy, w, cam, starts, counts, method):
    _, _, behind = _residual_eval(params, system, f, x0, y0, (), X, xy, w, cam, starts, counts)
    for c in np.flatnonzero(behind > 0):
        raise BehindCameraError(
            f"camera {c}: {int(behind[c])} of {counts[c]} control points are behind the camera "
            f"(Zbar >= 0) at the {method[c]} start; "
            + ("all of them: the data or the start look mirrored" if behind[c] == counts[c] else "check the start")
        )


#: With ``parallel=True`` (the default), the observations from which :func:`resect_batch` splits the
#: images into one contiguous share per usable CPU core and runs the shares on Python threads (the
#: compiled kernel releases the GIL: ``nogil=True``); below it, or with ``parallel=False``, the
#: images run on the calling thread. Pass ``parallel=False`` when the caller already keeps every
#: core busy (its own thread or process pool): the shares would only contend there
#: (reports/resection_bench.md measures both).
PARALLEL_MIN_OBSERVATIONS = 4000


_POOL: list = []
_POOL_LOCK = threading.Lock()


def _usable_cores() -> int:
    import os

    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def _thread_pool():
    """The worker threads of ``parallel=True`` (one per usable core; the calling thread takes a share
    too, so one of them idles), created once and kept: a
    fresh pool per call starts threads whose malloc arenas are cold, and the kernel's small
    allocations then page-fault (measured: 8-12 ms instead of 7-8 ms per 400-image call)."""
    with _POOL_LOCK:
        if not _POOL:
            from concurrent.futures import ThreadPoolExecutor

            cores = _usable_cores()
            _POOL.append((ThreadPoolExecutor(cores, thread_name_prefix="conventions-resect"), cores))
        return _POOL[0]


def _solve_threads(xy_s, X_s, w, starts, counts, f_arr, x0_arr, y0_arr, code, out_code, method, params0, origin,
                   have_origin, max_it, tol):
    """``_nb_solve_serial`` over contiguous shares of the images on one thread per core (the
    kernel is ``nogil``): the same per-image results, in the same arrays."""
    C = starts.shape[0]
    pool, cores = _thread_pool()
    T = max(1, min(cores, C))
    if not have_origin:  # the common origin first, exactly as the kernel forms it
        origin, _ = _nb_prepare(X_s, origin, False)
    cuts = np.linspace(0, C, T + 1).astype(np.int64)

    def share(a, b):
        # copies, not views: the compiled code's reference counting of an array it reads writes to
        # that array's (atomic) counter, and threads sharing one counter stall on its cache line
        lo, hi = int(starts[a]), int(starts[b - 1] + counts[b - 1])
        return _nb_solve_serial(xy_s[lo:hi].copy(), X_s[lo:hi], w[lo:hi].copy(), starts[a:b] - lo,
                                counts[a:b].copy(), f_arr[a:b].copy(), x0_arr[a:b].copy(), y0_arr[a:b].copy(), code,
                                out_code, method[a:b].copy(), params0[a:b].copy(), origin.copy(), True, max_it, tol)

    bounds = [(int(cuts[t]), int(cuts[t + 1])) for t in range(T) if cuts[t + 1] > cuts[t]]
    # the calling thread solves the first share itself (it is running already: only the other
    # shares wait for a pool thread to wake), then collects the others in order
    futures = [pool.submit(share, a, b) for a, b in bounds[1:]]
    parts = [share(*bounds[0])] + [fut.result() for fut in futures]
    F = np.concatenate([p[0] for p in parts])
    I = np.concatenate([p[1] for p in parts])
    v = np.concatenate([p[2] for p in parts])
    return F, I, v, origin

_BACKENDS = ("numba", "numpy")


def _reason_text(code: int, info, tol_mm: float, max_iterations: int) -> str:
    """The reference path's wording of the stopping reason (``_lm_batch``)."""
    step_rms, pred_rel, mu = info
    if code == _RS_SMALL:
        return (f"converged: Gauss-Newton step {step_rms:.2e} mm (tol {tol_mm:g} mm), "
                f"predicted cost decrease {pred_rel:.1e} relative")
    if code == _RS_FLOOR:
        return (f"converged: the Gauss-Newton step ({step_rms:.2e} mm) predicts a cost decrease of "
                f"{pred_rel:.1e} relative, below the cost's rounding")
    if code == _RS_STALLED:
        return f"stalled: no cost decrease with damping mu = {mu:.1e} (step {step_rms:.2e} mm)"
    return f"not converged: max_iterations = {max_iterations} reached"


class _Reasons(Sequence):
    """The stopping reason of every image (a sequence of strings, as the reference path's tuple),
    worded on access: a block of thousands of images keeps its codes, not thousands of strings."""

    def __init__(self, codes, info, tol_mm: float, max_iterations: int):
        self._codes, self._info, self._tol, self._max_it = codes, info, tol_mm, max_iterations

    def __len__(self) -> int:
        return len(self._codes)

    def __getitem__(self, c):
        if isinstance(c, slice):
            return tuple(self[i] for i in range(*c.indices(len(self))))
        return _reason_text(int(self._codes[c]), self._info[c].tolist(), self._tol, self._max_it)

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and len(other) == len(self) and all(a == b for a, b in zip(self, other))

    def __repr__(self) -> str:
        return repr(tuple(self))


def _auto_method(n: int, plan: float) -> str:
    """``start="auto"``'s choice for one image (``_start_params``)."""
    if n >= 6 and plan >= FLAT_RATIO:
        return "dlt"
    if n >= 4 and plan < FLAT_RATIO:
        return "planar"
    return "p3p" if n >= 4 else "vertical"


def _numpy_starts(want, sel, xy_s, Xl, interiors, interior, counts, starts, C):
    """The non-DLT starts (planar, vertical, p3p) of the images ``sel``, vectorised across images
    as on the reference path: (R (C, 3, 3), Xs (C, 3), ok (C,))."""
    f_arr = np.array([i.f for i in interiors])
    cam = np.repeat(np.arange(C), counts)
    if isinstance(interior, Interior):
        xy_red = xy_s - np.array([interior.x0, interior.y0])
    else:
        xy_red = xy_s - np.stack([np.array([i.x0 for i in interiors])[cam], np.array([i.y0 for i in interiors])[cam]], 1)
    want_a = np.array(want)
    R0 = np.tile(np.eye(3), (C, 1, 1))
    Xs0 = np.zeros((C, 3))
    ok = np.zeros(C, dtype=bool)
    for name, fn in (("planar", _planar_start), ("vertical", _vertical_start)):
        m = (want_a == name) & sel
        if m.any():
            Rm, Xm, okm = fn(xy_red, Xl, f_arr, cam, starts, counts, C)
            R0[m], Xs0[m], ok[m] = Rm[m], Xm[m], okm[m]
    for c in np.flatnonzero((want_a == "p3p") & sel):
        sl = slice(starts[c], starts[c] + counts[c])
        res = _p3p_start(xy_red[sl], Xl[sl], f_arr[c])
        if res is not None:
            R0[c], Xs0[c] = res
            ok[c] = True
    return R0, Xs0, ok


def _resect_core_fast(xy, X, cam_idx, C, interior, *, system, start, calibrate, sigma_xy, max_iterations, tol_mm,
                      parallel=False):
    """The compiled path of :func:`_resect_core`: the same result, or None where the reference path
    must run (self-calibration, a system the kernel does not know, and every input the reference
    path refuses or treats specially: it then raises its own error, word for word).

    Python work is O(1) NumPy calls per call (validation, sorting by image, the non-DLT starts
    vectorised across images); the checks (duplicates, collinear points), the DLT start, the
    in-front check, the iterations, the covariance and the output rotation of every image run in
    one compiled call.
    """
    if _numba is None:  # pragma: no cover - numba is a declared dependency
        return None
    if not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1 or not (tol_mm > 0):
        return None
    sys_ = _rot.get(system)
    lsq_system = _lsq_system(system)
    code = _rot_code(lsq_system)
    out_code = _OUT_QUATERNION if (sys_.name == "quaternion" and _rot.get("quaternion") is sys_) else _rot_code(sys_)
    if code is None or out_code is None or _parse_calibrate(calibrate):
        return None
    interiors = _interior_arrays(interior, C)
    _check_distortion(interiors)
    K = xy.shape[0]
    if C == 1:
        order = None
        counts = np.array([K], dtype=np.int64)
        starts = np.zeros(1, dtype=np.int64)
    else:
        order = None if bool(np.all(cam_idx[1:] >= cam_idx[:-1])) else np.argsort(cam_idx, kind="stable")
        counts = np.bincount(cam_idx, minlength=C).astype(np.int64)
        starts = np.zeros(C, dtype=np.int64)
        np.cumsum(counts[:-1], out=starts[1:])
    if counts.min() < 3:
        return None
    w = _weights(sigma_xy, K)
    if order is None:
        xy_s, X_s = np.ascontiguousarray(xy), np.ascontiguousarray(X)
    else:
        xy_s, X_s, w = xy[order], X[order], w[order]
    if isinstance(interior, Interior):
        f_arr, x0_arr, y0_arr = np.full(C, interior.f), np.full(C, interior.x0), np.full(C, interior.y0)
    else:
        f_arr = np.array([i.f for i in interiors])
        x0_arr = np.array([i.x0 for i in interiors])
        y0_arr = np.array([i.y0 for i in interiors])
    params0 = np.zeros((C, 6))
    origin = np.zeros(3)
    have_origin = False
    user = isinstance(start, Exterior) or (isinstance(start, (list, tuple)) and start
                                           and all(isinstance(s, Exterior) for s in start))
    if user:
        exts = [start] * C if isinstance(start, Exterior) else list(start)
        if len(exts) != C:
            return None
        origin, have_origin = X_s.mean(axis=0), True
        R0 = np.stack([e.R for e in exts])
        Xs0 = np.stack([e.position for e in exts]) - origin
        want = ("user",) * C
        method = np.full(C, _M_GIVEN, dtype=np.int64)
    elif not isinstance(start, str) or start not in ("auto", "dlt", "planar", "vertical", "p3p"):
        return None
    elif start in ("auto", "dlt", "planar"):
        method = np.full(C, {"auto": _M_AUTO, "dlt": _M_DLT, "planar": _M_PLANAR}[start], dtype=np.int64)
        want = None  # decided per image in the kernel
    else:
        origin, have_origin = X_s.mean(axis=0), True
        try:
            R0, Xs0, ok = _numpy_starts((start,) * C, np.ones(C, dtype=bool), xy_s, X_s - origin, interiors, interior,
                                        counts, starts, C)
        except (ValueError, np.linalg.LinAlgError):
            return None
        if not ok.all():
            return None
        want = (start,) * C
        method = np.full(C, _M_GIVEN, dtype=np.int64)
    kw = {"gimbal_lock": "kappa-zero"} if "kappa" in lsq_system else {}
    if method[0] == _M_GIVEN:
        try:
            params0 = np.concatenate([Xs0, _rot.get(lsq_system).from_matrix(R0, **kw)], axis=1)
        except ValueError:
            return None
    threads = parallel and C > 1 and K >= PARALLEL_MIN_OBSERVATIONS and _usable_cores() > 1
    solver = _solve_threads if threads else _nb_solve_serial
    args = (f_arr, x0_arr, y0_arr, code, out_code)
    F, I, v, origin = solver(xy_s, X_s, w, starts, counts, *args, method, params0, origin, have_origin,
                             int(max_iterations), float(tol_mm))
    status = I[:, _I_STATUS]
    if status.any():
        need = status == _ST_NEED_START
        if not np.all(need | (status == 0)):
            return None
        # start="auto" images that the DLT does not fit: their starts in NumPy, a second call for them
        plan = F[:, _F_PLAN]
        done_m = I[:, _I_METHOD].tolist()
        want = tuple(_M_NAMES[done_m[c]] if not need[c] else _auto_method(int(counts[c]), float(plan[c]))
                     for c in range(C))
        try:
            R0, Xs0, ok = _numpy_starts(want, need, xy_s, X_s - origin, interiors, interior, counts, starts, C)
        except (ValueError, np.linalg.LinAlgError):
            return None
        if not ok[need].all():
            return None
        try:
            params0[need] = np.concatenate([Xs0[need], _rot.get(lsq_system).from_matrix(R0[need], **kw)], axis=1)
        except ValueError:
            return None
        method = np.where(need, _M_GIVEN, _M_SKIP).astype(np.int64)
        F2, I2, v2, _ = solver(xy_s, X_s, w, starts, counts, *args, method, params0, origin, True,
                               int(max_iterations), float(tol_mm))
        if I2[need, _I_STATUS].any():
            return None
        F[need], I[need] = F2[need], I2[need]
        rows = np.repeat(need, counts)
        v[rows] = v2[rows]
    elif want is None:
        want = tuple(_M_NAMES[m] for m in I[:, _I_METHOD].tolist())
    reasons = _Reasons(I[:, _I_REASON].copy(), F[:, _F_INFO:_F_INFO + 3].copy(), float(tol_mm), int(max_iterations))
    if order is None:
        residuals = v
    else:
        residuals = np.empty_like(v)
        residuals[order] = v
    params = F[:, _F_PARAMS:_F_PARAMS + 6]
    return BatchResectionResult(
        system=sys_.name, positions=params[:, :3] + origin,
        rotations=F[:, _F_ROT:_F_ROT + (4 if out_code == _OUT_QUATERNION else 3)], sigma0=F[:, _F_SIGMA0],
        covariance_full=F[:, _F_COV:_F_COV + 36].reshape(C, 6, 6), std=F[:, _F_STD:_F_STD + 6],
        iterations=I[:, _I_ITERATIONS], converged=I[:, _I_CONVERGED].astype(bool), reasons=reasons,
        redundancy=2 * counts - 6, residuals=residuals, parameter_names=("Xs", "Ys", "Zs") + _rot.get(lsq_system).params,
        covariance_system=lsq_system, _interiors=tuple(interiors), _calib=(), _params=params,
        _obs=(order, starts, counts), _methods=want, _warn=(F[:, _F_COND], None),
    )

#: (system name -> (RotationSystem, lsq system name, kernel code, output code, parameter names)) for
#: :func:`_resect_one_fast`; an entry is used only while the registry still holds the same object
_SYSTEM_CACHE: dict = {}


def _resect_one_fast(xy, X, interior, system, start, max_iterations, tol_mm):
    """:func:`resect`'s common case (one image, unit weights, DLT, planar or automatic start, no
    self-calibration) on the compiled path with the fewest Python steps; the same result as
    ``_resect_core_fast(...)[0]``, or None for anything else (the general path then decides)."""
    if _numba is None or not isinstance(system, str) or interior.distortion is not None:
        return None
    if not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1 or not (tol_mm > 0):
        return None
    entry = _SYSTEM_CACHE.get(system)
    sys_ = _rot.get(system)
    if entry is None or entry[0] is not sys_:
        lsq_system = _lsq_system(system)
        code = _rot_code(lsq_system)
        out_code = _OUT_QUATERNION if (sys_.name == "quaternion" and _rot.get("quaternion") is sys_) else _rot_code(sys_)
        if code is None or out_code is None:
            return None
        entry = (sys_, lsq_system, code, out_code, ("Xs", "Ys", "Zs") + _rot.get(lsq_system).params)
        _SYSTEM_CACHE[system] = entry
    sys_, lsq_system, code, out_code, names = entry
    K = xy.shape[0]
    F, I, v, origin = _nb_solve_serial(
        np.ascontiguousarray(xy), np.ascontiguousarray(X), np.ones((K, 2)), np.zeros(1, dtype=np.int64),
        np.array([K], dtype=np.int64), np.array([interior.f]), np.array([interior.x0]), np.array([interior.y0]), code,
        out_code, np.array([{"auto": _M_AUTO, "dlt": _M_DLT, "planar": _M_PLANAR}[start]], dtype=np.int64),
        np.zeros((1, 6)), np.zeros(3),
        False, int(max_iterations), float(tol_mm))
    Fc, Ic = F[0], I[0]
    if Ic[_I_STATUS]:
        return None
    red = 2 * K - 6
    warn = []
    if red > 0:
        cond = Fc[_F_COND]
        if not cond < 1e12:
            warn.append(f"normal matrix nearly singular (condition {cond:.2e}): the geometry does not "
                        f"determine all of {names}")
        cov = Fc[_F_COV:_F_COV + 36].reshape(6, 6)
        s0, std = float(Fc[_F_SIGMA0]), Fc[_F_STD:_F_STD + 6]
    else:
        cov = s0 = std = None
        warn.append("no redundancy (3 points): sigma0 and the covariance are undetermined")
    n_rot = 4 if out_code == _OUT_QUATERNION else 3
    return ResectionResult(
        exterior=Exterior(Fc[_F_PARAMS:_F_PARAMS + 3] + origin, Fc[_F_ROT:_F_ROT + n_rot], sys_.name),
        interior=interior, sigma0=s0, covariance=cov, covariance_full=cov, std=std, parameter_names=names,
        covariance_system=lsq_system, residuals=v, iterations=int(Ic[_I_ITERATIONS]), converged=bool(Ic[_I_CONVERGED]),
        reason=_reason_text(int(Ic[_I_REASON]), Fc[_F_INFO:_F_INFO + 3].tolist(), float(tol_mm), int(max_iterations)),
        redundancy=red, inliers=np.ones(K, dtype=bool), start=_M_NAMES[int(Ic[_I_METHOD])], warnings=tuple(warn),
    )


def resect_batch(
    xy_photo,
    X_world,
    cam_idx,
    interior,
    *,
    system: str = "phi-omega-kappa",
    start="auto",
    calibrate=None,
    sigma_xy=None,
    max_iterations: int = 50,
    tol_mm: float = 1e-10,
    backend: str = "numba",
    parallel: bool = True,
) -> "BatchResectionResult":
    """Resect many images at once (vectorised across images).

    Parameters
    ----------
    xy_photo : ``(K, 2)`` observed photo coordinates, mm (distortion-free), of all images.
    X_world : ``(K, 3)`` the control point of each observation.
    cam_idx : ``(K,)`` int, image index of each observation, ``0 .. C-1`` (every image >= 3 points).
    interior : one :class:`Interior` for all images or a sequence of C.
    system : rotation system of the results.
    start : ``"auto"``, ``"dlt"``, ``"planar"``, ``"vertical"``, ``"p3p"``, an :class:`Exterior`
        (all images) or a sequence of C exteriors.
    calibrate : None, True (all of f, x0, y0) or names among ``("f", "x0", "y0")``: estimate them
        per image (self-calibration).
    sigma_xy : a-priori standard deviation of the photo coordinates, mm: scalar, (K,) or (K, 2).
    max_iterations, tol_mm : iteration limit and the convergence threshold (RMS image-space effect
        of the Gauss-Newton step, mm).
    backend : ``"numba"`` (default; every image's iterations in one compiled call) or ``"numpy"``
        (the reference path); the same results to rounding.
    parallel : with the numba backend (default True), run shares of the images on one thread per
        usable core from :data:`PARALLEL_MIN_OBSERVATIONS` observations (the compiled kernel
        releases the GIL); the results are the same either way. False keeps the call on the
        calling thread (for callers that already keep every core busy).

    Returns a :class:`BatchResectionResult`: arrays over the images (``positions``,
    ``rotations``, ``covariance``, ``sigma0``, ``converged``...) and, on indexing or iteration, one
    :class:`ResectionResult` per image in image order.
    """
    xy = as_float_array(xy_photo, "xy_photo (mm)", (2,))
    X = as_float_array(X_world, "X_world", (3,))
    if xy.ndim != 2 or X.ndim != 2 or xy.shape[0] != X.shape[0]:
        raise ValueError(f"xy_photo (K, 2) and X_world (K, 3) must pair up, got {xy.shape} and {X.shape}")
    cam_idx = np.asarray(cam_idx)
    if cam_idx.shape != (xy.shape[0],) or not np.issubdtype(cam_idx.dtype, np.integer):
        raise TypeError(f"cam_idx must be a (K,) integer array, got dtype {cam_idx.dtype} shape {cam_idx.shape}")
    if cam_idx.size == 0 or cam_idx.min() < 0:
        raise ValueError("cam_idx must be non-empty and >= 0")
    C = int(cam_idx.max()) + 1
    return _resect_dispatch(backend, xy, X, cam_idx, C, interior, system=system, start=start, calibrate=calibrate,
                            sigma_xy=sigma_xy, max_iterations=max_iterations, tol_mm=tol_mm, parallel=bool(parallel))


def _resect_dispatch(backend, xy, X, cam_idx, C, interior, parallel=False, **kw):
    """The compiled path where it applies, else (and for every refused input) the reference path."""
    if backend not in _BACKENDS:
        raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    if cam_idx is None:
        cam_idx = np.zeros(xy.shape[0], dtype=np.intp)
    if backend == "numba":
        res = _resect_core_fast(xy, X, cam_idx, C, interior, parallel=parallel, **kw)
        if res is not None:
            return res
    return _resect_core(xy, X, cam_idx, C, interior, **kw)


def _resect_core(xy, X, cam_idx, C, interior, *, system, start, calibrate, sigma_xy, max_iterations, tol_mm):
    if not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
        raise ValueError(f"max_iterations must be a positive int, got {max_iterations!r}")
    if not (tol_mm > 0):
        raise ValueError(f"tol_mm must be > 0, got {tol_mm!r}")
    sys_ = _rot.get(system)
    lsq_system = _lsq_system(system)
    calib_idx = _parse_calibrate(calibrate)
    interiors = _interior_arrays(interior, C)
    _check_distortion(interiors)
    order = np.argsort(cam_idx, kind="stable")
    cam = cam_idx[order]
    counts = np.bincount(cam, minlength=C)
    few = np.flatnonzero(counts < 3)
    if few.size:
        raise ValueError(
            f"space resection needs at least 3 control points per image; image(s) {few[:5].tolist()} have "
            f"{counts[few[:5]].tolist()}"
        )
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    xy_s = xy[order]
    X_s = X[order]
    w = _weights(sigma_xy, xy.shape[0])[order]
    _check_duplicates_batch(X_s, cam, order, C)
    ratios = _check_geometry_batch(X_s, cam, starts, counts, C)
    origin = X_s.mean(axis=0)
    Xl = X_s - origin
    f_arr = np.array([i.f for i in interiors])
    x0_arr = np.array([i.x0 for i in interiors])
    y0_arr = np.array([i.y0 for i in interiors])
    xy_red = xy_s - np.stack([x0_arr[cam], y0_arr[cam]], axis=1)
    params0, method = _start_params(start, xy_red, Xl, f_arr, cam, starts, counts, C, lsq_system, origin, system, ratios)
    _check_in_front(params0, lsq_system, f_arr, x0_arr, y0_arr, Xl, xy_s, w, cam, starts, counts, method)
    if calib_idx:
        init = np.stack([f_arr, x0_arr, y0_arr], axis=1)[:, list(calib_idx)]
        params0 = np.concatenate([params0, init], axis=1)
    K = xy.shape[0]
    nmax = int(counts.max())
    if C * nmax <= 1.5 * K:
        # pad every image to nmax observations with weight-0 copies of its first point: the normal
        # equations become one batched matrix product (BLAS), and the copies contribute nothing
        slots = np.arange(nmax)[None, :]
        real = slots < counts[:, None]
        src = (starts[:, None] + np.where(real, slots, 0)).ravel()
        real_idx = np.flatnonzero(real.ravel())
        sol = _lm_batch(xy_s[src], Xl[src], w[src] * real.reshape(-1, 1), np.repeat(np.arange(C), nmax),
                        np.arange(C) * nmax, np.full(C, nmax), params0, lsq_system, f_arr, x0_arr, y0_arr, calib_idx,
                        max_iterations=int(max_iterations), tol_mm=float(tol_mm), n_real=counts, uniform=True)
        sol.v = sol.v[real_idx]
    else:
        sol = _lm_batch(xy_s, Xl, w, cam, starts, counts, params0, lsq_system, f_arr, x0_arr, y0_arr, calib_idx,
                        max_iterations=int(max_iterations), tol_mm=float(tol_mm), n_real=counts, uniform=False)
    return _results(sol, interiors, sys_, lsq_system, calib_idx, origin, order, starts, counts, method)


@dataclass(frozen=True, eq=False)
class BatchResectionResult:
    """Outcome of :func:`resect_batch`: per-image arrays, and a :class:`ResectionResult` per image
    on indexing or iteration (built on demand: a block of thousands of images stays arrays).

    Attributes (C images, u unknowns)
    ----------
    positions : ``(C, 3)`` projection centres; rotations : ``(C, 3|4)`` in ``system``.
    sigma0 : ``(C,)`` (NaN where the redundancy is 0); covariance_full : ``(C, u, u)``;
    std : ``(C, u)``; iterations, converged : ``(C,)``; reasons : C strings; redundancy : ``(C,)``.
    residuals : ``(K, 2)`` observed minus computed, mm, in the caller's observation order.
    """

    system: str
    positions: np.ndarray
    rotations: np.ndarray
    sigma0: np.ndarray
    covariance_full: np.ndarray
    std: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    reasons: Sequence[str]
    redundancy: np.ndarray
    residuals: np.ndarray
    parameter_names: tuple[str, ...]
    covariance_system: str
    _interiors: tuple = field(repr=False)
    _calib: tuple = field(repr=False)
    _params: np.ndarray = field(repr=False)
    _obs: tuple = field(repr=False)  # (order (None: the identity), starts, counts)
    _methods: tuple = field(repr=False)
    _warn: tuple = field(repr=False)  # (cond (C,), corr (C, u, u))

    @property
    def covariance(self) -> np.ndarray:
        """``(C, 6, 6)`` exterior covariances."""
        return self.covariance_full[:, :6, :6]

    def __len__(self) -> int:
        return self.positions.shape[0]

    def __iter__(self):
        return (self[c] for c in range(len(self)))

    def __getitem__(self, c: int) -> ResectionResult:
        C = len(self)
        if not isinstance(c, (int, np.integer)) or not -C <= c < C:
            raise IndexError(f"image index {c!r} out of range for {C} images")
        c = int(c) % C
        order, starts, counts = self._obs
        u = len(self.parameter_names)
        names = self.parameter_names
        intr = self._interiors[c]
        if self._calib:
            intr = intr.with_(**{_INTERIOR_NAMES[i]: float(self._params[c, 6 + j]) for j, i in enumerate(self._calib)})
        warn = []
        if self.redundancy[c] > 0:
            cond = self._warn[0][c]
            if not cond < 1e12:
                warn.append(f"normal matrix nearly singular (condition {cond:.2e}): the geometry does not "
                            f"determine all of {names}")
            # exterior pairs (Xs with phi, Ys with omega) are highly correlated in every narrow-angle
            # resection and still well determined; the warning is for the self-calibrated interior
            if u > 6:  # (the compiled path never self-calibrates and stores no correlations)
                corr = self._warn[1][c]
                iu = np.triu_indices(u, 1)
                hi = (np.abs(corr[iu]) > CORRELATION_WARNING) & (iu[1] >= 6)
            for a, b in (zip(iu[0][hi], iu[1][hi]) if u > 6 else ()):
                warn.append(f"correlation({names[a]}, {names[b]}) = {corr[a, b]:+.5f}: not separable with this geometry")
            s0, covf, std = float(self.sigma0[c]), self.covariance_full[c], self.std[c]
        else:
            s0, covf, std = None, None, None
            warn.append("no redundancy (3 points): sigma0 and the covariance are undetermined")
        if order is None:  # observations already in image order (the compiled path on sorted input)
            rows = slice(int(starts[c]), int(starts[c] + counts[c]))
        else:
            rows = np.sort(order[starts[c]:starts[c] + counts[c]])
        return ResectionResult(
            exterior=Exterior(self.positions[c], self.rotations[c], self.system), interior=intr, sigma0=s0,
            covariance=None if covf is None else covf[:6, :6], covariance_full=covf, std=std,
            parameter_names=names, covariance_system=self.covariance_system, residuals=self.residuals[rows].copy(),
            iterations=int(self.iterations[c]), converged=bool(self.converged[c]), reason=self.reasons[c],
            redundancy=int(self.redundancy[c]), inliers=np.ones(int(counts[c]), dtype=bool),
            start=self._methods[c], warnings=tuple(warn),
        )


def _results(sol, interiors, sys_, lsq_system, calib_idx, origin, order, starts, counts, method) -> BatchResectionResult:
    """The batched result from the solution: batched linear algebra, no per-image loop."""
    C, u = sol.params.shape
    names = ("Xs", "Ys", "Zs") + _rot.get(lsq_system).params + tuple(_INTERIOR_NAMES[i] for i in calib_idx)
    red = 2 * counts - u
    R = _rot.get(lsq_system).matrix(sol.params[:, 3:6])
    try:
        rot_out = sys_.from_matrix(R)
    except _rot.GimbalLockError:
        rot_out = sys_.from_matrix(R, gimbal_lock="kappa-zero")
    if 0 in calib_idx:
        fcol = sol.params[:, 6 + list(calib_idx).index(0)]
        if np.any(fcol <= 0):
            bad = int(np.flatnonzero(fcol <= 0)[0])
            raise ResectionError(f"camera {bad}: self-calibration drove f to {fcol[bad]!r} mm")
    dN = np.einsum("cii->ci", sol.N)
    sc = np.sqrt(np.where(dN > 0, dN, 1.0))
    Ns = sol.N / (sc[:, :, None] * sc[:, None, :])
    ev = np.linalg.eigvalsh(Ns)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(ev[:, 0] > 0, ev[:, -1] / ev[:, 0], np.inf)
        try:
            Q = np.linalg.inv(Ns)
        except np.linalg.LinAlgError:  # an exactly singular image: pseudo-inverse for all
            Q = np.linalg.pinv(Ns, hermitian=True)
        Q = Q / (sc[:, :, None] * sc[:, None, :])
        s0 = np.where(red > 0, np.sqrt(sol.cost / np.maximum(red, 1)), np.nan)
        cov = s0[:, None, None] ** 2 * Q
        std = np.sqrt(np.abs(np.einsum("cii->ci", cov)))
        corr = cov / (std[:, :, None] * std[:, None, :])
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    return BatchResectionResult(
        system=sys_.name, positions=sol.params[:, :3] + origin, rotations=rot_out, sigma0=s0, covariance_full=cov,
        std=std, iterations=sol.iterations, converged=sol.converged, reasons=tuple(sol.reason), redundancy=red,
        residuals=sol.v[inv], parameter_names=names, covariance_system=lsq_system, _interiors=tuple(interiors),
        _calib=tuple(calib_idx), _params=sol.params, _obs=(order, starts, counts), _methods=tuple(method),
        _warn=(cond, corr),
    )


def _check_duplicates_batch(X_s, cam, order, C) -> None:
    """Duplicated control points within an image (rows named in the caller's numbering)."""
    # sort on one float key (a fixed projection of the point, offset by image): equal rows of one
    # image get equal keys and land next to each other; equality is then checked exactly
    h = X_s @ np.array([1.0, np.pi, np.e]) + cam * (4.0 * (np.abs(X_s).max() + 1.0) * (1 + np.pi + np.e))
    key = np.argsort(h, kind="stable")
    Xk, ck = X_s[key], cam[key]
    same = np.all(Xk[1:] == Xk[:-1], axis=1) & (ck[1:] == ck[:-1])
    if same.any():
        i = int(np.flatnonzero(same)[0])
        dup, c = Xk[i], int(ck[i])
        rows = np.sort(order[(cam == c) & np.all(X_s == dup, axis=1)])
        where = f" of image {c}" if C > 1 else ""
        raise ValueError(
            f"duplicated control point{where}: X_world rows {rows.tolist()} are the same point {dup.tolist()}; "
            "a point used twice fakes redundancy, give each control point once"
        )


def _check_geometry_batch(X_s, cam, starts, counts, C) -> list[tuple[float, float]]:
    """Per image (s2/s1, s3/s1) of the centred control points; raises when collinear."""
    cX = _segment_sum(X_s, starts, counts) / counts[:, None]
    d = X_s - cX[cam]
    cov = _gram(d[:, None, :], cam, starts, counts, C)
    ev = np.sqrt(np.maximum(np.linalg.eigvalsh(cov), 0.0))  # ascending singular values
    with np.errstate(divide="ignore", invalid="ignore"):
        lin = np.where(ev[:, 2] > 0, ev[:, 1] / ev[:, 2], 0.0)
        plan = np.where(ev[:, 2] > 0, ev[:, 0] / ev[:, 2], 0.0)
    bad = np.flatnonzero(lin < COLLINEAR_RATIO)
    if bad.size:
        c = int(bad[0])
        where = f"image {c}: " if C > 1 else ""
        raise ValueError(
            f"{where}control points are collinear (spread ratio s2/s1 = {lin[c]:.3g} < {COLLINEAR_RATIO:g}): "
            "the rotation about their line is not determined; add points off the line"
        )
    return list(zip(lin.tolist(), plan.tolist()))


def resect(
    xy_photo,
    X_world,
    interior: Interior,
    *,
    system: str = "phi-omega-kappa",
    start="auto",
    calibrate=None,
    sigma_xy=None,
    max_iterations: int = 50,
    tol_mm: float = 1e-10,
    require_convergence: bool = False,
    backend: str = "numba",
) -> ResectionResult:
    """Space resection of one image (API contract).

    Parameters
    ----------
    xy_photo : ``(N, 2)`` observed photo coordinates, mm, x right, y up (distortion-free).
    X_world : ``(N, 3)`` the control points, object unit (metres); N >= 3, no duplicates, not collinear.
    interior : :class:`Interior` (f, x0, y0 in mm).
    system : rotation system of the result (default phi-omega-kappa).
    start : ``"auto"`` (DLT with >= 6 non-coplanar points, planar start for (nearly) coplanar
        points, P3P for 4-5 points, near-vertical for 3), ``"dlt"`` (raises on coplanar points),
        ``"planar"``, ``"vertical"``, ``"p3p"``, or an :class:`Exterior`.
    calibrate : None, True, or names among ``("f", "x0", "y0")`` to self-calibrate; check
        ``result.warnings`` / ``result.correlation``: flat terrain and near-nadir views do not
        separate f from Zs nor x0, y0 from the rotation.
    sigma_xy : a-priori standard deviation of the photo coordinates, mm (scalar, (N,) or (N, 2)).
    max_iterations, tol_mm : iteration limit; convergence when the Gauss-Newton step changes the
        image coordinates by at most ``tol_mm`` (RMS).
    require_convergence : raise :class:`ResectionError` instead of returning a non-converged result.
    backend : ``"numba"`` (default: the compiled loop, see ``_resect_core_fast``; self-calibration
        and systems outside the kernel run on the reference path) or ``"numpy"`` (the NumPy
        reference path, the same algorithm vectorised across images). Both give the same result
        to rounding (tests/test_resection_fast.py).

    Returns
    -------
    :class:`ResectionResult` (``.exterior``, ``.sigma0``, ``.covariance`` (6 x 6), ``.std``,
    ``.residuals``, ``.iterations``, ``.converged``, ``.reason``).
    """
    xy, X = _check_points(xy_photo, X_world)
    if not isinstance(interior, Interior):
        raise TypeError(f"interior must be a conventions.Interior, got {type(interior).__name__}")
    res = None
    if backend == "numba" and calibrate is None and sigma_xy is None and isinstance(start, str) and start in (
            "auto", "dlt", "planar"):
        res = _resect_one_fast(xy, X, interior, system, start, max_iterations, tol_mm)
    if res is None:
        res = _resect_dispatch(backend, xy, X, None, 1, interior, system=system, start=start, calibrate=calibrate,
                               sigma_xy=sigma_xy, max_iterations=max_iterations, tol_mm=tol_mm)[0]
    if require_convergence and not res.converged:
        raise ResectionError(f"resection did not converge: {res.reason}")
    return res


def resect_robust(
    xy_photo,
    X_world,
    interior: Interior,
    *,
    threshold_mm: float,
    system: str = "phi-omega-kappa",
    confidence: float = 0.9999,
    max_trials: int = 10000,
    seed: int | None = 0,
    calibrate=None,
    max_iterations: int = 50,
    tol_mm: float = 1e-10,
) -> ResectionResult:
    """Resection with gross errors: RANSAC with Grunert's P3P, then least squares on the inliers.

    Hypotheses are drawn in vectorised batches (all P3P roots of a batch solved together) until
    the adaptive trial count for ``confidence`` is reached (Fischler & Bolles 1981; Hartley &
    Zisserman eq. 4.18). An observation is an inlier when its reprojection error is below
    ``threshold_mm`` (mm in the image; e.g. 3 sigma) and the point is in front of the camera. The
    least squares runs on the inliers, the inlier set is recomputed from its solution, and the
    least squares runs again until the set is stable (at most 5 rounds). ``result.inliers`` is the
    (N,) mask; ``result.residuals`` covers all points.
    """
    xy, X = _check_points(xy_photo, X_world)
    if not isinstance(interior, Interior):
        raise TypeError(f"interior must be a conventions.Interior, got {type(interior).__name__}")
    if not (threshold_mm > 0):
        raise ValueError(f"threshold_mm must be > 0, got {threshold_mm!r}")
    if not (0 < confidence < 1):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    _check_distortion([interior])
    _check_duplicates(X)
    _check_geometry(X)
    n = X.shape[0]
    rng = np.random.default_rng(seed)
    origin = X.mean(axis=0)
    Xl = X - origin
    xy_red = xy - np.array([interior.x0, interior.y0])
    rays = np.concatenate([xy_red, -np.full((n, 1), interior.f)], axis=1)
    best_count, best = 2, None
    trials, needed, batch = 0, max_trials, 64
    while trials < min(needed, max_trials):
        S = min(batch, max_trials - trials)
        idx = np.argsort(rng.random((S, n)), axis=1)[:, :3] if n < 64 else rng.integers(0, n, (S, 3))
        distinct = (idx[:, 0] != idx[:, 1]) & (idx[:, 0] != idx[:, 2]) & (idx[:, 1] != idx[:, 2])
        idx = idx[distinct]
        trials += S
        if idx.shape[0] == 0:
            continue
        R, Xs, valid = p3p(rays[idx], Xl[idx])
        R, Xs = R[valid], Xs[valid]
        if R.shape[0] == 0:
            continue
        pr, Zbar = _project_many(R, Xs, interior.f, Xl)
        err2 = np.sum((pr - xy_red[None]) ** 2, axis=2)
        inl = (Zbar < 0) & (err2 < threshold_mm**2)
        cnt = inl.sum(axis=1)
        h = int(np.argmax(cnt))
        if cnt[h] > best_count:
            best_count = int(cnt[h])
            best = (R[h], Xs[h])
            eps = best_count / n
            with np.errstate(divide="ignore"):
                needed = int(np.ceil(np.log(1 - confidence) / np.log(max(1 - eps**3, 1e-300)))) if eps < 1 else 0
    if best is None or best_count < 4:
        raise ResectionError(
            f"RANSAC found no pose with more than {best_count} inliers at threshold {threshold_mm} mm "
            f"after {trials} trials; raise threshold_mm or check the data"
        )
    start = Exterior.from_matrix(best[1] + origin, best[0], _lsq_system(system))
    mask = np.zeros(n, dtype=bool)
    R0, Xs0 = best
    pr, Zbar = _project_many(R0[None], Xs0[None], interior.f, Xl)
    mask = (Zbar[0] < 0) & (np.sum((pr[0] - xy_red) ** 2, axis=1) < threshold_mm**2)
    res = None
    for _ in range(5):
        if mask.sum() < 4:
            raise ResectionError(f"only {int(mask.sum())} inliers left at threshold {threshold_mm} mm")
        res = _resect_core(xy[mask], X[mask], np.zeros(int(mask.sum()), dtype=np.intp), 1, interior, system=system,
                           start=start, calibrate=calibrate, sigma_xy=None, max_iterations=max_iterations,
                           tol_mm=tol_mm)[0]
        d = (X - res.exterior.position) @ res.exterior.R
        with np.errstate(divide="ignore", invalid="ignore"):
            pred = -res.interior.f * d[:, :2] / d[:, 2:3] + np.array([res.interior.x0, res.interior.y0])
        v_all = xy - pred
        new = (d[:, 2] < 0) & (np.sum(v_all**2, axis=1) < threshold_mm**2)
        start = res.exterior
        if np.array_equal(new, mask):
            break
        mask = new
    return ResectionResult(
        exterior=res.exterior, interior=res.interior, sigma0=res.sigma0, covariance=res.covariance,
        covariance_full=res.covariance_full, std=res.std, parameter_names=res.parameter_names,
        covariance_system=res.covariance_system, residuals=v_all, iterations=res.iterations,
        converged=res.converged, reason=res.reason + f"; RANSAC {trials} trials, {int(mask.sum())}/{n} inliers",
        redundancy=res.redundancy, inliers=mask, start="p3p-ransac", warnings=res.warnings,
    )
