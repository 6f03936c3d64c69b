"""Compiled starting values of one image's resection: the DLT and the planar homography.

The compiled twins of ``conventions.resection.starts`` (``_dlt_M`` + ``_decompose_M``,
``_planar_start``) for one image's rows ``s .. s + n`` of the (origin-shifted) points; each writes
the start's parameters (Xs, rotation of the system ``code``) and returns False where the start
fails (the driver then raises the start's error). tests/test_resection_fast.py checks both
against the NumPy starts.

Above 80 lines, on purpose: ``dlt_moments`` is one long loop whose 40 sums stay in registers (LLVM
vectorises it; split into helpers, they would go through memory); ``planar_start`` and
``dlt_start`` are one pass each over the image's points and a few small matrices, kept whole so
that their scratch arrays are not passed (and reference-counted) between helpers.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import uintp as _uintp

from .linalg import det3, jacobi_eig, null_vector, polar, solve
from .rotations import from_matrix

__all__ = ["dlt_start", "planar_start"]

_njit = numba.njit(cache=True, nogil=True, boundscheck=False)


@_njit
def planar_start(xy, x0, y0, X, s, n, f, code, out_p):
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
    if not jacobi_eig(G, np.empty(3), evec):  # ascending: the last two span the plane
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
    if not null_vector(AtA, hv):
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
    if not (polar(B, RT) > 0):
        return False
    R = np.ascontiguousarray(RT.T)
    for i in range(3):
        out_p[i] = cX[i] - (R[i, 0] * t[0] + R[i, 1] * t[1] + R[i, 2] * t[2])  # t = R^T (O - Xs)
    rot = np.empty(3)
    if not from_matrix(code, R, rot):
        return False
    for i in range(3):
        out_p[3 + i] = rot[i]
    return True


@numba.njit(cache=True, nogil=True, boundscheck=False, fastmath={"reassoc"})
def dlt_moments(xy, x0, y0, X, s, n, cX, cx, S, Sx, Sy, Sr):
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
def dlt_start(xy, x0, y0, X, s, n, f, code, out_p):
    """``_dlt_M`` + ``_decompose_M`` for one image: the DLT (normalised, H&Z sec. 4.4), M
    decomposed into K R^T [I | -Xs]; parameters (Xs, rotation of ``code``) into ``out_p``.
    False when the start fails."""
    cX = np.empty(3)
    cx = np.empty(2)
    S = np.empty((4, 4))
    Sx = np.empty((4, 4))
    Sy = np.empty((4, 4))
    Sr = np.empty((4, 4))
    sX, sx = dlt_moments(xy, x0, y0, X, s, n, cX, cx, S, Sx, Sy, Sr)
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
    if not null_vector(AtA, m_vec):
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
    det = det3(A)
    if not (abs(det) > 0):
        return False
    Xs = np.empty(3)
    if not solve(A, b, Xs):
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
    if not (polar(B, RT) > 0):
        return False
    R = np.ascontiguousarray(RT.T)
    for i in range(3):
        out_p[i] = Xs[i]
    rot = np.empty(3)
    if not from_matrix(code, R, rot):
        return False
    for i in range(3):
        out_p[3 + i] = rot[i]
    return True
