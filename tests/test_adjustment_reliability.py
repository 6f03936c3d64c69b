"""Reliability of the bundle adjustment: the robust losses' stopping rule, the variance-factor test
and Baarda's data snooping (checked against a dense inverse of the full normal equations), the
diagnosis of a single wild observation, and the options that must be refused."""

from __future__ import annotations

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
