"""Reliability of the bundle adjustment: the robust losses' stopping rule, the variance-factor test
and Baarda's data snooping (checked against a dense inverse of the full normal equations), the
diagnosis of a single wild observation, and the options that must be refused."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conventions import AdjustmentError, AdjustOptions, BlockOptions, adjust, make_block

SMALL = dict(n_strips=2, images_per_strip=4, tie_points_per_image=60, camera_prior_sigma=0.05)


def _block(kind="aerial", seed=0, **kw):
    return make_block(BlockOptions(kind=kind, seed=seed, **{**SMALL, **kw}))


def _truth_pos(b):
    return np.stack([c.exterior.position for c in b.truth.cameras])


# ---------------------------------------------------------------------------------------------
# robust losses: the re-weighting converges


@pytest.mark.parametrize("kind", ["aerial", "oblique"])
def test_huber_and_soft_l1_converge_with_one_percent_gross_errors(kind):
    b = _block(kind, seed=1, gross_error_fraction=0.01)
    start = b.perturbed(seed=1)
    xy = np.array(b.xy_photo)
    xy[b.truth.outlier] = b.truth.xy_photo[b.truth.outlier]
    clean = adjust(start.with_(xy_photo=xy), covariance=False)
    err = lambda r: np.abs(r.block.positions() - _truth_pos(b)).mean()  # noqa: E731
    for loss in ("huber", "soft_l1"):
        r = adjust(start, loss=loss, covariance=False)
        assert r.converged and r.status.startswith("converged: re-weighting settled"), (kind, loss, r.status)
        assert "then least squares with the weights frozen" in r.status, r.status
        frozen = [h["weights_frozen"] for h in r.history[1:]]
        assert frozen[-1] and frozen == sorted(frozen), frozen  # once frozen, the weights stay frozen
        assert r.iterations < 60, (kind, loss, r.iterations)
        assert err(r) < 1.2 * err(clean), (kind, loss, err(r), err(clean))


def test_settled_re_weighting_is_where_longer_iterations_end():
    b = _block("aerial", seed=2, gross_error_fraction=0.01)
    start = b.perturbed(seed=2)
    r = adjust(start, loss="huber", covariance=False)
    longer = adjust(start, loss="huber", covariance=False, max_iterations=r.iterations + 40)
    # the cameras no longer move (units: their std devs from the clean adjustment are ~ 1 cm)
    assert np.abs(r.block.positions() - longer.block.positions()).max() < 1e-4
    assert r.cost == pytest.approx(longer.cost, rel=1e-4)


# ---------------------------------------------------------------------------------------------
# data snooping: residual cofactors against a dense inverse of the full normal equations


def _dense_redundancy(r, fixed_cameras=(), gcp="weighted"):
    """Redundancy numbers of every observation (image coordinates, GCP and prior coordinates) and
    the image coordinates' w, from ``Q_vv = P^-1 - J N^-1 J^T`` of the full (unreduced) system at
    the solution ``r.block``; fixed unknowns are dropped, as are the priors of fixed cameras and
    the fixed GCPs' observations."""
    from conventions.matrix_model import jacobians_batch

    b = r.block
    C, P, K = b.n_cameras, b.n_points, b.n_observations
    f = np.array([c.interior.f for c in b.cameras])
    xy, A, B = jacobians_batch(f, b.positions(), b.rotations(), b.system, b.X_world, b.cam_idx, b.pt_idx)
    n = 6 * C + 3 * P
    J = np.zeros((2 * K, n))
    k = np.arange(K)
    for i in range(2):
        for j in range(6):
            J[2 * k + i, 6 * b.cam_idx + j] = A[:, i, j]
        for j in range(3):
            J[2 * k + i, 6 * C + 3 * b.pt_idx + j] = B[:, i, j]
    rows, weights = [J], [np.full(2 * K, 1 / b.sigma_xy**2)]
    fixed_pts = b.gcp_idx if gcp == "fixed" else np.zeros(0, int)
    if gcp == "weighted":
        Jg = np.zeros((3 * b.gcp_idx.size, n))
        for g, j in enumerate(b.gcp_idx):
            Jg[3 * g:3 * g + 3, 6 * C + 3 * j:6 * C + 3 * j + 3] = np.eye(3)
        rows.append(Jg)
        weights.append((1 / b.gcp_sigma**2).ravel())
    free_cams = [c for c in range(C) if c not in fixed_cameras]
    Jp = np.zeros((3 * len(free_cams), n))
    for i, c in enumerate(free_cams):
        Jp[3 * i:3 * i + 3, 6 * c:6 * c + 3] = np.eye(3)
    rows.append(Jp)
    weights.append((1 / b.camera_prior_sigma[free_cams] ** 2).ravel())
    J, p = np.concatenate(rows), np.concatenate(weights)
    fixed_cols = [6 * c + j for c in fixed_cameras for j in range(6)] + [6 * C + 3 * q + j for q in fixed_pts
                                                                         for j in range(3)]
    J = np.delete(J, fixed_cols, axis=1)
    Q = np.linalg.inv(J.T @ (p[:, None] * J))
    q_vv = 1 / p - np.einsum("ij,jk,ik->i", J, Q, J)
    v = (xy - b.xy_photo).ravel()
    return q_vv * p, (v / np.sqrt(q_vv[:2 * K])).reshape(K, 2)


@pytest.mark.parametrize("kw", [dict(), dict(fixed_cameras=[0, 5]), dict(gcp="fixed")], ids=["plain", "fixed_cameras",
                                                                                            "fixed_gcps"])
def test_redundancy_numbers_and_w_equal_the_dense_inverse(kw):
    b = _block("aerial", seed=3, tie_points_per_image=40, gross_error_fraction=0.01)
    r = adjust(b.perturbed(seed=1), **kw)
    assert r.converged, r.status
    redundancy, w = _dense_redundancy(r, kw.get("fixed_cameras", ()), kw.get("gcp", "weighted"))
    np.testing.assert_allclose(r.redundancy, redundancy[:2 * b.n_observations].reshape(-1, 2), rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.w_test, w, rtol=1e-6, atol=1e-8)
    # redundancy numbers lie in [0, 1] and sum, over every observation, to the redundancy
    assert redundancy.sum() == pytest.approx(r.dof, rel=1e-9)
    assert np.all((r.redundancy > -1e-12) & (r.redundancy < 1 + 1e-12))


# ---------------------------------------------------------------------------------------------
# warnings and the named outliers


SNOOP = dict(images_per_strip=6, forward_overlap=0.8)


def test_sigma0_far_above_one_warns_by_the_chi_square_test():
    from conventions.adjustment import AdjustmentWarning
    from conventions.adjustment.reliability import VARIANCE_TEST_ALPHA, block_w2_critical
    from scipy import stats

    b = _block("aerial", seed=4, gross_error_fraction=0.01, **SNOOP)
    with pytest.warns(AdjustmentWarning, match=r"sigma0 = \d.* is far above 1: the chi-square test"):
        r = adjust(b.perturbed(seed=4))
    limit = np.sqrt(stats.chi2.ppf(1 - VARIANCE_TEST_ALPHA, r.dof) / r.dof)
    assert r.sigma0 > 2 > limit > 1
    assert any("far above 1" in m for m in r.warnings) and any("data snooping" in m for m in r.warnings)
    clean = _block("aerial", seed=4, **SNOOP)
    quiet = adjust(clean.perturbed(seed=4))
    assert quiet.sigma0 < limit and quiet.warnings == (), quiet.warnings
    # without gross errors, what the per-point test names by chance stays below the block's critical value
    assert all(o["w2"] < block_w2_critical(clean.n_observations) for o in quiet.outliers), quiet.outliers


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_data_snooping_names_the_planted_outliers(seed):
    b = _block("aerial", seed=seed, gross_error_fraction=0.01, **SNOOP)
    r = adjust(b.perturbed(seed=seed))
    planted = np.flatnonzero(b.truth.outlier)
    rays = b.track_lengths()[b.pt_idx]
    named = {o["observation"]: o for o in r.outliers}
    # on a point of three rays or more the planted observation is the one named ...
    for k in planted[rays[planted] >= 3]:
        assert k in named, (seed, k, rays[k])
        assert named[k]["image"] == b.names[b.cam_idx[k]] and named[k]["point"] == b.pt_idx[k]
        assert named[k]["w2"] > 10 and named[k]["w"] > 5
    # ... every observation named far above the critical value is a planted one (or, on a point of
    # two rays, which the test cannot split, the other ray of its point), and those come first
    planted_points = set(b.pt_idx[planted].tolist())
    strong = [o for o in r.outliers if o["w2"] > 10]
    assert all(o["point"] in planted_points for o in strong), strong
    assert r.outliers[:len(strong)] == tuple(strong)
    assert len(strong) >= (rays[planted] >= 3).sum()


def test_without_covariance_the_normalised_residuals_name_the_outliers():
    b = _block("aerial", seed=1, gross_error_fraction=0.01, **SNOOP)
    r = adjust(b.perturbed(seed=1), covariance=False)
    assert r.w_test is None and r.redundancy is None
    planted = np.flatnonzero(b.truth.outlier)
    strong = {o["point"] for o in r.outliers if o["w2"] > 10}
    assert strong <= set(b.pt_idx[planted].tolist()) and strong
    assert any("no cofactors" in m for m in r.warnings)


# ---------------------------------------------------------------------------------------------
# one wild observation


def test_one_observation_far_off_is_a_gross_error_not_a_datum_defect():
    b = make_block(BlockOptions(seed=0, n_strips=2, images_per_strip=5, tie_points_per_image=50))
    xy = np.array(b.xy_photo)
    xy[5, 0] += 1e5 * b.options.pixel_size_mm  # 100,000 px
    start = b.with_(xy_photo=xy).perturbed(seed=1)
    r = adjust(start, on_divergence="return")
    assert not r.converged and r.status.startswith("diverged"), r.status
    assert "datum defect" not in r.status
    assert re.search(r"observation 5 \(image 's000_0000', point \d+\) is 1.001e\+05 px off", r.status), r.status
    assert r.exterior_std is None and r.outliers == ()
    with pytest.raises(AdjustmentError, match=r"diverged: .*observation 5 .*a gross error") as info:
        adjust(start)
    assert info.value.result is not None and not info.value.result.converged


# ---------------------------------------------------------------------------------------------
# options that must be refused


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(fixed_cameras=[0.7]), TypeError, r"fixed_cameras must be integer camera indices, got \[0.7\]"),
        (dict(fixed_cameras=0), TypeError, r"fixed_cameras must be a sequence of integer camera indices, got 0"),
        (dict(initial_lambda=-1), ValueError, r"initial_lambda must be a finite number >= 0, got -1"),
        (dict(ftol=float("nan")), ValueError, r"ftol must be a finite number >= 0, got nan"),
    ],
)
def test_bad_options_are_refused_naming_the_value(kwargs, error, match):
    with pytest.raises(error, match=match):
        AdjustOptions(**kwargs)
    with pytest.raises(error, match=match):
        adjust(_block(seed=1), **kwargs)


@pytest.mark.parametrize("kw", [dict(), dict(gcp="fixed", fixed_cameras=[2, 5], camera_priors=False),
                                dict(interior=("f", "x0", "y0"), parametrisation="local")], ids=str)
def test_compiled_residual_cofactors_equal_numpy(kw):
    import dataclasses

    from conventions.adjustment import normal_equations as neq
    from conventions.adjustment.problem import build_problem
    from conventions.adjustment.reliability import residual_cofactors
    from conventions.adjustment.results import covariance

    b = _block("aerial", seed=5, tie_points_per_image=40)
    problem = build_problem(b, AdjustOptions(backend="numpy", **kw))
    state = problem.start
    evaluation = problem.evaluate(state)
    lin = problem.linearise(state, evaluation)
    eq = neq.normal_equations(problem, lin)
    V_inv, _ = neq.inverse_3x3(eq.V)
    S_inv = _s_inverse_blocks(problem, eq, V_inv)
    compiled = dataclasses.replace(problem, options=dataclasses.replace(problem.options, backend="numba"))
    ref = residual_cofactors(problem, lin, eq, V_inv, S_inv)
    # the same inputs: the same arithmetic to rounding (q_vv = sigma^2 - J Q J^T, whose four terms
    # cancel: to 1e-9 of sigma^2)
    np.testing.assert_allclose(residual_cofactors(compiled, lin, eq, V_inv, S_inv), ref, rtol=0,
                               atol=1e-9 * b.sigma_xy**2)
    # the whole path (each backend's own S and its inverse; self-calibration makes S ill-conditioned)
    whole = covariance(problem, state, evaluation).q_vv
    np.testing.assert_allclose(covariance(compiled, state, evaluation).q_vv, whole, rtol=0, atol=1e-8 * b.sigma_xy**2)


def _s_inverse_blocks(problem, eq, V_inv):
    """The blocks of S^-1 on the pattern of S, from a dense inverse (the reference)."""
    from conventions.adjustment import normal_equations as neq

    S, _ = neq.reduced_system(problem, eq, eq.U, V_inv)
    S_inv = np.linalg.inv(S.toarray())
    st, nc = problem.sparsity, problem.nc
    return np.stack([S_inv[r * nc:(r + 1) * nc, c * nc:(c + 1) * nc] for r, c in zip(st.block_row, st.block_col)])
