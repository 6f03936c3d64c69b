"""The pinhole model (no lens terms): the seed paper's collinearity, ``xy = (x0, y0) + f n``."""

from __future__ import annotations

import numpy as np

from .base import FRAME_PARAMS, FRAME_UNITS, InteriorModel, check_rays_and_params, frame_jacobian, register

__all__ = ["PINHOLE"]


def _project(n, params):
    n, p = check_rays_and_params(PINHOLE, n, params)
    return p[..., 1:3] + p[..., 0:1] * n


def _project_with_jac(n, params):
    n, p = check_rays_and_params(PINHOLE, n, params)
    dxy_dn = p[..., 0, None, None] * np.eye(2)
    return _project(n, p), dxy_dn, frame_jacobian(n)


def _unproject(xy_photo, params, **_):
    p = np.asarray(params, dtype=np.float64)
    return (np.asarray(xy_photo, dtype=np.float64) - p[..., 1:3]) / p[..., 0:1]


PINHOLE = register(InteriorModel(
    name="pinhole",
    params=FRAME_PARAMS,
    units=FRAME_UNITS,
    project_with_jac=_project_with_jac,
    unproject=_unproject,
    project_only=_project,
    description="collinearity without lens terms: x = x0 + f Xbar / (-Zbar), y = y0 + f Ybar / (-Zbar)",
    mappings={
        "opencv": "K = [[f/ps, 0, cx], [0, f/ps, cy], [0, 0, 1]], cx = W/2 + x0/ps - 0.5, cy = H/2 - y0/ps - 0.5; no distCoeffs",
        "colmap": "SIMPLE_PINHOLE (f/ps, cx, cy) with cx = W/2 + x0/ps, cy = H/2 - y0/ps (corner origin)",
        "gtsam": "Cal3_S2 (f/ps, f/ps, 0, cx, cy), OpenCV's pixel-centre origin",
    },
))
