"""Rotation systems as a registry of data.

Every system describes the same thing: ``R``, the rotation from image space to object space in
the photogrammetric (PG) frame (camera x right, y up, z backward; the camera looks along -z),
so that ``X - Xs = lambda * R @ [x - x0, y - y0, -f]``. A nadir camera of an aerial block
(looking straight down, image x along world X) is ``R = I``.

Each entry of the registry carries, batched over leading dimensions:

- ``params``: parameter names in storage order;
- ``matrix(p)``: ``(..., n) -> (..., 3, 3)``;
- ``from_matrix(R)``: ``(..., 3, 3) -> (..., n)`` (robust: atan2, Shepperd);
- ``d_matrix(p)``: ``(..., n) -> (..., n, 3, 3)``, ``d_matrix(p)[..., i, :, :] = dR/dp_i``;
- ``singularities``: where the parametrisation breaks down, in words.

Adding a system is adding an entry with :func:`register`; the property tests run over every
entry of :func:`names` automatically.

Sources: phi-omega-kappa after Wang Zhizhuo, *Principles of Photogrammetry* (1980), the seed
paper's printed ``R^T``; omega-phi-kappa after Wolf & Dewitt, *Elements of Photogrammetry*, and
the Pix4D/OPF specification (``R = Rx(omega) Ry(phi) Rz(kappa)``); quaternion extraction after
Shepperd (1978), "Quaternion from rotation matrix", J. Guidance and Control 1(3); the Cayley
(Rodrigues-Gibbs) a, b, c after the Chinese textbooks (Wang Zhizhuo; Zhang Zuxun & Zhang Jianqing,
*Digital Photogrammetry*), ``R = (I + S)(I - S)^-1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ._arrays import as_float_array

__all__ = [
    "RotationSystem",
    "GimbalLockError",
    "register",
    "get",
    "names",
    "matrix",
    "from_matrix",
    "d_matrix",
    "convert",
    "check_rotation_matrix",
    "quaternion_wxyz_from_xyzw",
    "quaternion_xyzw_from_wxyz",
    "skew",
    "rx",
    "ry",
    "rz",
    "GIMBAL_LOCK_TOL",
]

#: |cos| of the middle Euler angle below which ``from_matrix`` reports gimbal lock.
GIMBAL_LOCK_TOL = 1e-10
#: Largest deviation from orthonormality accepted by :func:`check_rotation_matrix`.
ORTHONORMAL_TOL = 1e-9


class GimbalLockError(ValueError):
    """The Euler angles of a matrix are not unique (the middle angle is at +-90 degrees)."""


# --------------------------------------------------------------------------------------------
# validation helpers


def check_rotation_matrix(R, name: str = "R", tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """Return ``R`` as float64 ``(..., 3, 3)`` after checking it is a proper rotation.

    Raises ``ValueError`` naming the worst deviation from ``R^T R = I`` or a determinant of -1
    (a reflection, e.g. an axis flip left in by mistake).
    """
    given = getattr(R, "dtype", None)
    R = as_float_array(R, name, (3, 3))
    dev = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    if np.any(dev > tol):
        i = np.unravel_index(np.argmax(dev), dev.shape) if dev.ndim else ()
        low = given is not None and np.issubdtype(given, np.floating) and np.finfo(given).eps > np.finfo(np.float64).eps
        raise ValueError(
            f"{name} is not orthonormal: max |R^T R - I| = {float(np.max(dev)):.3e} > {tol:g}"
            + (f" at index {tuple(int(k) for k in i)}" if dev.ndim else "")
            + (f"; it was given as {given}, whose rounding alone (eps {np.finfo(given).eps:.1e}) exceeds the "
               "tolerance: compute or re-orthonormalise the rotation in float64" if low else "")
        )
    det = np.linalg.det(R)
    if np.any(det < 0):
        raise ValueError(f"{name} has determinant {float(np.min(det)):.6f}: a reflection, not a rotation")
    return R


# --------------------------------------------------------------------------------------------
# elementary rotations (right-handed, active)


def skew(v) -> np.ndarray:
    """``[v]x`` with ``[v]x @ w = v x w``; ``(..., 3) -> (..., 3, 3)``."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def _axis_basis() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``E, Cc, Ss`` (3, 3, 3): the active rotation about axis ``a`` is ``E[a] + cos t Cc[a] + sin t Ss[a]``."""
    E, Cc, Ss = np.zeros((3, 3, 3)), np.zeros((3, 3, 3)), np.zeros((3, 3, 3))
    for axis, (i, j) in enumerate([(1, 2), (2, 0), (0, 1)]):
        E[axis, axis, axis] = 1.0
        Cc[axis, i, i] = Cc[axis, j, j] = 1.0
        Ss[axis, i, j], Ss[axis, j, i] = -1.0, 1.0
    return E, Cc, Ss


_E, _COS, _SIN = _axis_basis()


def _elementary(angle, axis: int, derivative: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Active rotation about ``axis`` and (when ``derivative``) its derivative with respect to the angle.

    ``R = E + cos t C + sin t S`` and ``dR/dt = -sin t C + cos t S`` with constant 0 / +-1
    matrices: every entry is exactly ``1``, ``+-cos t``, ``+-sin t`` or zero, as written out.
    """
    a = np.asarray(angle, dtype=np.float64)[..., None, None]
    c, s = np.cos(a), np.sin(a)
    R = _E[axis] + c * _COS[axis] + s * _SIN[axis]
    return R, (c * _SIN[axis] - s * _COS[axis]) if derivative else None


def rx(a) -> np.ndarray:
    """Right-handed active rotation about x."""
    return _elementary(a, 0, False)[0]


def ry(a) -> np.ndarray:
    """Right-handed active rotation about y."""
    return _elementary(a, 1, False)[0]


def rz(a) -> np.ndarray:
    """Right-handed active rotation about z."""
    return _elementary(a, 2, False)[0]


# --------------------------------------------------------------------------------------------
# the registry


@dataclass(frozen=True)
class RotationSystem:
    """One rotation parametrisation of ``R`` (image space -> object space, PG frame).

    Attributes
    ----------
    name : registry key, e.g. ``"phi-omega-kappa"``.
    params : parameter names in storage order.
    matrix : ``(..., n) -> (..., 3, 3)``.
    from_matrix : ``(..., 3, 3) -> (..., n)``; keyword ``gimbal_lock`` for Euler systems.
    d_matrix : ``(..., n) -> (..., n, 3, 3)``, entry ``i`` is ``dR / dp_i``.
    singularities : where the parametrisation is singular, in words.
    description : convention and source, in words.
    """

    name: str
    params: tuple[str, ...]
    _matrix: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    _from_matrix: Callable[..., np.ndarray] = field(repr=False)
    _d_matrix: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    singularities: str = ""
    description: str = ""

    @property
    def n_params(self) -> int:
        return len(self.params)

    def matrix(self, p) -> np.ndarray:
        """``R`` from parameters ``p`` of shape ``(..., n)``."""
        return self._matrix(as_float_array(p, f"{self.name} parameters", (self.n_params,)))

    def d_matrix(self, p) -> np.ndarray:
        """``dR/dp`` of shape ``(..., n, 3, 3)``."""
        return self._d_matrix(as_float_array(p, f"{self.name} parameters", (self.n_params,)))

    def from_matrix(self, R, **kwargs) -> np.ndarray:
        """Parameters ``(..., n)`` from a proper rotation ``R`` of shape ``(..., 3, 3)``."""
        return self._from_matrix(check_rotation_matrix(R), **kwargs)


_REGISTRY: dict[str, RotationSystem] = {}


def register(system: RotationSystem) -> RotationSystem:
    """Add ``system`` to the registry (its name must be new)."""
    if system.name in _REGISTRY:
        raise ValueError(f"rotation system {system.name!r} is already registered")
    _REGISTRY[system.name] = system
    return system


def get(name: str) -> RotationSystem:
    """The registered system called ``name``; ``ValueError`` listing the known names otherwise."""
    if isinstance(name, RotationSystem):
        return name
    if not isinstance(name, str):
        raise TypeError(f"rotation system must be a name (str), got {type(name).__name__}")
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown rotation system {name!r}; known systems: {', '.join(names())}"
        ) from None


def names() -> list[str]:
    """Names of the registered rotation systems, in registration order."""
    return list(_REGISTRY)


def matrix(system: str, p) -> np.ndarray:
    """``R`` (image -> object, PG frame) from parameters of ``system``."""
    return get(system).matrix(p)


def d_matrix(system: str, p) -> np.ndarray:
    """``dR/dp`` of ``system`` at ``p``: ``(..., n, 3, 3)``."""
    return get(system).d_matrix(p)


def from_matrix(system: str, R, **kwargs) -> np.ndarray:
    """Parameters of ``system`` for the rotation ``R``."""
    return get(system).from_matrix(R, **kwargs)


def convert(p, source: str, target: str, **kwargs) -> np.ndarray:
    """Re-express rotation parameters ``p`` of system ``source`` in system ``target``."""
    return get(target).from_matrix(get(source).matrix(p), **kwargs)


# --------------------------------------------------------------------------------------------
# Euler systems


def _check_gimbal_mode(mode: str) -> None:
    if mode not in ("raise", "kappa-zero"):
        raise ValueError(f"gimbal_lock must be 'raise' or 'kappa-zero', got {mode!r}")


def _euler_factors(p, axes, signs: np.ndarray, derivative: bool):
    """The three elementary rotations ``R_k = R_axes[k](signs[k] p_k)`` at once, ``(..., 3, 3, 3)``
    (``axes``: the basis matrices of the three axes, :func:`_basis_of`),
    and their derivatives with respect to ``p_k`` (the sign's chain rule included) when asked:
    the same entries as three :func:`_elementary` calls, in one evaluation of cos and sin."""
    E, Cc, Ss = axes
    a = (np.asarray(p, dtype=np.float64) * signs)[..., None, None]
    c, s = np.cos(a), np.sin(a)
    R = E + c * Cc + s * Ss
    if not derivative:
        return R, None
    return R, (c * Ss - s * Cc) * signs[:, None, None]


def _basis_of(axes: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return _E[axes], _COS[axes], _SIN[axes]


_POK_AXES, _POK_SIGNS = _basis_of([1, 0, 2]), np.array([-1.0, 1.0, 1.0])  # R_phi = Ry(-phi), as printed by Wang Zhizhuo
_OPK_AXES, _OPK_SIGNS = _basis_of([0, 1, 2]), np.array([1.0, 1.0, 1.0])


def _euler_matrix(p, axes, signs):
    R, _ = _euler_factors(p, axes, signs, False)
    return R[..., 0, :, :] @ R[..., 1, :, :] @ R[..., 2, :, :]


def _euler_d_matrix(p, axes, signs):
    R, D = _euler_factors(p, axes, signs, True)
    R0, R1, R2 = R[..., 0, :, :], R[..., 1, :, :], R[..., 2, :, :]
    return np.stack([D[..., 0, :, :] @ R1 @ R2, R0 @ D[..., 1, :, :] @ R2, R0 @ R1 @ D[..., 2, :, :]], axis=-3)


def _pok_matrix(p):
    return _euler_matrix(p, _POK_AXES, _POK_SIGNS)


def _pok_d_matrix(p):
    return _euler_d_matrix(p, _POK_AXES, _POK_SIGNS)


def _pok_from_matrix(R, gimbal_lock: str = "raise"):
    _check_gimbal_mode(gimbal_lock)
    # R[:, 2] = Ry(-phi) Rx(omega) e3 = [-sin(phi) cos(omega), -sin(omega), cos(phi) cos(omega)]
    cos_omega = np.hypot(R[..., 0, 2], R[..., 2, 2])
    locked = cos_omega < GIMBAL_LOCK_TOL
    if np.any(locked) and gimbal_lock == "raise":
        raise GimbalLockError(
            "phi-omega-kappa angles are not unique: omega = +-90 deg (gimbal lock; |cos omega| = "
            f"{float(np.min(cos_omega)):.1e}); pass gimbal_lock='kappa-zero' or use omega-phi-kappa"
        )
    phi = np.arctan2(-R[..., 0, 2], R[..., 2, 2])
    # at the lock, kappa = 0 and phi takes the whole rotation about the common axis:
    # R[:, 0] = Ry(-phi) e1 = [cos phi, 0, sin phi]
    phi = np.where(locked, np.arctan2(R[..., 2, 0], R[..., 0, 0]), phi)
    # remove phi, then Q = Rx(omega) Rz(kappa) = [[ck, -sk, 0], [co sk, co ck, -so], [so sk, so ck, co]]
    Q = np.swapaxes(_elementary(-phi, 1, False)[0], -1, -2) @ R
    omega = np.arctan2(-Q[..., 1, 2], Q[..., 2, 2])
    kappa = np.where(locked, 0.0, np.arctan2(-Q[..., 0, 1], Q[..., 0, 0]))
    return np.stack([phi, omega, kappa], axis=-1)


def _opk_matrix(p):
    return _euler_matrix(p, _OPK_AXES, _OPK_SIGNS)


def _opk_d_matrix(p):
    return _euler_d_matrix(p, _OPK_AXES, _OPK_SIGNS)


def _opk_from_matrix(R, gimbal_lock: str = "raise"):
    _check_gimbal_mode(gimbal_lock)
    # R[:, 2] = Rx(omega) Ry(phi) e3 = [sin phi, -sin omega cos phi, cos omega cos phi]
    cos_phi = np.hypot(R[..., 1, 2], R[..., 2, 2])
    locked = cos_phi < GIMBAL_LOCK_TOL
    if np.any(locked) and gimbal_lock == "raise":
        raise GimbalLockError(
            "omega-phi-kappa angles are not unique: phi = +-90 deg (gimbal lock; |cos phi| = "
            f"{float(np.min(cos_phi)):.1e}); pass gimbal_lock='kappa-zero' or use phi-omega-kappa"
        )
    omega = np.arctan2(-R[..., 1, 2], R[..., 2, 2])
    # at the lock, kappa = 0: R[:, 1] = Rx(omega) e2 = [0, cos omega, sin omega]
    omega = np.where(locked, np.arctan2(R[..., 2, 1], R[..., 1, 1]), omega)
    # remove omega, then Q = Ry(phi) Rz(kappa) = [[cp ck, -cp sk, sp], [sk, ck, 0], [-sp ck, sp sk, cp]]
    Q = np.swapaxes(rx(omega), -1, -2) @ R
    phi = np.arctan2(Q[..., 0, 2], Q[..., 2, 2])
    kappa = np.where(locked, 0.0, np.arctan2(Q[..., 1, 0], Q[..., 1, 1]))
    return np.stack([omega, phi, kappa], axis=-1)


register(
    RotationSystem(
        "phi-omega-kappa",
        ("phi", "omega", "kappa"),
        _pok_matrix,
        _pok_from_matrix,
        _pok_d_matrix,
        singularities="gimbal lock at omega = +-90 deg (a horizontal camera looking along world +-Y); "
        "from_matrix raises GimbalLockError there unless gimbal_lock='kappa-zero'",
        description="Y-primary (Wang Zhizhuo, the seed paper): R = R_phi R_omega R_kappa, "
        "R_phi = Ry(-phi) = [[cos, 0, -sin], [0, 1, 0], [sin, 0, cos]], R_omega = Rx(omega), "
        "R_kappa = Rz(kappa); radians, stored (phi, omega, kappa)",
    )
)

register(
    RotationSystem(
        "omega-phi-kappa",
        ("omega", "phi", "kappa"),
        _opk_matrix,
        _opk_from_matrix,
        _opk_d_matrix,
        singularities="gimbal lock at phi = +-90 deg (a horizontal camera looking along world +-X); "
        "from_matrix raises GimbalLockError there unless gimbal_lock='kappa-zero'",
        description="X-primary (ASPRS, Wolf & Dewitt, Pix4D PATB, OPF): R = Rx(omega) Ry(phi) "
        "Rz(kappa); the ASPRS orientation matrix is M = R^T; radians, stored (omega, phi, kappa)",
    )
)


# --------------------------------------------------------------------------------------------
# quaternions (Hamilton, active, w first)


def quaternion_wxyz_from_xyzw(q) -> np.ndarray:
    """Reorder ``(..., 4)`` quaternions from x, y, z, w (Eigen, pycolmap, scipy) to w, x, y, z."""
    q = as_float_array(q, "quaternion (x, y, z, w)", (4,))
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def quaternion_xyzw_from_wxyz(q) -> np.ndarray:
    """Reorder ``(..., 4)`` quaternions from w, x, y, z (COLMAP images.txt, GTSAM) to x, y, z, w."""
    q = as_float_array(q, "quaternion (w, x, y, z)", (4,))
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _quat_poly(q):
    """The homogeneous quadratic ``R(q)`` (equal to the rotation for unit q) and its derivative."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.stack(
        [
            np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], -1),
        ],
        -2,
    )
    dw = np.stack([np.stack([w, -z, y], -1), np.stack([z, w, -x], -1), np.stack([-y, x, w], -1)], -2)
    dx = np.stack([np.stack([x, y, z], -1), np.stack([y, -x, -w], -1), np.stack([z, w, -x], -1)], -2)
    dy = np.stack([np.stack([-y, x, w], -1), np.stack([x, y, z], -1), np.stack([-w, z, -y], -1)], -2)
    dz = np.stack([np.stack([-z, -w, x], -1), np.stack([w, -z, y], -1), np.stack([x, y, z], -1)], -2)
    return R, 2.0 * np.stack([dw, dx, dy, dz], axis=-3)


def _quat_scaled(q):
    """``q / s`` with ``s = max |q_k|``, and ``s``: R(q) is homogeneous of degree 0, so this is the
    same rotation, and its squares can neither overflow (|q| ~ 1e155) nor underflow to a zero norm."""
    s = np.max(np.abs(q), axis=-1)
    if np.any(~(s > 0)):
        raise ValueError("quaternion has zero norm; it describes no rotation")
    return q / s[..., None], s


def _quaternion_matrix(q):
    qs, _ = _quat_scaled(q)
    R, _ = _quat_poly(qs)
    return R / np.sum(qs * qs, axis=-1)[..., None, None]


def _quaternion_d_matrix(q):
    # R(q) = P(q) / |q|^2 (normalising, as Ceres' QuaternionToRotation does), so
    # dR/dq_i = dP/dq_i / |q|^2 - 2 q_i P / |q|^4; the derivative along q itself vanishes.
    # Evaluated at the scaled q / s (R is homogeneous of degree 0): dR/dq = dR/dq~ / s.
    qs, scale = _quat_scaled(q)
    n2 = np.sum(qs * qs, axis=-1)[..., None, None, None]
    P, dP = _quat_poly(qs)
    return (dP / n2 - 2.0 * qs[..., :, None, None] * P[..., None, :, :] / n2**2) / scale[..., None, None, None]


def _canonical_quaternion(q):
    """Sign of q chosen so that the first component with |q_k| > 1e-12 is positive (w > 0 but
    at 180-degree rotations, where w = 0 and the sign is ambiguous)."""
    lead = np.argmax(np.abs(q) > 1e-12, axis=-1)
    sign = np.sign(np.take_along_axis(q, lead[..., None], axis=-1))
    return q * np.where(sign == 0, 1.0, sign)


def _quaternion_from_matrix(R):
    """Shepperd's method: pick the largest of 4 w^2, 4 x^2, 4 y^2, 4 z^2 to divide by.

    Exact for 180-degree rotations (e.g. the CV-frame nadir camera ``diag(1, -1, -1)``), where
    the ``w = sqrt(1 + trace) / 2`` formula divides by zero.
    """
    m = R
    t = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack([t, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    k = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    # case w largest
    r = np.sqrt(np.maximum(1.0 + t, 0.0))
    s = 0.5 / np.where(r > 0, r, 1.0)
    qw = np.stack([0.5 * r, (m[..., 2, 1] - m[..., 1, 2]) * s, (m[..., 0, 2] - m[..., 2, 0]) * s, (m[..., 1, 0] - m[..., 0, 1]) * s], -1)
    r = np.sqrt(np.maximum(1.0 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], 0.0))
    s = 0.5 / np.where(r > 0, r, 1.0)
    qx = np.stack([(m[..., 2, 1] - m[..., 1, 2]) * s, 0.5 * r, (m[..., 0, 1] + m[..., 1, 0]) * s, (m[..., 0, 2] + m[..., 2, 0]) * s], -1)
    r = np.sqrt(np.maximum(1.0 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 0.0))
    s = 0.5 / np.where(r > 0, r, 1.0)
    qy = np.stack([(m[..., 0, 2] - m[..., 2, 0]) * s, (m[..., 0, 1] + m[..., 1, 0]) * s, 0.5 * r, (m[..., 1, 2] + m[..., 2, 1]) * s], -1)
    r = np.sqrt(np.maximum(1.0 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2], 0.0))
    s = 0.5 / np.where(r > 0, r, 1.0)
    qz = np.stack([(m[..., 1, 0] - m[..., 0, 1]) * s, (m[..., 0, 2] + m[..., 2, 0]) * s, (m[..., 1, 2] + m[..., 2, 1]) * s, 0.5 * r], -1)
    q = np.choose(k[..., None], [qw, qx, qy, qz])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return _canonical_quaternion(q)


register(
    RotationSystem(
        "quaternion",
        ("qw", "qx", "qy", "qz"),
        _quaternion_matrix,
        _quaternion_from_matrix,
        _quaternion_d_matrix,
        singularities="none on the unit sphere; q and -q are the same rotation (from_matrix returns "
        "w >= 0); a zero quaternion raises",
        description="Hamilton unit quaternion, active, stored w first (qw, qx, qy, qz) as in COLMAP's "
        "images.txt and GTSAM's Rot3.Quaternion(w, x, y, z); pycolmap/Eigen/scipy store x, y, z, w: "
        "convert with quaternion_wxyz_from_xyzw. matrix() normalises q (R = P(q)/|q|^2, as Ceres)",
    )
)


# --------------------------------------------------------------------------------------------
# axis-angle (rotation vector), through the unit quaternion for full precision at all angles


def _half_sinc(theta):
    """``sin(theta/2)/theta`` and ``d/dtheta(that)/theta``, with series near 0."""
    small = theta < 1e-2
    th = np.where(small, 1.0, theta)
    h = th / 2
    s = np.where(small, 0.5 - theta**2 / 48 + theta**4 / 3840, np.sin(h) / th)
    ds = np.where(
        small,
        -1.0 / 24 + theta**2 / 960 - theta**4 / 107520,
        (h * np.cos(h) - np.sin(h)) / th**3,
    )
    return s, ds


def _axis_angle_quaternion(r):
    theta = np.linalg.norm(r, axis=-1)
    s, ds = _half_sinc(theta)
    q = np.concatenate([np.cos(theta / 2)[..., None], s[..., None] * r], axis=-1)
    # dq/dr: dw/dr = -sin(theta/2)/2 * r/theta = -(s/2) r;  dv/dr = s I + ds r r^T
    dw = -(s / 2)[..., None] * r
    dv = s[..., None, None] * np.eye(3) + ds[..., None, None] * r[..., :, None] * r[..., None, :]
    dq = np.concatenate([dw[..., None, :], dv], axis=-2)  # (..., 4, 3): dq_k / dr_i
    return q, dq


def _axis_angle_matrix(r):
    q, _ = _axis_angle_quaternion(r)
    return _quat_poly(q)[0]


def _axis_angle_d_matrix(r):
    q, dq = _axis_angle_quaternion(r)
    _, dP = _quat_poly(q)  # (..., 4, 3, 3)
    return np.einsum("...ki,...kab->...iab", dq, dP)


def _axis_angle_from_matrix(R):
    q = _quaternion_from_matrix(R)  # w >= 0, so the angle is in [0, pi]
    v = q[..., 1:]
    sin_half = np.linalg.norm(v, axis=-1)
    theta = 2.0 * np.arctan2(sin_half, q[..., 0])
    scale = np.where(sin_half > 1e-300, theta / np.where(sin_half > 1e-300, sin_half, 1.0), 2.0)
    return v * scale[..., None]


register(
    RotationSystem(
        "axis-angle",
        ("rx", "ry", "rz"),
        _axis_angle_matrix,
        _axis_angle_from_matrix,
        _axis_angle_d_matrix,
        singularities="none for the matrix; the vector jumps at theta = pi (r and -r are the same "
        "rotation there), from_matrix returns theta in [0, pi]",
        description="rotation vector r = theta * axis of R (image -> object, PG frame), radians; "
        "R = exp([r]x). Not OpenCV's rvec, which is the world -> camera rotation in the CV frame",
    )
)


# --------------------------------------------------------------------------------------------
# Cayley / Rodrigues-Gibbs (a, b, c) of the Chinese textbooks


def _cayley_quaternion(p):
    """The quaternion ``(1, a, -b, c)`` (unnormalised, w first) of the Cayley parameters.

    ``R = (I + S)(I - S)^-1`` is the rotation of that quaternion; evaluated through it (with
    its scaling) R stays orthonormal to rounding even near 180 degrees, where ``I - S`` is
    ill-conditioned and the matrix product loses orthonormality.
    """
    return np.stack([np.ones_like(p[..., 0]), p[..., 0], -p[..., 1], p[..., 2]], axis=-1)


#: d(1, a, -b, c)/d(a, b, c): the quaternion's components picked by each Cayley parameter
_CAYLEY_DQ = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _cayley_matrix(p):
    return _quaternion_matrix(_cayley_quaternion(p))


def _cayley_d_matrix(p):
    dR_dq = _quaternion_d_matrix(_cayley_quaternion(p))  # (..., 4, 3, 3)
    return np.einsum("pk,...kij->...pij", _CAYLEY_DQ, dR_dq)


def _cayley_from_matrix(R):
    # S = [g]x with g = (a, -b, c) = tan(theta/2) * axis = (qx, qy, qz) / qw
    q = _quaternion_from_matrix(R)
    if np.any(q[..., 0] < 1e-12):
        raise ValueError(
            "Cayley parameters are infinite for a 180-degree rotation (qw = "
            f"{float(np.min(q[..., 0])):.1e}); use quaternion or axis-angle"
        )
    g = q[..., 1:] / q[..., :1]
    return np.stack([g[..., 0], -g[..., 1], g[..., 2]], axis=-1)


register(
    RotationSystem(
        "cayley",
        ("a", "b", "c"),
        _cayley_matrix,
        _cayley_from_matrix,
        _cayley_d_matrix,
        singularities="infinite parameters at 180-degree rotations (e.g. a camera looking straight "
        "up); from_matrix raises there",
        description="Rodrigues-Gibbs parameters a, b, c of the Chinese textbooks: R = (I + S)(I - S)^-1, "
        "S = [[0, -c, -b], [c, 0, -a], [b, a, 0]] (so (a, -b, c) = tan(theta/2) * axis)",
    )
)


# --------------------------------------------------------------------------------------------
# OpenCV's Rodrigues vector: the same camera, parametrised as cv2 parametrises it


def _rvec_matrix(r):
    # R_cv = exp([r]x) is OpenCV's cam_from_world rotation (cv2.Rodrigues); R_cv = F R^T with
    # F = diag(1, -1, -1) (docs/conventions.md), so R = R_cv^T F.
    return np.swapaxes(_axis_angle_matrix(r), -1, -2) * _F_DIAG


def _rvec_d_matrix(r):
    return np.swapaxes(_axis_angle_d_matrix(r), -1, -2) * _F_DIAG


def _rvec_from_matrix(R):
    return _axis_angle_from_matrix(_F_DIAG[:, None] * np.swapaxes(R, -1, -2))


#: ``F = diag(1, -1, -1)`` as a row vector: ``M * _F_DIAG`` is ``M @ F``, ``_F_DIAG[:, None] * M`` is ``F @ M``.
_F_DIAG = np.array([1.0, -1.0, -1.0])

register(
    RotationSystem(
        "opencv-rvec",
        ("rvec_x", "rvec_y", "rvec_z"),
        _rvec_matrix,
        _rvec_from_matrix,
        _rvec_d_matrix,
        singularities="as axis-angle: the vector jumps at theta = pi; from_matrix returns theta in [0, pi]",
        description="OpenCV's rvec: the Rodrigues vector of R_cv = F R^T (world -> camera, CV frame, "
        "F = diag(1, -1, -1)), as passed to cv2.projectPoints / returned by cv2.solvePnP; "
        "R = exp([rvec]x)^T F. With it the matrix model reproduces cv2.projectPoints' d/drvec "
        "(the tvec = -R_cv C part is a separate chain rule, see conventions.validation.jacobians)",
    )
)


# --------------------------------------------------------------------------------------------
# local (right) perturbation R = R0 Exp(delta), the tangent a Lie-group solver updates
#
# The registry's entries are functions of their parameters alone; a local perturbation also needs
# the reference rotation R0. ``right_perturbation(R0)`` builds an (unregistered) RotationSystem for
# a given R0 (batched, ``(..., 3, 3)``), usable wherever a system name is accepted (``get`` passes
# RotationSystem instances through, so ``jacobians_batch(..., right_perturbation(R0), ...)`` works).
# The registered entry "local-perturbation" is the same construction at R0 = I.


def right_perturbation(R0, name: str = "local-perturbation") -> RotationSystem:
    """The system ``R = R0 @ Exp(delta)``, delta ``(..., 3)`` radians in the image-space (PG) frame.

    This is GTSAM's ``Pose3.retract`` / ``Rot3.retract`` convention (right perturbation,
    ``T Exp(xi)``, rotation first) written for the PG ``R``: GTSAM's rotation is ``R F``, and
    ``R F Exp(w) = R Exp(F w) F``, so GTSAM's tangent ``w`` is ``delta = F w`` here.
    ``d_matrix`` is exact at any delta (``R0 dExp(delta)``); at delta = 0 it is ``R0 [e_i]x``.
    """
    R0 = check_rotation_matrix(R0, "R0 (reference rotation)").copy()
    R0.setflags(write=False)

    def _matrix(d):
        return R0 @ _axis_angle_matrix(d)

    def _d_matrix(d):
        return R0[..., None, :, :] @ _axis_angle_d_matrix(d)

    def _from_matrix(R):
        return _axis_angle_from_matrix(np.swapaxes(R0, -1, -2) @ R)

    return RotationSystem(
        name,
        ("delta_x", "delta_y", "delta_z"),
        _matrix,
        _from_matrix,
        _d_matrix,
        singularities="none near delta = 0 (the point of a local chart); from_matrix returns |delta| <= pi",
        description="right perturbation R = R0 Exp(delta) of a reference R0 (image -> object, PG frame), "
        "delta in the image-space frame, radians; GTSAM's Pose3.retract tangent w (CV frame, rotation "
        "first) is delta = F w. Registered with R0 = I; build one for any R0 with "
        "rotations.right_perturbation(R0)",
    )


register(right_perturbation(np.eye(3)))

__all__ += ["right_perturbation"]
