"""Compiled twins of the adjustment's normal equations and Schur complement.

The NumPy definitions are :func:`conventions.adjustment.normal_equations.normal_equations_numpy`,
:func:`conventions.adjustment.normal_equations.reduced_system_numpy` and
:func:`conventions.adjustment.reliability.residual_cofactors_numpy`; these loops do the same
arithmetic in one pass over the observations (resp. the points), without the ``(K, nc, nc)``
temporaries. ``tests/test_adjustment_package.py`` and ``tests/test_adjustment_reliability.py``
check each against its definition.

Shapes: K observations, C cameras, P points, ``nc`` unknowns per camera (6, or 6 + interior).
Arrays are grouped into tuples so that each entry point takes a handful of arguments; numba
unpacks them at compile time.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["accumulate_normal_equations", "schur_complement", "residual_cofactors"]


@numba.njit(cache=True, boundscheck=False, nogil=True)
def accumulate_normal_equations(jacobians, observations, blocks):  # pragma: no cover - jitted
    """Accumulate ``U += A^T w A``, ``V += B^T w B``, ``b_cam += A^T w l``, ``b_pt += B^T w l`` and
    set ``W_k = A_k^T w_k B_k`` (zero for observations that couple no free unknowns).

    jacobians : ``(A (K, 2, nc), B (K, 2, 3))``.
    observations : ``(l (K, 2) observed - computed, w (K,) weights, cam_idx (K,), pt_idx (K,),
        free_obs (K,) bool)``.
    blocks : ``(U (C, nc, nc), V (P, 3, 3), W (K, nc, 3), b_cam (C, nc), b_pt (P, 3))``, filled in
        place; U, V, b_cam, b_pt must be zero on entry. Only the upper triangles are accumulated,
        then mirrored.
    """
    A, B = jacobians
    l_obs, w, cam_idx, pt_idx, free_obs = observations
    U, V, W, b_cam, b_pt = blocks
    n_obs = A.shape[0]
    nc = A.shape[2]
    for k in range(n_obs):
        cam = cam_idx[k]
        pt = pt_idx[k]
        wk = w[k]
        l0 = l_obs[k, 0]
        l1 = l_obs[k, 1]
        for i in range(nc):
            a0 = A[k, 0, i] * wk
            a1 = A[k, 1, i] * wk
            b_cam[cam, i] += a0 * l0 + a1 * l1
            for j in range(i, nc):
                U[cam, i, j] += a0 * A[k, 0, j] + a1 * A[k, 1, j]
            if free_obs[k]:
                for j in range(3):
                    W[k, i, j] = a0 * B[k, 0, j] + a1 * B[k, 1, j]
            else:
                for j in range(3):
                    W[k, i, j] = 0.0
        for i in range(3):
            b0 = B[k, 0, i] * wk
            b1 = B[k, 1, i] * wk
            b_pt[pt, i] += b0 * l0 + b1 * l1
            for j in range(i, 3):
                V[pt, i, j] += b0 * B[k, 0, j] + b1 * B[k, 1, j]
    for cam in range(U.shape[0]):
        for i in range(nc):
            for j in range(i + 1, nc):
                U[cam, j, i] = U[cam, i, j]
    for pt in range(V.shape[0]):
        for i in range(3):
            for j in range(i + 1, 3):
                V[pt, j, i] = V[pt, i, j]


@numba.njit(cache=True, boundscheck=False, nogil=True)
def schur_complement(W, V_inv, b_pt, cam_idx, point_major, S_data, rhs):  # pragma: no cover - jitted
    """Point by point: ``Y_k = W_k V_p^-1`` for the point's observations, ``rhs_c -= Y_k b_p``,
    and ``S[blk] -= Y_a W_b^T`` over its observation pairs with ``cam[a] <= cam[b]``.

    W : (K, nc, 3). V_inv : (P, 3, 3). b_pt : (P, 3). cam_idx : (K,).
    point_major : ``(obs (n,), start (P + 1,), block (n_pairs,))`` from
        :class:`conventions.adjustment.problem.Sparsity`: the free observations grouped by point,
        and the S block of every pair in the order this loop visits them.
    S_data : (n_blocks, nc, nc) upper-triangle blocks of S, holding the U blocks on entry.
    rhs : (C, nc), holding ``b_cam`` on entry.

    Walking points keeps a point's few observations in cache.
    """
    pm_obs, pm_start, pm_block = point_major
    nc = W.shape[1]
    n_points = pm_start.shape[0] - 1
    longest = 0
    for pt in range(n_points):
        longest = max(longest, pm_start[pt + 1] - pm_start[pt])
    Y = np.empty((longest, nc, 3))
    t = 0
    for pt in range(n_points):
        s0 = pm_start[pt]
        s1 = pm_start[pt + 1]
        for ia in range(s0, s1):
            a = pm_obs[ia]
            cam = cam_idx[a]
            for i in range(nc):
                acc = 0.0
                for j in range(3):
                    y = W[a, i, 0] * V_inv[pt, 0, j] + W[a, i, 1] * V_inv[pt, 1, j] + W[a, i, 2] * V_inv[pt, 2, j]
                    Y[ia - s0, i, j] = y
                    acc += y * b_pt[pt, j]
                rhs[cam, i] -= acc
        for ia in range(s0, s1):
            a = pm_obs[ia]
            cam_a = cam_idx[a]
            for ib in range(s0, s1):
                b = pm_obs[ib]
                if cam_a <= cam_idx[b]:
                    blk = pm_block[t]
                    t += 1
                    for i in range(nc):
                        y0 = Y[ia - s0, i, 0]
                        y1 = Y[ia - s0, i, 1]
                        y2 = Y[ia - s0, i, 2]
                        for j in range(nc):
                            S_data[blk, i, j] -= y0 * W[b, j, 0] + y1 * W[b, j, 1] + y2 * W[b, j, 2]


@numba.njit(cache=True, boundscheck=False, nogil=True)
def residual_cofactors(jacobians, W, V_inv, S_inv, indices, point_major, q_vv):  # pragma: no cover - jitted
    """``Q_vv,kk = I / p_k - J_k Q_xx J_k^T`` (2 x 2) of every image observation, from the
    blocks of ``S^-1``: point by point ``Y_k = W_k V_p^-1``, ``T_a = sum_b S^-1[cam a, cam b] Y_b``
    (so that ``Q_cp = -T``) and ``Q_pp = V_p^-1 + sum_a Y_a^T T_a``; then per observation
    ``A Q_cc A^T - A T B^T - B T^T A^T + B Q_pp B^T``.

    jacobians : ``(A (K, 2, nc), B (K, 2, 3))``, zero for fixed cameras (A) and fixed points (B).
    W : (K, nc, 3), zero for observations coupling no free unknowns. V_inv : (P, 3, 3).
    S_inv : (n_blocks, nc, nc) the blocks of ``S^-1`` on the upper-triangle pattern of S.
    indices : ``(weights (K,) p, cam_idx (K,), pt_idx (K,), diag_block (C,))``.
    point_major : as for :func:`schur_complement`. q_vv : (K, 2, 2), filled.
    """
    A, B = jacobians
    weights, cam_idx, pt_idx, diag_block = indices
    T = np.zeros((A.shape[0], A.shape[2], 3))
    Q_pp = V_inv.copy()
    _point_cofactors(W, V_inv, S_inv, cam_idx, point_major, T, Q_pp)
    AT = np.empty((2, 3))
    nc = A.shape[2]
    for k in range(A.shape[0]):
        d = diag_block[cam_idx[k]]
        pt = pt_idx[k]
        for r in range(2):
            for j in range(3):
                acc = 0.0
                for i in range(nc):
                    acc += A[k, r, i] * T[k, i, j]
                AT[r, j] = acc
        for r in range(2):
            for s in range(r, 2):
                acc = 0.0
                for i in range(nc):
                    tmp = 0.0
                    for j in range(nc):
                        tmp += S_inv[d, i, j] * A[k, s, j]
                    acc += A[k, r, i] * tmp
                for j in range(3):
                    acc -= AT[r, j] * B[k, s, j] + AT[s, j] * B[k, r, j]
                    tmp = 0.0
                    for i in range(3):
                        tmp += B[k, r, i] * Q_pp[pt, i, j]
                    acc += tmp * B[k, s, j]
                value = -acc
                if r == s:
                    value += 1.0 / weights[k]
                q_vv[k, r, s] = value
                q_vv[k, s, r] = value


@numba.njit(cache=True, boundscheck=False, nogil=True)
def _point_cofactors(W, V_inv, S_inv, cam_idx, point_major, T, Q_pp):  # pragma: no cover - jitted
    """The point pass of :func:`residual_cofactors`: accumulate ``T`` (K, nc, 3) and ``Q_pp``
    (P, 3, 3, holding ``V^-1`` on entry) in place, walking the pairs as :func:`schur_complement`."""
    pm_obs, pm_start, pm_block = point_major
    nc = W.shape[1]
    n_points = pm_start.shape[0] - 1
    longest = 0
    for pt in range(n_points):
        longest = max(longest, pm_start[pt + 1] - pm_start[pt])
    Y = np.empty((longest, nc, 3))
    t = 0
    for pt in range(n_points):
        s0 = pm_start[pt]
        s1 = pm_start[pt + 1]
        for ia in range(s0, s1):
            a = pm_obs[ia]
            for i in range(nc):
                for j in range(3):
                    Y[ia - s0, i, j] = (W[a, i, 0] * V_inv[pt, 0, j] + W[a, i, 1] * V_inv[pt, 1, j]
                                        + W[a, i, 2] * V_inv[pt, 2, j])
        for ia in range(s0, s1):
            a = pm_obs[ia]
            for ib in range(s0, s1):
                b = pm_obs[ib]
                if cam_idx[a] <= cam_idx[b]:
                    blk = pm_block[t]
                    t += 1
                    for i in range(nc):
                        for j in range(3):
                            acc = 0.0
                            for m in range(nc):
                                acc += S_inv[blk, i, m] * Y[ib - s0, m, j]
                            T[a, i, j] += acc
                    if cam_idx[a] < cam_idx[b]:  # S^-1[cam b, cam a] = S^-1[cam a, cam b]^T
                        for i in range(nc):
                            for j in range(3):
                                acc = 0.0
                                for m in range(nc):
                                    acc += S_inv[blk, m, i] * Y[ia - s0, m, j]
                                T[b, i, j] += acc
        for ia in range(s0, s1):
            a = pm_obs[ia]
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for m in range(nc):
                        acc += Y[ia - s0, m, i] * T[a, m, j]
                    Q_pp[pt, i, j] += acc
