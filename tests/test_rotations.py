"""The rotation registry: properties over every entry, textbook forms, independent libraries."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation as ScipyRotation

from conventions import rotations as rot

ALL = rot.names()


def random_params(name: str, rng: np.random.Generator, n: int) -> np.ndarray:
    s = rot.get(name)
    if name == "quaternion":
        q = rng.normal(size=(n, 4))
        return q / np.linalg.norm(q, axis=1, keepdims=True)
    if name in ("phi-omega-kappa", "omega-phi-kappa"):
        return np.stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)], 1)
    if name == "cayley":
        return rng.uniform(-2, 2, (n, 3))
    return rng.uniform(-1, 1, (n, s.n_params)) * rng.uniform(0, 3.0, (n, 1))


def test_registry_lists_the_required_systems():
    for name in ("phi-omega-kappa", "omega-phi-kappa", "axis-angle", "quaternion", "cayley"):
        assert name in ALL


@pytest.mark.parametrize("name", ALL)
def test_matrix_is_a_proper_rotation_and_round_trips(name):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    p = random_params(name, rng, 200)
    s = rot.get(name)
    R = s.matrix(p)
    assert R.shape == (200, 3, 3)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    R2 = s.matrix(s.from_matrix(R))
    np.testing.assert_allclose(R2, R, atol=1e-14, err_msg=name)


@pytest.mark.parametrize("name", ALL)
def test_batching_over_leading_dimensions(name):
    rng = np.random.default_rng(7)
    p = random_params(name, rng, 12).reshape(3, 4, -1)
    s = rot.get(name)
    R = s.matrix(p)
    assert R.shape == (3, 4, 3, 3)
    np.testing.assert_array_equal(R[1, 2], s.matrix(p[1, 2]))
    assert s.d_matrix(p).shape == (3, 4, s.n_params, 3, 3)
    assert s.from_matrix(R).shape == p.shape


@pytest.mark.parametrize("name", ALL)
def test_d_matrix_against_central_differences(name):
    # h = 1e-6: truncation ~ h^2 |R'''| ~ 1e-12, rounding ~ eps / h ~ 1e-10
    rng = np.random.default_rng(11)
    s = rot.get(name)
    p = random_params(name, rng, 50)
    D = s.d_matrix(p)
    h = 1e-6
    for i in range(s.n_params):
        e = np.zeros(s.n_params)
        e[i] = h
        fd = (s.matrix(p + e) - s.matrix(p - e)) / (2 * h)
        np.testing.assert_allclose(D[:, i], fd, atol=3e-9, err_msg=f"{name} d/d{s.params[i]}")


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(ALL), st.integers(0, 2**31 - 1))
def test_property_round_trip_orthonormal_determinant(name, seed):
    rng = np.random.default_rng(seed)
    s = rot.get(name)
    p = random_params(name, rng, 1)[0]
    R = s.matrix(p)
    assert abs(np.linalg.det(R) - 1) < 1e-13
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-13
    assert np.abs(s.matrix(s.from_matrix(R)) - R).max() < 1e-13
    # every system describes the same R: convert through all others and back
    for other in ALL:
        if other == "cayley" and rot.get("quaternion").from_matrix(R)[0] < 1e-2:
            # Cayley is singular at 180 degrees (tested by name below); its conditioning grows as
            # 1 + |g|^2 with |g| = tan(theta/2), so the 1e-12 bound holds only for |g| < 100
            continue
        q = rot.convert(p, name, other)
        assert np.abs(rot.get(other).matrix(q) - R).max() < 1e-12, (name, other, seed)


# -- textbook forms (independent of the code's composition of elementary rotations) ---------


def test_phi_omega_kappa_matches_wang_zhizhuo_a1_to_c3():
    # Wang Zhizhuo, Principles of Photogrammetry; printed as R^T in the seed paper (eq after 10)
    rng = np.random.default_rng(3)
    for phi, om, ka in rng.uniform(-1.2, 1.2, (20, 3)):
        c, s = np.cos, np.sin
        R = np.array([
            [c(phi) * c(ka) - s(phi) * s(om) * s(ka), -c(phi) * s(ka) - s(phi) * s(om) * c(ka), -s(phi) * c(om)],
            [c(om) * s(ka), c(om) * c(ka), -s(om)],
            [s(phi) * c(ka) + c(phi) * s(om) * s(ka), -s(phi) * s(ka) + c(phi) * s(om) * c(ka), c(phi) * c(om)],
        ])
        np.testing.assert_allclose(rot.matrix("phi-omega-kappa", [phi, om, ka]), R, atol=1e-15)


def test_omega_phi_kappa_matches_wolf_dewitt_orientation_matrix():
    # Wolf & Dewitt, Elements of Photogrammetry, the orientation matrix M (object -> image) = R^T
    rng = np.random.default_rng(4)
    for om, phi, ka in rng.uniform(-1.2, 1.2, (20, 3)):
        c, s = np.cos, np.sin
        M = np.array([
            [c(phi) * c(ka), s(om) * s(phi) * c(ka) + c(om) * s(ka), -c(om) * s(phi) * c(ka) + s(om) * s(ka)],
            [-c(phi) * s(ka), -s(om) * s(phi) * s(ka) + c(om) * c(ka), c(om) * s(phi) * s(ka) + s(om) * c(ka)],
            [s(phi), -s(om) * c(phi), c(om) * c(phi)],
        ])
        np.testing.assert_allclose(rot.matrix("omega-phi-kappa", [om, phi, ka]).T, M, atol=1e-15)


def test_phi_has_opposite_sign_at_small_angles_in_the_two_systems():
    # CONVENTIONS.md: a3 = -sin(phi) cos(omega) (phi-omega-kappa), r13 = +sin(phi) (omega-phi-kappa)
    phi = 0.01
    assert rot.matrix("phi-omega-kappa", [phi, 0, 0])[0, 2] == pytest.approx(-np.sin(phi))
    assert rot.matrix("omega-phi-kappa", [0, phi, 0])[0, 2] == pytest.approx(np.sin(phi))
    # hence the same small tilt is phi in one system and -phi in the other
    p = rot.convert([phi, 0.0, 0.0], "phi-omega-kappa", "omega-phi-kappa")
    np.testing.assert_allclose(p, [0.0, -phi, 0.0], atol=1e-16)


def test_cayley_matches_the_textbook_closed_form():
    # R = 1/D [[1+a2-b2-c2, -2c-2ab, -2b+2ac], [2c-2ab, 1-a2+b2-c2, -2a-2bc], [2b+2ac, 2a-2bc, 1-a2-b2+c2]]
    rng = np.random.default_rng(5)
    for a, b, c in rng.uniform(-1.5, 1.5, (20, 3)):
        D = 1 + a * a + b * b + c * c
        R = np.array([
            [1 + a * a - b * b - c * c, -2 * c - 2 * a * b, -2 * b + 2 * a * c],
            [2 * c - 2 * a * b, 1 - a * a + b * b - c * c, -2 * a - 2 * b * c],
            [2 * b + 2 * a * c, 2 * a - 2 * b * c, 1 - a * a - b * b + c * c],
        ]) / D
        np.testing.assert_allclose(rot.matrix("cayley", [a, b, c]), R, atol=1e-15)


# -- independent libraries ------------------------------------------------------------------


def test_axis_angle_and_quaternion_agree_with_scipy():
    rng = np.random.default_rng(6)
    axes = rng.normal(size=(100, 3))
    rv = axes / np.linalg.norm(axes, axis=1, keepdims=True) * rng.uniform(0, 3.1, (100, 1))  # theta < pi
    np.testing.assert_allclose(rot.matrix("axis-angle", rv), ScipyRotation.from_rotvec(rv).as_matrix(), atol=1e-14)
    q_xyzw = ScipyRotation.from_rotvec(rv).as_quat()  # scipy stores x, y, z, w
    np.testing.assert_allclose(
        rot.matrix("quaternion", rot.quaternion_wxyz_from_xyzw(q_xyzw)), ScipyRotation.from_quat(q_xyzw).as_matrix(), atol=1e-14
    )
    R = ScipyRotation.from_rotvec(rv).as_matrix()
    np.testing.assert_allclose(rot.from_matrix("axis-angle", R), rv, atol=1e-12)


def test_axis_angle_agrees_with_cv2_rodrigues():
    import cv2

    rng = np.random.default_rng(8)
    for r in rng.normal(size=(20, 3)):
        R_cv, _ = cv2.Rodrigues(r)
        np.testing.assert_allclose(rot.matrix("axis-angle", r), R_cv, atol=1e-15)


def test_axis_angle_near_zero_is_smooth():
    for theta in (0.0, 1e-12, 1e-8, 1e-4, 9.99e-3, 1.001e-2):
        r = np.array([0.3, -0.4, 0.5]) / np.linalg.norm([0.3, -0.4, 0.5]) * theta
        np.testing.assert_allclose(rot.matrix("axis-angle", r), ScipyRotation.from_rotvec(r).as_matrix(), atol=1e-16)
        np.testing.assert_allclose(rot.from_matrix("axis-angle", rot.matrix("axis-angle", r)), r, atol=1e-15)


# -- singular cases by name -----------------------------------------------------------------


@pytest.mark.parametrize("R, q", [
    (np.diag([1.0, -1.0, -1.0]), [0, 1, 0, 0]),  # the CV-frame nadir camera: 180 deg about x
    (np.diag([-1.0, 1.0, -1.0]), [0, 0, 1, 0]),
    (np.diag([-1.0, -1.0, 1.0]), [0, 0, 0, 1]),
])
def test_shepperd_is_exact_for_180_degree_rotations(R, q):
    got = rot.from_matrix("quaternion", R)
    assert np.all(np.isfinite(got))
    np.testing.assert_array_equal(got, q)
    np.testing.assert_allclose(rot.from_matrix("axis-angle", R), np.pi * np.array(q[1:]), atol=1e-15)


def test_quaternion_sign_is_canonical_and_minus_q_is_the_same_rotation():
    q = np.array([0.3, -0.5, 0.1, 0.8])
    q /= np.linalg.norm(q)
    np.testing.assert_allclose(rot.matrix("quaternion", q), rot.matrix("quaternion", -q), atol=1e-16)
    assert rot.from_matrix("quaternion", rot.matrix("quaternion", -q))[0] > 0


def test_unnormalised_quaternion_is_normalised_and_its_derivative_is_tangent():
    q = np.array([2.0, -1.0, 0.5, 0.3])
    np.testing.assert_allclose(rot.matrix("quaternion", q), rot.matrix("quaternion", q / np.linalg.norm(q)), atol=1e-15)
    D = rot.d_matrix("quaternion", q)
    np.testing.assert_allclose(np.einsum("i,iab->ab", q, D), 0.0, atol=1e-15)  # scaling q changes nothing


@pytest.mark.parametrize("system, angles, locked", [
    ("phi-omega-kappa", [0.3, np.pi / 2, 0.2], "omega"),
    ("phi-omega-kappa", [0.3, -np.pi / 2, 0.2], "omega"),
    ("omega-phi-kappa", [0.3, np.pi / 2, 0.2], "phi"),
    ("omega-phi-kappa", [-0.7, -np.pi / 2, 1.2], "phi"),
])
def test_gimbal_lock_raises_or_gives_the_documented_kappa_zero_result(system, angles, locked):
    R = rot.matrix(system, angles)
    with pytest.raises(rot.GimbalLockError, match=f"{locked} = \\+-90 deg"):
        rot.from_matrix(system, R)
    p = rot.from_matrix(system, R, gimbal_lock="kappa-zero")
    assert p[2] == 0.0
    np.testing.assert_allclose(rot.matrix(system, p), R, atol=1e-15)


def test_near_gimbal_lock_still_reproduces_the_matrix():
    for system in ("phi-omega-kappa", "omega-phi-kappa"):
        angles = [0.4, np.pi / 2 - 1e-9, -0.9]
        R = rot.matrix(system, angles)
        np.testing.assert_allclose(rot.matrix(system, rot.from_matrix(system, R)), R, atol=1e-15)


def test_kappa_wraps_with_atan2():
    # kappa beyond +-90 deg must come back as itself, not off by 180 deg (atan instead of atan2)
    for system in ("phi-omega-kappa", "omega-phi-kappa"):
        for kappa in (2.5, -2.5, np.pi - 1e-9, -np.pi + 1e-9):
            p = rot.from_matrix(system, rot.matrix(system, [0.1, 0.2, kappa]))
            assert p[2] == pytest.approx(kappa, abs=1e-12), (system, kappa)


def test_cayley_is_singular_at_180_degrees():
    with pytest.raises(ValueError, match="Cayley parameters are infinite for a 180-degree rotation"):
        rot.from_matrix("cayley", np.diag([1.0, -1.0, -1.0]))


# -- bad input --------------------------------------------------------------------------------


def test_unknown_system_names_the_known_ones():
    with pytest.raises(ValueError, match="unknown rotation system 'opk'.*phi-omega-kappa"):
        rot.get("opk")


def test_not_orthonormal_and_reflection_are_refused():
    with pytest.raises(ValueError, match="not orthonormal"):
        rot.from_matrix("quaternion", np.diag([1.0, 1.0, 1.1]))
    with pytest.raises(ValueError, match="determinant -1.0.*reflection"):
        rot.from_matrix("quaternion", np.diag([1.0, 1.0, -1.0]))


def test_nan_inf_and_shapes_are_refused_naming_the_value():
    with pytest.raises(ValueError, match="non-finite value nan at index \\(1,\\)"):
        rot.matrix("phi-omega-kappa", [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="non-finite value inf"):
        rot.from_matrix("axis-angle", np.full((3, 3), np.inf))
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., 3\), got shape \(4,\)"):
        rot.matrix("axis-angle", [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., 3, 3\)"):
        rot.from_matrix("axis-angle", np.eye(2))
    with pytest.raises(TypeError, match="must be an array of numbers"):
        rot.matrix("axis-angle", ["a", "b", "c"])
    with pytest.raises(ValueError, match="zero norm"):
        rot.matrix("quaternion", [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="gimbal_lock must be 'raise' or 'kappa-zero'"):
        rot.from_matrix("phi-omega-kappa", np.eye(3), gimbal_lock="ignore")


def test_register_refuses_duplicates():
    with pytest.raises(ValueError, match="already registered"):
        rot.register(rot.get("quaternion"))


def test_finite_check_names_the_bad_value_and_accepts_a_sum_that_overflows():
    from conventions._arrays import as_float_array

    big = np.full((4, 3), 1e308)  # finite values whose sum overflows: accepted
    assert as_float_array(big, "X", (3,)) is not None
    for bad, where in ((np.nan, (2, 1)), (np.inf, (0, 2)), (-np.inf, (3, 0))):
        a = np.ones((4, 3))
        a[where] = bad
        with pytest.raises(ValueError, match=rf"X contains a non-finite value {bad!r} at index \({where[0]}, {where[1]}\)"):
            as_float_array(a, "X", (3,))


# -- at the limits of float64 -----------------------------------------------------------------


def test_cayley_stays_orthonormal_near_180_degrees():
    """10,000 rotations 1e-12 to 1e-2 rad short of 180 degrees: tan(theta/2) up to ~1e12."""
    rng = np.random.default_rng(71)
    axis = rng.normal(size=(10_000, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    theta = np.pi - 10.0 ** rng.uniform(-12, -2, 10_000)
    g = np.tan(theta / 2)[:, None] * axis  # (a, -b, c) = tan(theta / 2) * axis
    R = rot.matrix("cayley", np.c_[g[:, 0], -g[:, 1], g[:, 2]])
    dev = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(1, 2))
    assert dev.max() < 1e-12, dev.max()
    want = ScipyRotation.from_rotvec(2 * np.arctan(np.linalg.norm(g, axis=1))[:, None] * axis).as_matrix()
    assert np.abs(R - want).max() < 1e-12


def test_cayley_camera_near_180_degrees_converts_to_opencv():
    from conventions import Camera, Exterior, Interior, to_opencv

    ext = Exterior((0.0, 0.0, 0.0), (0.0, -1e8, 1e8), "cayley")
    K, dist, rvec, tvec = to_opencv(Camera(Interior(10.0, pixel_size=0.01, width=100, height=80), ext))
    assert np.isfinite(rvec).all() and np.abs(ext.R.T @ ext.R - np.eye(3)).max() < 1e-15


@pytest.mark.parametrize("scale", [1e155, 1e-200, 1e300])
def test_quaternion_of_any_finite_scale_is_the_same_rotation(scale):
    q = np.array([0.3, -0.5, 0.7, 0.2])
    s = rot.get("quaternion")
    np.testing.assert_allclose(s.matrix(scale * q), s.matrix(q), rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.d_matrix(scale * q) * scale, s.d_matrix(q), rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(s.matrix([scale, 0.0, 0.0, 0.0]), np.eye(3))


def test_zero_quaternion_is_refused():
    with pytest.raises(ValueError, match="quaternion has zero norm"):
        rot.matrix("quaternion", [0.0, 0.0, 0.0, 0.0])


def test_a_float32_rotation_matrix_is_refused_naming_its_dtype():
    R = rot.matrix("phi-omega-kappa", [0.1, 0.2, 0.3]).astype(np.float32)
    with pytest.raises(ValueError, match=r"R is not orthonormal: .*given as float32, whose rounding alone \(eps 1.2e-07\)"):
        rot.check_rotation_matrix(R)
    rot.check_rotation_matrix(R.astype(np.float64) @ np.eye(3), tol=1e-6)  # the same values pass a float32-sized tolerance


@pytest.mark.parametrize("name", ["phi-omega-kappa", "omega-phi-kappa"])
def test_euler_matrix_is_the_product_of_its_elementary_rotations_entry_for_entry(name):
    """The factors evaluated at once (one cos / sin call) equal the three rotations written out."""
    rng = np.random.default_rng(81)
    p = rng.uniform(-3, 3, (50, 3))
    if name == "phi-omega-kappa":
        want = rot.ry(-p[:, 0]) @ rot.rx(p[:, 1]) @ rot.rz(p[:, 2])
    else:
        want = rot.rx(p[:, 0]) @ rot.ry(p[:, 1]) @ rot.rz(p[:, 2])
    np.testing.assert_array_equal(rot.matrix(name, p), want)
    c, s = np.cos(0.3), np.sin(0.3)
    np.testing.assert_array_equal(rot.rx(0.3), [[1, 0, 0], [0, c, -s], [0, s, c]])
    np.testing.assert_array_equal(rot.ry(0.3), [[c, 0, s], [0, 1, 0], [-s, 0, c]])
    np.testing.assert_array_equal(rot.rz(0.3), [[c, -s, 0], [s, c, 0], [0, 0, 1]])
