"""Classical closed-form coefficients of the linearised collinearity equations (independent check).

These are the textbook formulas the seed paper's matrix model replaces. They are written here
from their sources, element by element, WITHOUT the matrix model or the rotation registry (the
rotation elements are the printed trig expressions), so that agreement with
:mod:`conventions.matrix_model` is a genuine cross-check.

Two systems:

- :func:`wang_coefficients` / :func:`phi_omega_kappa`: Wang Zhizhuo, *Principles of
  Photogrammetry* (Surveying and Mapping Press, Beijing, 1980), the space-resection error
  equations, as restated in Zhang Jianqing, Pan Li, Wang Shugen, *Photogrammetry* (Wuhan
  University Press), ch. 5 ("single-image space resection"): ``R = R_phi R_omega R_kappa``
  (Y-primary) with elements a1..c3, coefficients a11..a26 in terms of the photo coordinates x, y
  (from the principal point), f, Zbar and the angles. These are exact (not the vertical-photo
  approximations ``a14 ~ -f (1 + x^2/f^2)``).
- :func:`wolf_coefficients` / :func:`omega_phi_kappa`: Wolf & Dewitt, *Elements of
  Photogrammetry* (3rd ed., 2000), Appendix D ("Development of collinearity condition
  equations", linearisation; coefficients b11..b26): orientation matrix ``M = R^T`` with
  elements m11..m33 of ``M = M_kappa M_phi M_omega``, the derivatives of r, s, q by hand-written
  derivatives of each m_ij.

Conventions as in the rest of the package: x, y photo coordinates in mm (y up), f in mm, R maps
image space to object space (PG frame), ``Xbar = R^T (X - Xs)``, ``x = x0 - f Xbar / Zbar``,
Zbar < 0 for a visible point. Outputs follow ``conventions.jacobians``: ``A`` ``(N, 2, 6)``
d(x, y)/d(Xs, Ys, Zs, angles in system order), ``B`` ``(N, 2, 3)`` d(x, y)/d(X, Y, Z).
"""

from __future__ import annotations

import numpy as np

from .camera import BehindCameraError
from ._arrays import as_float_array

__all__ = [
    "wang_rotation_elements",
    "wang_coefficients",
    "phi_omega_kappa",
    "wolf_orientation_matrix",
    "wolf_coefficients",
    "omega_phi_kappa",
]

_WANG_NAMES = ("a11", "a12", "a13", "a14", "a15", "a16", "a21", "a22", "a23", "a24", "a25", "a26")


def _inputs(f, position, angles, X_world):
    f = np.asarray(f, dtype=np.float64)
    if f.ndim != 0 or not np.isfinite(f) or f <= 0:
        raise ValueError(f"principal distance f must be a positive finite scalar (mm), got {f!r}")
    Xs = as_float_array(position, "position", (3,))
    ang = as_float_array(angles, "angles", (3,))
    X = as_float_array(X_world, "X_world", (3,))
    if Xs.shape != (3,) or ang.shape != (3,):
        raise ValueError(f"one camera expected: position (3,), angles (3,), got {Xs.shape} and {ang.shape}")
    return float(f), Xs, ang, X.reshape(-1, 3)


def _check_visible(Zbar):
    bad = ~(Zbar < 0)
    if np.any(bad):
        raise BehindCameraError(
            f"{int(bad.sum())} point(s) have Zbar >= 0 (behind the camera or on its principal plane), "
            f"first at index {int(np.flatnonzero(bad)[0])}: Zbar = {float(Zbar[bad][0])!r}"
        )


# -------------------------------------------------------------------------------------------
# Wang Zhizhuo, phi-omega-kappa


def wang_rotation_elements(angles) -> dict[str, float]:
    """a1..c3 of ``R = R_phi R_omega R_kappa`` as printed by Wang Zhizhuo (1980), radians in.

    ``R = [[a1, a2, a3], [b1, b2, b3], [c1, c2, c3]]`` (image space -> object space)::

        a1 = cos phi cos kappa - sin phi sin omega sin kappa
        a2 = -cos phi sin kappa - sin phi sin omega cos kappa
        a3 = -sin phi cos omega
        b1 = cos omega sin kappa,   b2 = cos omega cos kappa,   b3 = -sin omega
        c1 = sin phi cos kappa + cos phi sin omega sin kappa
        c2 = -sin phi sin kappa + cos phi sin omega cos kappa
        c3 = cos phi cos omega
    """
    phi, omega, kappa = (float(a) for a in np.asarray(angles, dtype=np.float64))
    sp, cp, so, co, sk, ck = np.sin(phi), np.cos(phi), np.sin(omega), np.cos(omega), np.sin(kappa), np.cos(kappa)
    return {
        "a1": cp * ck - sp * so * sk,
        "a2": -cp * sk - sp * so * ck,
        "a3": -sp * co,
        "b1": co * sk,
        "b2": co * ck,
        "b3": -so,
        "c1": sp * ck + cp * so * sk,
        "c2": -sp * sk + cp * so * ck,
        "c3": cp * co,
    }


def wang_coefficients(f, position, angles, X_world, *, x0: float = 0.0, y0: float = 0.0) -> dict[str, np.ndarray]:
    """Wang Zhizhuo's a11..a26 (``d x / d Xs`` ... ``d y / d kappa``) at each point, plus x, y.

    Parameters: f (mm), position (3,) Xs, angles (3,) (phi, omega, kappa) radians, X_world (N, 3).
    Returns a dict with ``"x", "y"`` (photo coordinates, mm, ``(N,)``), ``"Zbar"`` and the twelve
    coefficients, each ``(N,)``. With x, y measured from the principal point (Wang 1980;
    Zhang, Pan & Wang, *Photogrammetry*, eq. 5-8)::

        a11 = (a1 f + a3 x) / Zbar,  a12 = (b1 f + b3 x) / Zbar,  a13 = (c1 f + c3 x) / Zbar
        a21 = (a2 f + a3 y) / Zbar,  a22 = (b2 f + b3 y) / Zbar,  a23 = (c2 f + c3 y) / Zbar
        a14 = y sin w - [x/f (x cos k - y sin k) + f cos k] cos w
        a15 = -f sin k - x/f (x sin k + y cos k)
        a16 = y
        a24 = -x sin w - [y/f (x cos k - y sin k) - f sin k] cos w
        a25 = -f cos k - y/f (x sin k + y cos k)
        a26 = -x

    and ``d(x, y)/d(X, Y, Z) = -(a11, a12, a13; a21, a22, a23)``.
    """
    f, Xs, ang, X = _inputs(f, position, angles, X_world)
    e = wang_rotation_elements(ang)
    _, omega, kappa = ang
    d = X - Xs
    Xb = e["a1"] * d[:, 0] + e["b1"] * d[:, 1] + e["c1"] * d[:, 2]
    Yb = e["a2"] * d[:, 0] + e["b2"] * d[:, 1] + e["c2"] * d[:, 2]
    Zb = e["a3"] * d[:, 0] + e["b3"] * d[:, 1] + e["c3"] * d[:, 2]
    _check_visible(Zb)
    x = -f * Xb / Zb  # from the principal point
    y = -f * Yb / Zb
    so, co, sk, ck = np.sin(omega), np.cos(omega), np.sin(kappa), np.cos(kappa)
    out = {
        "a11": (e["a1"] * f + e["a3"] * x) / Zb,
        "a12": (e["b1"] * f + e["b3"] * x) / Zb,
        "a13": (e["c1"] * f + e["c3"] * x) / Zb,
        "a21": (e["a2"] * f + e["a3"] * y) / Zb,
        "a22": (e["b2"] * f + e["b3"] * y) / Zb,
        "a23": (e["c2"] * f + e["c3"] * y) / Zb,
        "a14": y * so - (x / f * (x * ck - y * sk) + f * ck) * co,
        "a15": -f * sk - x / f * (x * sk + y * ck),
        "a16": y.copy(),
        "a24": -x * so - (y / f * (x * ck - y * sk) - f * sk) * co,
        "a25": -f * ck - y / f * (x * sk + y * ck),
        "a26": -x,
    }
    out.update(x=x + x0, y=y + y0, Zbar=Zb)
    return out


def _assemble(c: dict[str, np.ndarray], names: tuple[str, ...], point_names: tuple[str, ...], point_sign: float):
    xy = np.stack([c["x"], c["y"]], axis=-1)
    A = np.stack([np.stack([c[n] for n in names[:6]], -1), np.stack([c[n] for n in names[6:]], -1)], axis=-2)
    B = point_sign * np.stack(
        [np.stack([c[n] for n in point_names[:3]], -1), np.stack([c[n] for n in point_names[3:]], -1)], axis=-2
    )
    return xy, A, B


def phi_omega_kappa(f, position, angles, X_world, *, x0: float = 0.0, y0: float = 0.0):
    """``(xy (N, 2), A (N, 2, 6), B (N, 2, 3))`` from Wang Zhizhuo's closed forms (phi, omega, kappa)."""
    c = wang_coefficients(f, position, angles, X_world, x0=x0, y0=y0)
    return _assemble(c, _WANG_NAMES, ("a11", "a12", "a13", "a21", "a22", "a23"), -1.0)


# -------------------------------------------------------------------------------------------
# Wolf & Dewitt, omega-phi-kappa


def wolf_orientation_matrix(angles) -> np.ndarray:
    """Wolf & Dewitt's ``M`` (object -> image, ``M = R^T``) for (omega, phi, kappa), radians::

        m11 = cos p cos k,  m12 = sin w sin p cos k + cos w sin k,  m13 = -cos w sin p cos k + sin w sin k
        m21 = -cos p sin k, m22 = -sin w sin p sin k + cos w cos k, m23 = cos w sin p sin k + sin w cos k
        m31 = sin p,        m32 = -sin w cos p,                     m33 = cos w cos p
    """
    w, p, k = (float(a) for a in np.asarray(angles, dtype=np.float64))
    sw, cw, sp, cp, sk, ck = np.sin(w), np.cos(w), np.sin(p), np.cos(p), np.sin(k), np.cos(k)
    return np.array(
        [
            [cp * ck, sw * sp * ck + cw * sk, -cw * sp * ck + sw * sk],
            [-cp * sk, -sw * sp * sk + cw * ck, cw * sp * sk + sw * ck],
            [sp, -sw * cp, cw * cp],
        ]
    )


def _wolf_dM(angles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dM/d omega, dM/d phi, dM/d kappa, each element differentiated by hand (Wolf & Dewitt, App. D)."""
    w, p, k = (float(a) for a in np.asarray(angles, dtype=np.float64))
    sw, cw, sp, cp, sk, ck = np.sin(w), np.cos(w), np.sin(p), np.cos(p), np.sin(k), np.cos(k)
    m = wolf_orientation_matrix(angles)
    # d/d omega: m_i1 constant, dm_i2 = -m_i3, dm_i3 = m_i2
    d_w = np.zeros((3, 3))
    d_w[:, 1] = -m[:, 2]
    d_w[:, 2] = m[:, 1]
    # d/d phi, element by element
    d_p = np.array(
        [
            [-sp * ck, sw * cp * ck, -cw * cp * ck],
            [sp * sk, -sw * cp * sk, cw * cp * sk],
            [cp, sw * sp, -cw * sp],
        ]
    )
    # d/d kappa: dm_1j = m_2j, dm_2j = -m_1j, dm_3j = 0
    d_k = np.zeros((3, 3))
    d_k[0] = m[1]
    d_k[1] = -m[0]
    return d_w, d_p, d_k


def wolf_coefficients(f, position, angles, X_world, *, x0: float = 0.0, y0: float = 0.0) -> dict[str, np.ndarray]:
    """Wolf & Dewitt's coefficients, as ``d x / d(omega, phi, kappa, XL, YL, ZL)`` etc.

    With ``r, s, q = M (X - XL)`` (so ``x = x0 - f r / q``), each derivative is
    ``d x / d t = (f / q^2) (r dq/dt - q dr/dt)`` and ``d y / d t = (f / q^2) (s dq/dt - q ds/dt)``
    (Wolf & Dewitt, Appendix D: b11..b16 and b21..b26, with their sign of the XL terms, i.e.
    ``d x / d XL = -b14 = (f / q^2)(q m11 - r m31)``). Returns ``"x", "y", "q"`` and the keys
    ``dx_domega, dx_dphi, dx_dkappa, dx_dXs, dx_dYs, dx_dZs`` (same for y), each ``(N,)``.
    """
    f, Xs, ang, X = _inputs(f, position, angles, X_world)
    m = wolf_orientation_matrix(ang)
    d = X - Xs
    r, s, q = (d @ m.T).T
    _check_visible(q)
    out = {"x": x0 - f * r / q, "y": y0 - f * s / q, "q": q}
    for name, dm in zip(("omega", "phi", "kappa"), _wolf_dM(ang)):
        dr, ds, dq = (d @ dm.T).T
        out[f"dx_d{name}"] = f / q**2 * (r * dq - q * dr)
        out[f"dy_d{name}"] = f / q**2 * (s * dq - q * ds)
    for j, name in enumerate(("Xs", "Ys", "Zs")):
        # d r / d XL = -m1j, d q / d XL = -m3j
        out[f"dx_d{name}"] = f / q**2 * (q * m[0, j] - r * m[2, j])
        out[f"dy_d{name}"] = f / q**2 * (q * m[1, j] - s * m[2, j])
    return out


def omega_phi_kappa(f, position, angles, X_world, *, x0: float = 0.0, y0: float = 0.0):
    """``(xy (N, 2), A (N, 2, 6), B (N, 2, 3))`` from Wolf & Dewitt's closed forms (omega, phi, kappa)."""
    c = wolf_coefficients(f, position, angles, X_world, x0=x0, y0=y0)
    cols = ("Xs", "Ys", "Zs", "omega", "phi", "kappa")
    names = tuple(f"dx_d{n}" for n in cols) + tuple(f"dy_d{n}" for n in cols)
    pts = ("dx_dXs", "dx_dYs", "dx_dZs", "dy_dXs", "dy_dYs", "dy_dZs")
    return _assemble(c, names, pts, -1.0)
