"""The compiled rotation twins (conventions.kernels.rotations) against the rotation registry.

For every system the kernel evaluates: the matrix and its derivative against the registry's
``matrix`` / ``d_matrix``, and ``from_matrix`` against the registry's, on random parameters and on
the near-singular ones by name (Euler angles at and next to gimbal lock, rotation vectors at 0, at
the series branch of the axis-angle formula and near 180 degrees, large Cayley parameters).

Tolerances: both sides evaluate the same closed forms in float64, in another order of operations:
a few ulp of entries of size <= 1 (R, dR, and angles from arctan2 of entries of size ~1); the
derivative of the opencv / axis-angle family divides by theta ~ 1e-2 at the series branch, which
amplifies its rounding ten-fold (hence 5e-15 there too, as in tests/test_resection_fast.py). A
Cayley matrix formed with ``(I - S)^-1`` carries rounding amplified by the condition number
``sqrt(1 + |p|^2)`` of ``I - S``: the bound for large parameters scales with ``|p|``.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from conventions import rotations
from conventions.kernels import rotations as KR

KERNEL_SYSTEMS = sorted(KR.SYSTEM_CODES)
OUTPUT_SYSTEMS = KERNEL_SYSTEMS + ["quaternion"]


def _rng(*key) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32("/".join(map(str, key)).encode()))


def _near_singular(name: str) -> np.ndarray:
    """Parameters at and next to each system's singular or branch points (rows)."""
    lock = np.pi / 2
    if name in ("phi-omega-kappa", "omega-phi-kappa"):
        rows = []
        for second in (lock, -lock, lock - 1e-9, lock + 1e-9, -lock + 1e-12, lock - 1e-5):
            rows += [[0.3, second, -0.7], [-2.9, second, 3.1], [0.0, second, 0.0]]
        return np.array(rows)
    if name == "cayley":  # 180 degrees is at infinity: large parameters, and zero
        return np.array([[0.0, 0.0, 0.0], [1e3, 0.0, 0.0], [0.0, -1e6, 0.0], [3e2, -4e2, 5e2], [1e-12, 0.0, 0.0]])
    # rotation vectors: zero, tiny, either side of the series branch at theta = 1e-2, near 180 degrees
    axis = np.array([0.48, -0.6, 0.64])
    thetas = [0.0, 1e-300, 1e-12, 1e-8, 1e-2 - 1e-12, 1e-2, 1e-2 + 1e-12, np.pi - 1e-9, np.pi, np.pi + 1e-9,
              2 * np.pi - 1e-7]
    return np.array([t * axis for t in thetas] + [[np.pi, 0.0, 0.0], [0.0, 0.0, -np.pi]])


@pytest.mark.parametrize("name", KERNEL_SYSTEMS)
@pytest.mark.parametrize("kind", ["random", "near-singular"])
def test_compiled_matrix_and_derivative_match_registry(name, kind):
    sys_ = rotations.get(name)
    code = KR.SYSTEM_CODES[name]
    params = _rng("twin", name).uniform(-3.0, 3.0, (300, 3)) if kind == "random" else _near_singular(name)
    for p in params:
        R, D = np.empty((3, 3)), np.empty((3, 3, 3))
        KR.rotation(code, np.ascontiguousarray(p), R, D)
        # a Cayley form through (I - S)^-1 has rounding growing with cond(I - S) = sqrt(1 + |p|^2)
        scale = max(1.0, float(np.linalg.norm(p))) if name == "cayley" else 1.0
        np.testing.assert_allclose(R, sys_.matrix(p), rtol=0, atol=2e-15 * scale, err_msg=f"{name} {p.tolist()}")
        np.testing.assert_allclose(D, sys_.d_matrix(p), rtol=0, atol=5e-15 * scale, err_msg=f"{name} {p.tolist()}")


def _matrices(name: str, kind: str) -> np.ndarray:
    quat = rotations.get("quaternion")
    if kind == "random":
        return quat.matrix(_rng("from", name).normal(size=(300, 4)))
    # near-singular matrices: identity and near it, 180 degrees about the axes and a diagonal,
    # and each Euler system at and next to its gimbal lock
    q = [[1, 0, 0, 0], [1, 1e-9, 0, 0], [1, 0, -1e-13, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 1, 1, 1],
         [1e-9, 0.6, 0.8, 0.0]]
    Rs = [quat.matrix(np.array(r, dtype=float)) for r in q]
    for euler in ("phi-omega-kappa", "omega-phi-kappa"):
        Rs += [rotations.get(euler).matrix(p) for p in _near_singular(euler)]
    return np.array(Rs)


@pytest.mark.parametrize("name", OUTPUT_SYSTEMS)
@pytest.mark.parametrize("kind", ["random", "near-singular"])
def test_compiled_from_matrix_matches_registry(name, kind):
    sys_ = rotations.get(name)
    code = KR.output_code(name)
    Rs = _matrices(name, kind)
    if name == "cayley":  # finite Cayley parameters only (180 degrees is tested by name elsewhere)
        Rs = Rs[rotations.get("quaternion").from_matrix(Rs)[:, 0] > 1e-3]
    kw = {"gimbal_lock": "kappa-zero"} if "kappa" in name else {}
    expect = sys_.from_matrix(Rs, **kw)
    for R, e in zip(Rs, expect):
        out = np.zeros(4)
        assert KR.from_matrix(code, np.ascontiguousarray(R), out), (name, R)
        d = out[:e.size] - e
        if "kappa" in name:  # angles: +pi and -pi are one angle
            d = (d + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(d, 0.0, rtol=0, atol=1e-13, err_msg=f"{name} {R.tolist()}")
        # and the parameters give the matrix back (what the solver relies on); within the gimbal-lock
        # tolerance the kappa-zero angles drop terms of size cos(omega) < GIMBAL_LOCK_TOL
        back = 1e-13 + (rotations.GIMBAL_LOCK_TOL if "kappa" in name else 0.0)
        np.testing.assert_allclose(sys_.matrix(out[:e.size]), R, rtol=0, atol=back, err_msg=f"{name} {R.tolist()}")


def test_every_kernel_system_is_a_registered_entry():
    # the kernel's table names registry entries, by identity; a system outside it is not taken
    for name in KR.SYSTEM_CODES:
        assert KR.system_code(name) == KR.SYSTEM_CODES[name]
        assert KR.output_code(name) == KR.SYSTEM_CODES[name]
    assert KR.output_code("quaternion") == KR.OUT_QUATERNION and KR.system_code("quaternion") is None
    assert KR.system_code(rotations.right_perturbation(np.eye(3))) is None
