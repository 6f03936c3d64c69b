"""Property tests of every registered rotation system, near-singular regions included.

Each property is parametrised over :func:`conventions.rotations.names`, so a newly registered
system is covered without editing this file. Parameters come from three sources:

- a random rotation (a random quaternion) expressed in the system through ``from_matrix``;
- raw parameter vectors, angles up to about +-2 pi;
- the system's known near-singular regions: gimbal lock within 1e-6 rad and angles within 1e-9
  of +-pi (Euler systems), rotations within 1e-6 rad of 180 degrees and tiny vectors (rotation
  vectors), tan(theta / 2) up to 1e12 (Cayley near 180 degrees), quaternion scales 1e-200 to
  1e200 and w near 0.

Properties: ``matrix`` is orthonormal with determinant 1 to 1e-12; ``matrix(from_matrix(R))`` is
``R``; ``d_matrix`` agrees with central differences (step sized so that R moves by ~1e-6);
batched calls equal one call per element.

Profiles (registered in ``tests/conftest.py``): ``ci`` by default (120 examples per property and
system), ``deep`` with at least 10,000::

    CONVENTIONS_HYPOTHESIS=deep .venv/bin/python -m pytest -q --hypothesis-show-statistics tests/test_properties_rotations.py
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from conventions import rotations as rot

ALL = rot.names()
EPS = np.finfo(np.float64).eps
#: Euler systems: index of the middle angle, whose +-90 degrees is the gimbal lock
EULER_MIDDLE = {"phi-omega-kappa": 1, "omega-phi-kappa": 1}
#: rotation-vector systems: |r| = theta, singular (a jump) at theta = pi
ROTATION_VECTORS = ("axis-angle", "opencv-rvec", "local-perturbation")
ORTHONORMAL_TOL = 1e-12


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    assume(n > 1e-3)
    return v / n


def floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vectors(n: int, lo: float = -1.0, hi: float = 1.0):
    return st.lists(floats(lo, hi), min_size=n, max_size=n).map(np.array)


@st.composite
def random_rotation(draw) -> np.ndarray:
    return rot.matrix("quaternion", unit(draw(vectors(4))))


def _near_pi(draw) -> float:
    return draw(st.sampled_from([-1.0, 1.0])) * np.pi + draw(floats(-1e-9, 1e-9))


@st.composite
def euler_near_singular(draw, name: str) -> np.ndarray:
    p = draw(vectors(3, -np.pi, np.pi))
    middle = EULER_MIDDLE[name]
    p[middle] = draw(st.sampled_from([-1.0, 1.0])) * np.pi / 2 + draw(floats(-1e-6, 1e-6))
    for k in range(3):  # the other angles, sometimes at +-pi
        if k != middle and draw(st.booleans()):
            p[k] = _near_pi(draw)
    if draw(st.booleans()):  # or every angle at +-pi, away from the lock
        p = np.array([_near_pi(draw) for _ in range(3)])
    return p


@st.composite
def rotation_vector_near_singular(draw) -> np.ndarray:
    axis = unit(draw(vectors(3)))
    if draw(st.booleans()):
        theta = np.pi + draw(floats(-1e-6, 1e-6))  # the jump at 180 degrees
    else:
        theta = 10.0 ** draw(floats(-300, -2))  # the series branch near 0
    return theta * axis


@st.composite
def quaternion_near_singular(draw) -> np.ndarray:
    q = unit(draw(vectors(4)))
    if draw(st.booleans()):
        q = np.r_[draw(floats(-1e-6, 1e-6)), unit(q[1:])]  # near 180 degrees: the sign of q is ambiguous
    return q * 10.0 ** draw(floats(-200, 200))


@st.composite
def cayley_near_singular(draw) -> np.ndarray:
    g = unit(draw(vectors(3))) * 10.0 ** draw(floats(2, 12))  # g = (a, -b, c) = tan(theta / 2) * axis
    return np.array([g[0], -g[1], g[2]])


NEAR_SINGULAR = {
    **{name: (lambda name=name: euler_near_singular(name)) for name in EULER_MIDDLE},
    **{name: rotation_vector_near_singular for name in ROTATION_VECTORS},
    "quaternion": quaternion_near_singular,
    "cayley": cayley_near_singular,
}


@st.composite
def params(draw, name: str) -> np.ndarray:
    """One parameter vector of ``name``, from a random rotation, raw, or near a singularity."""
    s = rot.get(name)
    kinds = ["rotation", "raw"] + (["singular", "singular"] if name in NEAR_SINGULAR else [])
    kind = draw(st.sampled_from(kinds))
    if kind == "rotation":
        try:
            p = s.from_matrix(draw(random_rotation()))
        except ValueError:  # GimbalLockError, or Cayley at 180 degrees: not a parameter vector
            assume(False)
    elif kind == "raw":
        p = draw(vectors(s.n_params, -7.0, 7.0))
        assume(np.abs(p).max() > 1e-3 or name != "quaternion")
    else:
        p = draw(NEAR_SINGULAR[name]())
    return np.asarray(p, dtype=np.float64)


def recover(system: rot.RotationSystem, R: np.ndarray):
    """``(params, tolerance)`` of ``from_matrix(R)``; at a gimbal lock, the documented kappa-zero
    parameters, exact only to the lock's |cos| (the lock test is |cos| < GIMBAL_LOCK_TOL)."""
    try:
        return system.from_matrix(R), 1e-12
    except rot.GimbalLockError:
        return system.from_matrix(R, gimbal_lock="kappa-zero"), 1e-12 + 4 * rot.GIMBAL_LOCK_TOL


# ------------------------------------------------------------------------------------------------
# properties


@pytest.mark.parametrize("name", ALL)
@given(data=st.data())
def test_matrix_is_orthonormal_with_determinant_one(name, data):
    s = rot.get(name)
    p = data.draw(params(name), label="p")
    R = s.matrix(p)
    assert np.isfinite(R).all(), p.tolist()
    assert np.abs(R.T @ R - np.eye(3)).max() <= ORTHONORMAL_TOL, p.tolist()
    assert abs(np.linalg.det(R) - 1.0) <= ORTHONORMAL_TOL, p.tolist()


@pytest.mark.parametrize("name", ALL)
@given(data=st.data())
def test_from_matrix_of_matrix_gives_the_same_rotation(name, data):
    s = rot.get(name)
    p = data.draw(params(name), label="p")
    R = s.matrix(p)
    try:
        back, tol = recover(s, R)
    except ValueError as err:  # only Cayley refuses, and only at 180 degrees (qw < 1e-12)
        assert name == "cayley" and "180-degree" in str(err), (p.tolist(), err)
        assert rot.from_matrix("quaternion", R)[0] < 1e-12
        return
    assert back.shape == (s.n_params,) and np.isfinite(back).all(), p.tolist()
    assert np.abs(s.matrix(back) - R).max() <= tol, p.tolist()


def _length_scale(D: np.ndarray, p: np.ndarray) -> float:
    """The parameters' length scale: |p| where R is homogeneous of degree 0 in p (quaternion:
    sum_i p_i dR/dp_i = 0, and dR/dp shrinks as 1/|p|), else max(|p|, 1) (angles, Cayley)."""
    big = np.abs(p).max()
    if big == 0:
        return 1.0
    direction = p / big  # norms and products without overflow at |p| ~ 1e200 or underflow at 1e-300
    norm = float(big * np.linalg.norm(direction))
    euler = np.abs(np.tensordot(direction / np.linalg.norm(direction), D, axes=1)).max()
    if euler <= 1e-9 * np.abs(D).max():
        return norm
    return max(norm, 1.0)


@pytest.mark.parametrize("name", ALL)
@given(data=st.data())
def test_d_matrix_against_central_differences(name, data):
    s = rot.get(name)
    p = data.draw(params(name), label="p")
    D = s.d_matrix(p)
    assert D.shape == (s.n_params, 3, 3) and np.isfinite(D).all(), p.tolist()
    # the step h = 1e-6 L moves R by ~1e-6: rounding (~eps / 1e-6 relative) and truncation
    # (~h^2 times the third derivative, ~(1e-6)^2 relative) stay far below the tolerance
    L = _length_scale(D, p)
    for i in range(s.n_params):
        h = 1e-6 * L
        e = np.zeros(s.n_params)
        e[i] = h
        h_true = ((p + e) - (p - e))[i] / 2  # the step as represented in float64
        fd = (s.matrix(p + e) - s.matrix(p - e)) / (2 * h_true)
        scale = max(np.abs(D[i]).max(), np.abs(fd).max())
        tol = 1e-6 * scale + 20 * EPS / h_true + 10 * (h_true / L) ** 2 / L
        assert np.abs(fd - D[i]).max() <= tol, (p.tolist(), s.params[i], np.abs(fd - D[i]).max(), tol)


@pytest.mark.parametrize("name", ALL)
@given(data=st.data())
def test_batching_equals_one_call_per_element(name, data):
    s = rot.get(name)
    plist = data.draw(st.lists(params(name), min_size=1, max_size=6), label="params")
    P = np.stack(plist)
    R, D = s.matrix(P), s.d_matrix(P)
    assert R.shape == (len(P), 3, 3) and D.shape == (len(P), s.n_params, 3, 3)
    for k, p in enumerate(plist):
        np.testing.assert_allclose(R[k], s.matrix(p), rtol=0, atol=1e-15, err_msg=str(p.tolist()))
        d1 = s.d_matrix(p)
        np.testing.assert_allclose(D[k], d1, rtol=1e-14, atol=1e-15 * np.abs(d1).max(), err_msg=str(p.tolist()))
    # two leading dimensions
    R2 = s.matrix(P[None, :, :])
    np.testing.assert_allclose(R2[0], R, rtol=0, atol=1e-15)
    # from_matrix: the batch gives each element's answer, or refuses as one of them does
    singles, refused = [], None
    for k in range(len(P)):
        try:
            singles.append(s.from_matrix(R[k]))
        except ValueError as err:
            refused = type(err)
    if refused is not None:
        with pytest.raises(refused):
            s.from_matrix(R)
        return
    back = s.from_matrix(R)
    assert back.shape == P.shape
    np.testing.assert_allclose(back, np.stack(singles), rtol=1e-14, atol=1e-14)
