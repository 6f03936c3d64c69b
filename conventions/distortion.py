"""Lens distortion: the photogrammetric Brown model and OpenCV's, and their conversions.

Every model here plugs into :class:`conventions.camera.Interior` (``distortion=``) through two
methods on REDUCED photo coordinates (mm, x right, y up, relative to the principal point)::

    distort(xy_reduced_mm, interior)   -> distorted   (what the sensor records)
    undistort(xy_reduced_mm, interior) -> undistorted (what collinearity gives)

``Camera.project`` calls ``distort`` between collinearity and the principal-point shift.

Models and their native conventions
-----------------------------------
``OpenCVDistortion(k1, k2, p1, p2, k3)``
    OpenCV ``calib3d`` (docs "Camera Calibration and 3D Reconstruction"): normalised CV
    coordinates ``x_n = X_c / Z_c``, ``y_n = Y_c / Z_c`` (y DOWN), ``r^2 = x_n^2 + y_n^2``::

        x_d = x_n (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x_n y_n + p2 (r^2 + 2 x_n^2)
        y_d = y_n (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y_n^2) + 2 p2 x_n y_n

    With the project's photo frame, ``x_n = x / f``, ``y_n = -y / f`` (``f`` in mm).

``BrownDistortion(K1, K2, K3, P1, P2, B1, B2, K4, form=...)``
    Brown (1971) "Close-range camera calibration", Photogramm. Eng. 37(8); the parameter set
    of Fraser (1997) "Digital camera self-calibration", ISPRS J. 52, 149-159 (Australis).
    Coefficients act on reduced photo coordinates in mm, y UP (K_i in mm^-2i, P_i in mm^-1,
    B_i dimensionless)::

        d(x, y) = (x s + P1 (r^2 + 2 x^2) + 2 P2 x y,
                   y s + P2 (r^2 + 2 y^2) + 2 P1 x y),  s = K1 r^2 + K2 r^4 + K3 r^6 + K4 r^8

    ``form="correction"`` (Australis, PhotoModeler, classical self-calibration): the polynomial
    is evaluated at the MEASURED (distorted) point and ADDED to correct it::

        xy_undistorted = xy_d + d(xy_d) + (B1 x_d + B2 y_d, 0)

    ``form="forward"`` (Metashape's model, rewritten in mm, y up): the polynomial is evaluated at
    the ideal point, then the affinity applied::

        xy_distorted = A (xy_u + d(xy_u)),  A = [[1 + B1, B2], [0, 1]]

Exact conversions (``f`` = principal distance in mm, ``f_px`` = f / pixel size)
------------------------------------------------------------------------------
OpenCV <-> Brown forward (substitute ``x_n = x/f``, ``y_n = -y/f`` in OpenCV's formula)::

    K_i = k_i / f^(2i),   P1 = p2 / f,   P2 = -p1 / f          (B1 = B2 = K4 = 0)

Metashape (Agisoft Metashape User Manual, Appendix "Camera models": normalised CV coordinates,
y down, ``u = w/2 + cx + x'(f + B1) + y' B2``, ``v = h/2 + cy + y' f``) <-> Brown forward::

    K_i = K_i^MS / f^(2i),  P1 = P1^MS / f,  P2 = -P2^MS / f,  B1 = B1^MS / f_px,  B2 = -B2^MS / f_px

so Metashape's P1/P2 are SWAPPED relative to OpenCV (``p1 = P2^MS``, ``p2 = P1^MS``;
nerfstudio#3714 shipped them unswapped). Metashape ``K4`` (r^8) and the affinity ``B1, B2``
have no OpenCV / COLMAP / GTSAM coefficient: converting them raises, never drops them.

The correction form and the forward form are not the same function family (one is the other's
inverse only to first order, ``K_corr ~ -K_fwd``), so between them there is only
:func:`fit`: an explicit linear least-squares fit over a grid spanning the whole image, corners
included, that reports its residual in pixels.

Undistortion of a forward model (and distortion of a correction model) is an inversion, solved
by Newton's method with the analytic 2 x 2 Jacobian to :data:`INVERSION_TOL_MM`; points where it
does not converge (beyond the fold of the polynomial) raise ``ValueError`` naming them. OpenCV's
``undistortPoints`` instead stops after 5 fixed-point iterations by default.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Real
from typing import Any

import numpy as np

from ._arrays import finite_real
from ._arrays import as_float_array

__all__ = [
    "OpenCVDistortion",
    "BrownDistortion",
    "FitResult",
    "fit",
    "image_grid_reduced_mm",
    "distortion_from_dict",
    "INVERSION_TOL_MM",
    "INVERSION_MAX_ITER",
    "NotRepresentableError",
]

#: Newton stopping tolerance of the iterative inversions, mm (|step| in x and y). 1e-11 mm is
#: 2e-9 px at a 5 um pitch, four orders below the 1e-6 px agreement the adapters are held to,
#: and ~1000 ulp of a 20 mm coordinate, so it is reachable in float64.
INVERSION_TOL_MM = 1e-11
#: Newton iterations allowed before a point is declared not invertible.
INVERSION_MAX_ITER = 50


class NotRepresentableError(ValueError):
    """A distortion coefficient has no equivalent in the target model or library."""


def _coef(value, name: str) -> float:
    return finite_real(value, f"distortion coefficient {name}")


# --------------------------------------------------------------------------------------------
# kernels on reduced photo coordinates, mm, y up


def _brown_poly(xy: np.ndarray, K: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Brown polynomial displacement and its Jacobian.

    xy : (..., 2) mm, y up. K : (4,) radial K1..K4 (mm^-2i). P : (2,) decentring P1, P2 (mm^-1).
    Returns d (..., 2) mm and J = dd/dxy (..., 2, 2).
    """
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    s = r2 * (K[0] + r2 * (K[1] + r2 * (K[2] + r2 * K[3])))
    ds = K[0] + r2 * (2 * K[1] + r2 * (3 * K[2] + r2 * 4 * K[3]))  # ds / d(r^2)
    P1, P2 = P[0], P[1]
    d = np.stack(
        [x * s + P1 * (r2 + 2 * x * x) + 2 * P2 * x * y, y * s + P2 * (r2 + 2 * y * y) + 2 * P1 * x * y],
        axis=-1,
    )
    cross = 2 * x * y * ds
    J = np.empty(xy.shape[:-1] + (2, 2))
    J[..., 0, 0] = s + 2 * x * x * ds + 6 * P1 * x + 2 * P2 * y
    J[..., 0, 1] = cross + 2 * P1 * y + 2 * P2 * x
    J[..., 1, 0] = cross + 2 * P2 * x + 2 * P1 * y
    J[..., 1, 1] = s + 2 * y * y * ds + 6 * P2 * y + 2 * P1 * x
    return d, J


def _brown_design(xy: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """Columns d(displacement)/d(coefficient) for the Brown coefficients ``names``: (..., 2, n)."""
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    cols = []
    for n in names:
        if n[0] == "K":
            p = r2 ** int(n[1])
            cols.append(np.stack([x * p, y * p], -1))
        elif n == "P1":
            cols.append(np.stack([r2 + 2 * x * x, 2 * x * y], -1))
        elif n == "P2":
            cols.append(np.stack([2 * x * y, r2 + 2 * y * y], -1))
        elif n == "B1":
            cols.append(np.stack([x, np.zeros_like(x)], -1))
        elif n == "B2":
            cols.append(np.stack([y, np.zeros_like(y)], -1))
        else:  # pragma: no cover - names are checked by the callers
            raise ValueError(f"unknown Brown coefficient {n!r}")
    return np.stack(cols, -1)


def _newton_invert(fun, target: np.ndarray, start: np.ndarray, tol: float, max_iter: int, what: str) -> np.ndarray:
    """Solve ``fun(x)[0] = target`` for x by Newton's method; ``fun`` returns (value, Jacobian).

    Stops when every |step| < tol (mm); raises ``ValueError`` naming the points that do not
    converge in ``max_iter`` iterations or whose Jacobian is singular (the fold of the model).
    """
    if not (isinstance(tol, (Real, np.floating)) and tol > 0):
        raise ValueError(f"tol must be a positive number of mm, got {tol!r}")
    x = np.array(start, dtype=np.float64, copy=True)
    for _ in range(max_iter):
        val, J = fun(x)
        det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
        if np.any(~(np.abs(det) > 1e-12)):
            bad = np.argwhere(~(np.abs(det) > 1e-12))[0]
            raise ValueError(
                f"{what}: the distortion model folds over (singular Jacobian) at point index "
                f"{tuple(int(i) for i in bad)}, xy = {target[tuple(bad)].tolist()} mm; "
                "the point lies outside the region where the model is invertible"
            )
        r = target - val
        step = np.stack(
            [(J[..., 1, 1] * r[..., 0] - J[..., 0, 1] * r[..., 1]) / det,
             (J[..., 0, 0] * r[..., 1] - J[..., 1, 0] * r[..., 0]) / det],
            axis=-1,
        )
        x = x + step
        if np.all(np.abs(step) < tol):
            # a solution where the model is orientation-reversing lies beyond its fold (the far
            # branch of the polynomial, e.g. the opposite side of the image): refuse it
            # (both eigenvalues of the 2 x 2 Jacobian with positive real part: det > 0 and trace > 0)
            J = fun(x)[1]
            det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
            ok = (det > 0) & (J[..., 0, 0] + J[..., 1, 1] > 0)
            if np.any(~ok):
                bad = np.argwhere(~ok)[0]
                raise ValueError(
                    f"{what}: point index {tuple(int(i) for i in bad)}, xy = {target[tuple(bad)].tolist()} mm, "
                    "lies beyond the fold of the distortion model (no solution on the image's branch)"
                )
            return x
    bad = np.argwhere(np.any(~(np.abs(step) < tol), axis=-1))
    raise ValueError(
        f"{what}: Newton did not converge to {tol:g} mm in {max_iter} iterations for "
        f"{len(bad)} point(s), first at index {tuple(int(i) for i in bad[0])} "
        f"(xy = {target[tuple(bad[0])].tolist()} mm); the model is not invertible there"
    )


# --------------------------------------------------------------------------------------------
# models


@dataclass(frozen=True)
class BrownDistortion:
    """Photogrammetric Brown distortion on reduced photo coordinates (mm, y up).

    Parameters
    ----------
    K1, K2, K3, K4 : radial coefficients, mm^-2, mm^-4, mm^-6, mm^-8 (K4: Metashape's r^8).
    P1, P2 : decentring coefficients, mm^-1 (Brown 1971 / Fraser 1997 placement, y up).
    B1, B2 : affinity and non-orthogonality, dimensionless, acting on x only.
    form : ``"forward"`` (ideal -> distorted, Metashape) or ``"correction"`` (distorted ->
        ideal, Australis-style self-calibration). REQUIRED: the two are different models.
    """

    K1: float = 0.0
    K2: float = 0.0
    K3: float = 0.0
    P1: float = 0.0
    P2: float = 0.0
    B1: float = 0.0
    B2: float = 0.0
    K4: float = 0.0
    form: str = field(default="", kw_only=True)

    COEFFICIENTS = ("K1", "K2", "K3", "P1", "P2", "B1", "B2", "K4")

    def __post_init__(self) -> None:
        for n in self.COEFFICIENTS:
            object.__setattr__(self, n, _coef(getattr(self, n), n))
        if self.form not in ("forward", "correction"):
            raise ValueError(
                f"BrownDistortion form must be stated: 'forward' (ideal -> distorted, Metashape) or "
                f"'correction' (distorted -> ideal, Australis), got {self.form!r}"
            )

    @property
    def _K(self) -> np.ndarray:
        return np.array([self.K1, self.K2, self.K3, self.K4])

    @property
    def _P(self) -> np.ndarray:
        return np.array([self.P1, self.P2])

    def _forward_map(self, xy):
        """Forward form: ideal -> distorted, with its Jacobian."""
        d, J = _brown_poly(xy, self._K, self._P)
        xd = xy + d
        Jd = J + np.eye(2)
        out = np.stack([(1 + self.B1) * xd[..., 0] + self.B2 * xd[..., 1], xd[..., 1]], -1)
        A = np.array([[1 + self.B1, self.B2], [0.0, 1.0]])
        return out, A @ Jd

    def _correction_map(self, xy):
        """Correction form: distorted -> ideal, with its Jacobian."""
        d, J = _brown_poly(xy, self._K, self._P)
        out = xy + d + np.stack([self.B1 * xy[..., 0] + self.B2 * xy[..., 1], np.zeros(xy.shape[:-1])], -1)
        A = np.array([[1 + self.B1, self.B2], [0.0, 1.0]])
        return out, J + A

    def distort(self, xy_reduced_mm, interior=None, *, tol: float = INVERSION_TOL_MM, max_iter: int = INVERSION_MAX_ITER) -> np.ndarray:
        """Ideal reduced photo coordinates (..., 2) mm -> distorted (iterative for ``correction``)."""
        xy = as_float_array(xy_reduced_mm, "xy_reduced_mm", (2,))
        if self.form == "forward":
            return self._forward_map(xy)[0]
        return _newton_invert(self._correction_map, xy, xy, tol, max_iter, "distort (Brown correction form)")

    def undistort(self, xy_reduced_mm, interior=None, *, tol: float = INVERSION_TOL_MM, max_iter: int = INVERSION_MAX_ITER) -> np.ndarray:
        """Distorted reduced photo coordinates (..., 2) mm -> ideal (iterative for ``forward``)."""
        xy = as_float_array(xy_reduced_mm, "xy_reduced_mm", (2,))
        if self.form == "correction":
            return self._correction_map(xy)[0]
        return _newton_invert(self._forward_map, xy, xy, tol, max_iter, "undistort (Brown forward form)")

    def is_zero(self) -> bool:
        return all(getattr(self, n) == 0.0 for n in self.COEFFICIENTS)

    # -- exact conversions ------------------------------------------------------------------

    def to_opencv(self, interior) -> "OpenCVDistortion":
        """Exact OpenCV coefficients: ``k_i = K_i f^2i``, ``p1 = -P2 f``, ``p2 = P1 f``.

        Raises :class:`NotRepresentableError` for the correction form (use :func:`fit`) and for
        non-zero K4, B1 or B2, which OpenCV's five coefficients cannot hold.
        """
        if self.form != "forward":
            raise NotRepresentableError(
                "a Brown CORRECTION-form model has no exact OpenCV equivalent (OpenCV's model is "
                "forward); use conventions.distortion.fit(model, interior, 'opencv'), which reports its residual in px"
            )
        for n in ("K4", "B1", "B2"):
            if getattr(self, n) != 0.0:
                raise NotRepresentableError(
                    f"Brown coefficient {n} = {getattr(self, n)!r} has no OpenCV equivalent "
                    "(OpenCV holds k1, k2, p1, p2, k3 only); refusing to drop it"
                )
        f = _interior_f(interior)
        return OpenCVDistortion(
            k1=self.K1 * f**2, k2=self.K2 * f**4, p1=-self.P2 * f, p2=self.P1 * f, k3=self.K3 * f**6
        )

    @classmethod
    def from_metashape(cls, *, interior, K1=0.0, K2=0.0, K3=0.0, K4=0.0, P1=0.0, P2=0.0, B1=0.0, B2=0.0) -> "BrownDistortion":
        """The forward Brown model equal to Metashape's calibration (normalised, y down, B in px).

        ``interior`` supplies ``f`` (mm) and ``f_px``. Metashape's P1/P2 placement is swapped with
        respect to OpenCV's; see the module docstring for the formulas.
        """
        f, fp = _interior_f(interior), interior.f_px
        vals = {n: _coef(v, f"Metashape {n}") for n, v in dict(K1=K1, K2=K2, K3=K3, K4=K4, P1=P1, P2=P2, B1=B1, B2=B2).items()}
        return cls(
            K1=vals["K1"] / f**2, K2=vals["K2"] / f**4, K3=vals["K3"] / f**6, K4=vals["K4"] / f**8,
            P1=vals["P1"] / f, P2=-vals["P2"] / f, B1=vals["B1"] / fp, B2=-vals["B2"] / fp, form="forward",
        )

    def to_metashape(self, interior) -> dict[str, float]:
        """Metashape's K1..K4, P1, P2, B1, B2 (B in px) of a forward model (exact inverse of from_metashape)."""
        if self.form != "forward":
            raise NotRepresentableError("Metashape's model is forward; a correction-form model needs fit() first")
        f, fp = _interior_f(interior), interior.f_px
        return dict(
            K1=self.K1 * f**2, K2=self.K2 * f**4, K3=self.K3 * f**6, K4=self.K4 * f**8,
            P1=self.P1 * f, P2=-self.P2 * f, B1=self.B1 * fp, B2=-self.B2 * fp,
        )

    def to_dict(self) -> dict[str, Any]:
        return {"model": "brown", "form": self.form, "units": "mm, y up (K_i mm^-2i, P_i mm^-1, B_i 1)",
                **{n: getattr(self, n) for n in self.COEFFICIENTS}}


@dataclass(frozen=True)
class OpenCVDistortion:
    """OpenCV's distortion ``(k1, k2, p1, p2, k3)`` on normalised CV coordinates (y down).

    Needs the interior's principal distance ``f`` (mm) at call time: ``x_n = x / f``,
    ``y_n = -y / f`` for reduced photo coordinates ``(x, y)`` in mm, y up. OpenCV's rational
    (k4..k6), thin-prism (s1..s4) and tilt (tau) terms are not modelled: :meth:`from_array`
    raises when they are non-zero.
    """

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    COEFFICIENTS = ("k1", "k2", "p1", "p2", "k3")
    _EXTRA = ("k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y")

    def __post_init__(self) -> None:
        for n in self.COEFFICIENTS:
            object.__setattr__(self, n, _coef(getattr(self, n), n))

    @classmethod
    def from_array(cls, dist) -> "OpenCVDistortion":
        """From OpenCV's ``distCoeffs`` (4, 5, 8, 12 or 14 values, OpenCV order).

        Raises :class:`NotRepresentableError` naming any non-zero coefficient beyond k3.
        """
        d = np.asarray(dist, dtype=np.float64).ravel()
        if d.size not in (0, 4, 5, 8, 12, 14):
            raise ValueError(f"OpenCV distCoeffs must have 4, 5, 8, 12 or 14 values, got {d.size}")
        if not np.all(np.isfinite(d)):
            raise ValueError(f"OpenCV distCoeffs contain a non-finite value: {d.tolist()}")
        for i in range(5, d.size):
            if d[i] != 0.0:
                raise NotRepresentableError(
                    f"OpenCV coefficient {cls._EXTRA[i - 5]} = {float(d[i])!r} is not supported "
                    "(only k1, k2, p1, p2, k3); refusing to drop it"
                )
        full = np.zeros(5)
        full[: min(5, d.size)] = d[:5]
        return cls(*full.tolist())

    @classmethod
    def from_pix4d(cls, R1=0.0, R2=0.0, R3=0.0, T1=0.0, T2=0.0) -> "OpenCVDistortion":
        """Pix4D's R1, R2, R3, T1, T2 are OpenCV's k1, k2, k3, p1, p2.

        Source: Pix4D support article 202559089 (perspective lens model) and Pix4D's own OPF -> COLMAP
        converter (Pix4D/pyopf ``opf_tools/opf2colmap/converter.py``), which copies radial (k1, k2, k3)
        and tangential (p1, p2) into COLMAP FULL_OPENCV unchanged.
        """
        return cls(k1=R1, k2=R2, p1=T1, p2=T2, k3=R3)

    def array(self) -> np.ndarray:
        """``(k1, k2, p1, p2, k3)`` in OpenCV order, shape (5,)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    def is_zero(self) -> bool:
        return not np.any(self.array())

    def to_brown(self, interior) -> BrownDistortion:
        """The exactly equal forward Brown model in mm, y up (see module docstring)."""
        f = _interior_f(interior)
        return BrownDistortion(K1=self.k1 / f**2, K2=self.k2 / f**4, K3=self.k3 / f**6,
                               P1=self.p2 / f, P2=-self.p1 / f, form="forward")

    def distort(self, xy_reduced_mm, interior, **kw) -> np.ndarray:
        """Ideal reduced photo coordinates (..., 2) mm, y up -> distorted, through OpenCV's formula."""
        xy = as_float_array(xy_reduced_mm, "xy_reduced_mm", (2,))
        f = _interior_f(interior)
        # straight from the OpenCV formula in normalised CV coordinates (y down)
        xn, yn = xy[..., 0] / f, -xy[..., 1] / f
        r2 = xn * xn + yn * yn
        radial = 1 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = xn * radial + 2 * self.p1 * xn * yn + self.p2 * (r2 + 2 * xn * xn)
        yd = yn * radial + self.p1 * (r2 + 2 * yn * yn) + 2 * self.p2 * xn * yn
        return np.stack([xd * f, -yd * f], axis=-1)

    def undistort(self, xy_reduced_mm, interior, *, tol: float = INVERSION_TOL_MM, max_iter: int = INVERSION_MAX_ITER) -> np.ndarray:
        """Distorted reduced photo coordinates -> ideal, Newton to ``tol`` mm (not OpenCV's 5 steps)."""
        return self.to_brown(interior).undistort(xy_reduced_mm, tol=tol, max_iter=max_iter)

    def to_dict(self) -> dict[str, Any]:
        return {"model": "opencv", "units": "normalised CV coordinates (x/z, y/z, y down)",
                **{n: getattr(self, n) for n in self.COEFFICIENTS}}


def _interior_f(interior) -> float:
    f = getattr(interior, "f", None)
    if f is None:
        raise TypeError(f"this distortion model needs the Interior (for f in mm), got {interior!r}")
    return float(f)


def distortion_from_dict(d: dict | None):
    """Inverse of ``model.to_dict()``; ``None`` -> ``None``. Unknown keys or models raise."""
    if d is None:
        return None
    if not isinstance(d, dict) or "model" not in d:
        raise ValueError(f"distortion must be an object with a 'model' key, got {d!r}")
    model = d["model"]
    kinds = {"opencv": OpenCVDistortion, "brown": BrownDistortion}
    if model not in kinds:
        raise ValueError(f"unknown distortion model {model!r}; known: {sorted(kinds)}")
    cls = kinds[model]
    allowed = set(cls.COEFFICIENTS) | {"model", "units"} | ({"form"} if cls is BrownDistortion else set())
    extra = sorted(set(d) - allowed)
    if extra:
        raise ValueError(f"unknown {model} distortion coefficient(s) {extra}; known: {list(cls.COEFFICIENTS)}")
    kwargs = {k: v for k, v in d.items() if k in cls.COEFFICIENTS or k == "form"}
    return cls(**kwargs)


# --------------------------------------------------------------------------------------------
# least-squares fit between model families


@dataclass(frozen=True)
class FitResult:
    """A least-squares distortion fit over the image.

    model : the fitted model. rms_px, max_px : residual over the grid, pixels (in distorted
    pixels for a forward target, in corrected pixels for a correction target). n_points : grid size.
    coefficients : the names that were fitted (the others are zero).
    """

    model: Any
    rms_px: float
    max_px: float
    n_points: int
    coefficients: tuple[str, ...]


def image_grid_reduced_mm(interior, n: int = 41) -> np.ndarray:
    """An ``n x n`` grid spanning the whole image, edges and corners included: (n*n, 2) reduced mm.

    The grid runs over the image's outer pixel edges (corner origin 0 .. W, 0 .. H), so the
    four image corners are in it.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"grid size n must be an integer >= 2, got {n!r}")
    ps, w, h = interior._require_pixels()
    u, v = np.meshgrid(np.linspace(0.0, w, n), np.linspace(0.0, h, n))
    xy = interior.pixel_to_photo(np.stack([u.ravel(), v.ravel()], -1), "colmap")
    return xy - np.array([interior.x0, interior.y0])


_TARGETS = {
    "opencv": ("k1", "k2", "p1", "p2", "k3"),
    "brown-forward": ("K1", "K2", "K3", "P1", "P2"),
    "brown-correction": ("K1", "K2", "K3", "P1", "P2", "B1", "B2"),
}
_CV_TO_BROWN = {"k1": "K1", "k2": "K2", "k3": "K3", "p1": "P2", "p2": "P1"}


def fit(source, interior, target: str, *, coefficients=None, grid: int = 41) -> FitResult:
    """Least-squares fit of a ``target`` model to ``source`` over the whole image.

    target : ``"opencv"`` or ``"brown-forward"`` (forward models: fitted so that
        ``distort_target(ideal) = distorted``) or ``"brown-correction"`` (fitted so that
        ``undistort_target(distorted) = ideal``).
    coefficients : subset of the target's coefficient names to fit (default all of
        ``_TARGETS[target]``), e.g. ``("k1", "k2", "p1", "p2")`` for COLMAP OPENCV / GTSAM Cal3DS2.
    grid : points per image side (:func:`image_grid_reduced_mm`), corners included.

    The pairs (distorted, ideal) come from ``source``: the grid is taken as DISTORTED image
    points (it covers the sensor) and ``source.undistort`` gives the ideal ones. Both target
    families are linear in their coefficients given those pairs, so the fit is one linear
    least-squares solve (columns scaled for conditioning); the residual is reported in pixels.
    """
    if target not in _TARGETS:
        raise ValueError(f"unknown fit target {target!r}; use one of {sorted(_TARGETS)}")
    names = tuple(_TARGETS[target] if coefficients is None else coefficients)
    bad = [n for n in names if n not in _TARGETS[target]]
    if bad or not names:
        raise ValueError(f"coefficients {bad or names} are not fittable for target {target!r}; choose from {_TARGETS[target]}")
    xy_d = image_grid_reduced_mm(interior, grid)
    xy_u = source.undistort(xy_d, interior)
    if target == "brown-correction":
        A = _brown_design(xy_d, names)  # xy_u - xy_d = sum_c coef_c * col_c(xy_d)
        b = xy_u - xy_d
    else:
        A = _brown_design(xy_u, tuple(_CV_TO_BROWN[n] for n in names) if target == "opencv" else names)  # xy_d - xy_u = sum_c coef_c * col_c(xy_u)
        b = xy_d - xy_u
    A2 = A.reshape(-1, len(names))
    scale = np.linalg.norm(A2, axis=0)
    scale[scale == 0] = 1.0
    sol, *_ = np.linalg.lstsq(A2 / scale, b.reshape(-1), rcond=None)
    brown_names = tuple(_CV_TO_BROWN[n] for n in names) if target == "opencv" else names
    coef = dict(zip(brown_names, (sol / scale).tolist()))
    if target == "brown-correction":
        model = BrownDistortion(**coef, form="correction")
        resid = model.undistort(xy_d) - xy_u
    else:
        brown = BrownDistortion(**coef, form="forward")
        model = brown.to_opencv(interior) if target == "opencv" else brown
        resid = model.distort(xy_u, interior) - xy_d
    err_px = np.linalg.norm(resid, axis=-1) / interior.pixel_size
    return FitResult(model, float(np.sqrt(np.mean(err_px**2))), float(err_px.max()), len(xy_d), names)
