"""Compiled twins of the rotation registry (``conventions.rotations``) for the resection kernel.

For one camera: the matrix ``R_world_from_cam`` and its derivative ``dR/dp`` of phi-omega-kappa,
omega-phi-kappa, axis-angle (and the registered local perturbation, ``R0 = I``), Cayley and the
OpenCV rotation vector, and ``from_matrix`` of those and of the unit quaternion. They are the
registry's formulas written out for scalars; tests/test_kernels_rotations.py checks every one
against the registry, on random and near-singular parameters.
"""

from __future__ import annotations

import numba
import numpy as np

from .. import rotations as _rot

__all__ = ["SYSTEM_CODES", "OUT_QUATERNION", "system_code", "output_code", "rotation", "from_matrix"]

#: the kernel's code of each registered system it evaluates (the registered local-perturbation
#: has R0 = I: R = I @ Exp(d), exactly axis-angle)
SYSTEM_CODES = {"phi-omega-kappa": 0, "omega-phi-kappa": 1, "axis-angle": 2, "cayley": 3, "opencv-rvec": 4,
                "local-perturbation": 2}
#: the output-only code of the unit quaternion (``from_matrix`` writes 4 parameters)
OUT_QUATERNION = 5

_njit = numba.njit(cache=True, nogil=True, boundscheck=False)


def system_code(system) -> int | None:
    """The kernel's code of a registered system (by identity with the registry entry), else None."""
    sys_ = _rot.get(system)
    code = SYSTEM_CODES.get(sys_.name)
    if code is None or _rot.get(sys_.name) is not sys_:
        return None
    return code


def output_code(system) -> int | None:
    """The code :func:`from_matrix` writes ``system``'s parameters with (the quaternion too), else None."""
    sys_ = _rot.get(system)
    if sys_.name == "quaternion" and _rot.get("quaternion") is sys_:
        return OUT_QUATERNION
    return system_code(sys_)


@_njit
def elementary(a, axis, R, D, sign):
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
def mm3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@_njit
def quat_poly(q, P, dP):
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
def axis_angle(r, R, D):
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
    quat_poly(q, R, dP)
    for i in range(3):
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for k in range(4):
                    acc += dq[k, i] * dP[k, a, b]
                D[i, a, b] = acc


@_njit
def elementary_tuple(a, axis):
    """The elementary rotation about ``axis`` by ``a`` and its derivative d/da, as row-major
    9-tuples (the same matrices as :func:`elementary`)."""
    c, s = np.cos(a), np.sin(a)
    if axis == 0:
        return (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c), (0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)
    if axis == 1:
        return (c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c), (-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0), (-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)


@_njit
def mm3_tuple(A, B):
    """Product of two row-major 3 x 3 matrices held as 9-tuples."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8], A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
            A[3] * B[1] + A[4] * B[4] + A[5] * B[7], A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@_njit
def euler(code, a0, a1, a2, R, D):
    """:func:`rotation` for phi-omega-kappa (code 0: Ry(-phi) Rx(omega) Rz(kappa)) and
    omega-phi-kappa (code 1: Rx(omega) Ry(phi) Rz(kappa)): R = A B C, dR/dp = (dA B C, A dB C,
    A B dC), the same products as the array form, held in tuples (registers, no allocation)."""
    if code == 0:
        A, dA = elementary_tuple(-a0, 1)
        dA = (-dA[0], -dA[1], -dA[2], -dA[3], -dA[4], -dA[5], -dA[6], -dA[7], -dA[8])  # d(-phi)/dphi
        B, dB = elementary_tuple(a1, 0)
    else:
        A, dA = elementary_tuple(a0, 0)
        B, dB = elementary_tuple(a1, 1)
    C, dC = elementary_tuple(a2, 2)
    BC = mm3_tuple(B, C)
    AB = mm3_tuple(A, B)
    Rt = mm3_tuple(A, BC)
    D0 = mm3_tuple(dA, BC)
    D1 = mm3_tuple(mm3_tuple(A, dB), C)
    D2 = mm3_tuple(AB, dC)
    for i in range(3):
        for j in range(3):
            R[i, j] = Rt[3 * i + j]
            D[0, i, j] = D0[3 * i + j]
            D[1, i, j] = D1[3 * i + j]
            D[2, i, j] = D2[3 * i + j]


@_njit
def rotation(code, p, R, D):
    """R_world_from_cam (3, 3) and dR/dp (3, 3, 3) of the system ``code`` at ``p`` (3,)."""
    if code == 0 or code == 1:  # products of three elementary rotations, in scalars (no arrays)
        euler(code, p[0], p[1], p[2], R, D)
    elif code == 2:
        axis_angle(p, R, D)
    elif code == 4:  # opencv-rvec: R = exp([r]x)^T F, F = diag(1, -1, -1)
        Ra = np.empty((3, 3))
        Da = np.empty((3, 3, 3))
        axis_angle(p, Ra, Da)
        for i in range(3):
            for j in range(3):
                Fj = 1.0 if j == 0 else -1.0
                R[i, j] = Ra[j, i] * Fj
                for k in range(3):
                    D[k, i, j] = Da[k, j, i] * Fj
    else:
        _cayley(p, R, D)


@_njit
def _cayley(p, R, D):
    """Cayley ``R = (I + S)(I - S)^-1`` evaluated as the rotation of its quaternion (1, a, -b, c),
    scaled by its largest component (``R`` is homogeneous of degree 0 in q), which keeps ``R``
    orthonormal to rounding where ``I - S`` is ill-conditioned (near 180 degrees); dR/dp from
    dR/dq = (dP / |q|^2 - 2 q P / |q|^4) / scale. The formulas of ``rotations._quaternion_matrix``."""
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = 1.0, p[0], -p[1], p[2]
    scale = max(max(abs(q[0]), abs(q[1])), max(abs(q[2]), abs(q[3])))
    for i in range(4):
        q[i] /= scale
    n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    P = np.empty((3, 3))
    dP = np.empty((4, 3, 3))
    quat_poly(q, P, dP)
    for a in range(3):
        for b in range(3):
            R[a, b] = P[a, b] / n2
            # d(1, a, -b, c)/d(a, b, c) picks q1, -q2, q3
            for m, (qi, sgn) in enumerate(((1, 1.0), (2, -1.0), (3, 1.0))):
                D[m, a, b] = sgn * (dP[qi, a, b] / n2 - 2.0 * q[qi] * P[a, b] / (n2 * n2)) / scale


@_njit
def quaternion_from_matrix(m, q):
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
def axis_angle_from_matrix(m, out):
    q = np.empty(4)
    quaternion_from_matrix(m, q)
    sin_half = np.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    theta = 2.0 * np.arctan2(sin_half, q[0])
    scale = theta / sin_half if sin_half > 1e-300 else 2.0
    for i in range(3):
        out[i] = q[1 + i] * scale


@_njit
def from_matrix(code, R, out):
    """Parameters of ``R`` in system ``code`` (5 = quaternion), the registry's from_matrix with
    gimbal_lock='kappa-zero'. Returns False where the registry would raise (Cayley at 180 deg)."""
    if code == 0:
        cos_omega = np.hypot(R[0, 2], R[2, 2])
        locked = cos_omega < 1e-10  # rotations.GIMBAL_LOCK_TOL
        phi = np.arctan2(R[2, 0], R[0, 0]) if locked else np.arctan2(-R[0, 2], R[2, 2])
        E = np.empty((3, 3))
        dE = np.empty((3, 3))
        elementary(-phi, 1, E, dE, 1.0)
        Q = np.empty((3, 3))
        mm3(E.T.copy(), R, Q)
        out[0] = phi
        out[1] = np.arctan2(-Q[1, 2], Q[2, 2])
        out[2] = 0.0 if locked else np.arctan2(-Q[0, 1], Q[0, 0])
    elif code == 1:
        cos_phi = np.hypot(R[1, 2], R[2, 2])
        locked = cos_phi < 1e-10
        omega = np.arctan2(R[2, 1], R[1, 1]) if locked else np.arctan2(-R[1, 2], R[2, 2])
        E = np.empty((3, 3))
        dE = np.empty((3, 3))
        elementary(omega, 0, E, dE, 1.0)
        Q = np.empty((3, 3))
        mm3(E.T.copy(), R, Q)
        out[0] = omega
        out[1] = np.arctan2(Q[0, 2], Q[2, 2])
        out[2] = 0.0 if locked else np.arctan2(Q[1, 0], Q[1, 1])
    elif code == 2:
        axis_angle_from_matrix(R, out)
    elif code == 4:  # opencv-rvec: axis-angle of F R^T
        m = np.empty((3, 3))
        for i in range(3):
            Fi = 1.0 if i == 0 else -1.0
            for j in range(3):
                m[i, j] = Fi * R[j, i]
        axis_angle_from_matrix(m, out)
    elif code == 3:
        q = np.empty(4)
        quaternion_from_matrix(R, q)
        if q[0] < 1e-12:
            return False
        out[0] = q[1] / q[0]
        out[1] = -(q[2] / q[0])
        out[2] = q[3] / q[0]
    else:
        quaternion_from_matrix(R, out)
    return True
