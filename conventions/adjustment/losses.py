"""Robust losses ``rho(s)`` of a squared normalised residual ``s = |v|^2 / sigma^2`` (Ceres' set).

The adjustment's cost is ``0.5 * sum rho(s)``; ``rho'(s)`` re-weights each observation in the
iteratively re-weighted least squares. ``scale`` is the knee in units of sigma.
"""

from __future__ import annotations

import numpy as np

LOSSES = ("trivial", "huber", "cauchy", "soft_l1")


def loss(s: np.ndarray, kind: str, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``rho(s)`` and ``rho'(s)`` of squared normalised residuals ``s`` (K,), for ``kind`` in LOSSES."""
    if kind == "trivial":
        return s, np.ones_like(s)
    c2 = scale * scale
    if kind == "huber":
        r = np.sqrt(s)
        big = s > c2
        return np.where(big, 2.0 * scale * r - c2, s), np.where(big, scale / np.maximum(r, 1e-300), 1.0)
    if kind == "cauchy":
        return c2 * np.log1p(s / c2), 1.0 / (1.0 + s / c2)
    if kind == "soft_l1":
        t = np.sqrt(1.0 + s / c2)
        return 2.0 * c2 * (t - 1.0), 1.0 / t
    raise ValueError(f"loss must be one of {LOSSES}, got {kind!r}")
