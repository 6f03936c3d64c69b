"""Small dense linear algebra for the compiled resection: solves, inverse, symmetric eigenvalues,
the null vector of a normal matrix, the 3 x 3 polar factor and a condition number.

Each is the compiled counterpart of a LAPACK call of the NumPy reference
(``conventions.resection.reference`` / ``starts``: ``np.linalg.solve``, ``inv``, ``eigh``, ``svd``);
tests/test_resection_fast.py checks them against LAPACK.
"""

from __future__ import annotations

import numba
import numpy as np

_njit = numba.njit(cache=True, nogil=True, boundscheck=False)
# the Gauss elimination runs inside the Levenberg-Marquardt loop: inlined at numba's level, so its
# array arguments are not reference-counted per call
_njit_inline = numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")


@_njit
def solve(A, b, x):
    """x = A^-1 b by Gaussian elimination with partial pivoting (LAPACK gesv's algorithm);
    False on an exactly zero pivot (the driver reports a singular image)."""
    return solve_inplace(A.copy(), b.copy(), x)


@_njit
def inverse(A, out):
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
def solve_inplace(M, y, x):
    """:func:`solve` overwriting ``M`` and ``y``."""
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
def null_vector(A, out):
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
    if not jacobi_eig(A, ev, vec):
        return False
    for i in range(n):
        out[i] = vec[i, 0]
    return True


@_njit
def jacobi_eig(A, ev, V):
    """Eigenvalues ``ev`` (n,, ascending) and eigenvectors (the columns of ``V``) of the symmetric
    A (n, n) by cyclic Jacobi rotations (Golub & Van Loan, Matrix Computations, 4th ed., alg.
    8.5.3); accurate to rounding relative to the largest eigenvalue, as LAPACK's eigh. False
    if 50 sweeps do not converge."""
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
def det3(B):
    return (B[0, 0] * (B[1, 1] * B[2, 2] - B[1, 2] * B[2, 1]) - B[0, 1] * (B[1, 0] * B[2, 2] - B[1, 2] * B[2, 0])
            + B[0, 2] * (B[1, 0] * B[2, 1] - B[1, 1] * B[2, 0]))


@_njit
def polar(B, RT):
    """``_rotation_from_RT`` where it gives a start: for det(B) > 0 the nearest rotation to B
    (3, 3) is its orthogonal polar factor U V^T, computed here by Higham's scaled Newton
    iteration X <- (g X + X^-T / g) / 2 (Higham 1986, "Computing the polar decomposition",
    SIAM J. Sci. Stat. Comput. 7(4)). Returns det(B) (the start fails for det(B) <= 0, and RT
    is then not used), or 0 if the iteration does not converge (then, too)."""
    det = det3(B)
    if not (det > 0):
        return det
    Xk = B.copy()
    Xn = np.empty((3, 3))
    Cf = np.empty((3, 3))
    for it in range(100):
        d = det3(Xk)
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
def condition(Ns, Qs, inverted):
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
    if not jacobi_eig(Ns, ev, np.empty((n, n))):
        return np.inf, False
    return (ev[n - 1] / ev[0] if ev[0] > 0 else np.inf), True
