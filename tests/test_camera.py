"""Interior / Exterior / Camera: collinearity, pixel frames, validation."""

from __future__ import annotations

import numpy as np
import pytest

from conventions import BehindCameraError, Camera, Exterior, Interior, rotations


def aerial():
    i = Interior(100.5, x0=0.12, y0=-0.08, pixel_size=0.0046, width=11608, height=8708)
    e = Exterior((500_120.0, 4_000_340.0, 1500.0), (0.02, -0.03, 0.7), "phi-omega-kappa")
    return Camera(i, e)


def test_collinearity_written_out_with_a1_to_c3():
    # x = x0 - f (a1 dX + b1 dY + c1 dZ) / (a3 dX + b3 dY + c3 dZ), R = [[a1 a2 a3], [b1 b2 b3], [c1 c2 c3]]
    cam = aerial()
    (a1, a2, a3), (b1, b2, b3), (c1, c2, c3) = cam.R
    rng = np.random.default_rng(1)
    X = np.c_[rng.uniform(-400, 400, (30, 2)) + cam.position[:2], rng.uniform(0, 80, 30)]
    dX, dY, dZ = (X - cam.position).T
    den = a3 * dX + b3 * dY + c3 * dZ
    x = cam.interior.x0 - cam.interior.f * (a1 * dX + b1 * dY + c1 * dZ) / den
    y = cam.interior.y0 - cam.interior.f * (a2 * dX + b2 * dY + c2 * dZ) / den
    np.testing.assert_allclose(cam.project(X), np.c_[x, y], rtol=0, atol=1e-12)
    assert np.all(den < 0)  # lambda = Zbar is negative for visible points (CONVENTIONS.md)


def test_nadir_camera_sees_the_ground_point_below_it_at_the_principal_point():
    i = Interior(50.0, x0=0.3, y0=-0.2)
    cam = Camera(i, Exterior((10.0, 20.0, 1000.0), (0.0, 0.0, 0.0)))
    np.testing.assert_allclose(cam.project([[10.0, 20.0, 0.0]]), [[0.3, -0.2]], atol=1e-15)
    # a point east of nadir (world +X) images at +x; north (world +Y) at +y: image x right, y up
    xy = cam.project([[20.0, 20.0, 0.0], [10.0, 30.0, 0.0]]) - [0.3, -0.2]
    assert xy[0, 0] == pytest.approx(0.5) and xy[1, 1] == pytest.approx(0.5)


def test_projection_does_not_depend_on_the_rotation_system():
    cam = aerial()
    X = np.array([[500_100.0, 4_000_300.0, 12.0], [500_200.0, 4_000_400.0, -3.0]])
    for system in rotations.names():
        np.testing.assert_allclose(cam.in_system(system).project(X), cam.project(X), atol=1e-11, err_msg=system)


def test_pixel_conventions_differ_by_half_a_pixel():
    i = aerial().interior
    xy = np.array([[1.0, 2.0], [-20.0, 15.0]])
    np.testing.assert_allclose(i.photo_to_pixel(xy, "colmap") - i.photo_to_pixel(xy, "opencv"), 0.5, atol=1e-12)
    for conv in ("opencv", "colmap"):
        np.testing.assert_allclose(i.pixel_to_photo(i.photo_to_pixel(xy, conv), conv), xy, atol=1e-13)


def test_principal_point_formulas_of_conventions_md():
    i = Interior(8.8, x0=-0.031, y0=0.017, pixel_size=0.0024, width=4001, height=3001)
    cx, cy = i.principal_point_pixel("opencv")
    assert cx == pytest.approx((4001 - 1) / 2 + -0.031 / 0.0024, abs=1e-12)
    assert cy == pytest.approx((3001 - 1) / 2 - 0.017 / 0.0024, abs=1e-12)
    cx, cy = i.principal_point_pixel("colmap")
    assert cx == pytest.approx(4001 / 2 + -0.031 / 0.0024, abs=1e-12)
    assert cy == pytest.approx(3001 / 2 - 0.017 / 0.0024, abs=1e-12)
    # the sensor centre (photo origin) is the image centre: (W-1)/2 in OpenCV pixels
    np.testing.assert_allclose(i.photo_to_pixel([0.0, 0.0], "opencv"), [2000.0, 1500.0])
    np.testing.assert_allclose(i.K("colmap"), [[8.8 / 0.0024, 0, cx], [0, 8.8 / 0.0024, cy], [0, 0, 1]])


def test_points_behind_or_on_the_principal_plane_are_reported():
    cam = Camera(Interior(50.0), Exterior((0.0, 0.0, 100.0), (0.0, 0.0, 0.0)))
    with pytest.raises(BehindCameraError, match=r"2 object point\(s\) are behind the camera.*index \[1, 2\]"):
        cam.project([[0.0, 0.0, 0.0], [0.0, 0.0, 200.0], [5.0, 0.0, 100.0]])


@pytest.mark.parametrize("kwargs, exc, msg", [
    (dict(f=0.0), ValueError, r"principal distance f \(mm\) must be > 0, got 0.0"),
    (dict(f=-5.0), ValueError, "must be > 0, got -5.0"),
    (dict(f=float("nan")), ValueError, "must be finite, got nan"),
    (dict(f="100"), TypeError, "must be a real number, got '100'"),
    (dict(f=100.0, x0=float("inf")), ValueError, r"principal point x0 \(mm\) must be finite"),
    (dict(f=100.0, pixel_size=0.0), ValueError, r"pixel_size \(mm/px\) must be > 0, got 0.0"),
    (dict(f=100.0, pixel_size=-0.004), ValueError, "must be > 0, got -0.004"),
    (dict(f=100.0, width=0), ValueError, "width must be > 0 pixels"),
    (dict(f=100.0, height=10.5), TypeError, "height must be a whole number of pixels, got 10.5"),
])
def test_interior_validation_names_the_bad_value(kwargs, exc, msg):
    with pytest.raises(exc, match=msg):
        Interior(**kwargs)


def test_exterior_validation_names_the_bad_value():
    with pytest.raises(ValueError, match="unknown rotation system 'opk'"):
        Exterior((0, 0, 0), (0, 0, 0), "opk")
    with pytest.raises(ValueError, match=r"position \(Xs, Ys, Zs\) contains a non-finite value nan"):
        Exterior((0, np.nan, 0), (0, 0, 0))
    with pytest.raises(ValueError, match=r"rotation of quaternion must have shape \(4,\)|shape \(\.\.\., 4\)"):
        Exterior((0, 0, 0), (0, 0, 0), "quaternion")
    with pytest.raises(TypeError, match="interior must be an Interior"):
        Camera("not an interior", Exterior((0, 0, 0), (0, 0, 0)))


def test_pixels_need_pitch_and_size():
    with pytest.raises(ValueError, match="pixel coordinates need the interior's pixel_size, width, height"):
        Interior(100.0).photo_to_pixel([0.0, 0.0])
    with pytest.raises(ValueError, match="unknown pixel convention 'matlab'"):
        aerial().interior.photo_to_pixel([0.0, 0.0], "matlab")


def test_user_input_is_not_modified_and_exterior_is_immutable():
    pos = np.array([1.0, 2.0, 3.0])
    e = Exterior(pos, np.array([0.1, 0.2, 0.3]))
    pos[0] = 99.0
    assert e.position[0] == 1.0
    with pytest.raises(ValueError, match="read-only"):
        e.position[1] = 5.0


def test_a_point_a_rounding_error_off_the_principal_plane_is_refused():
    cam = Camera(Interior(100.0), Exterior((0.0, 0.0, 1000.0), (0.0, 0.0, 0.0)))
    X = np.array([[500.0, 0.0, 1000.0 - 1e-13], [0.0, 0.0, 0.0]])  # Zbar = -1e-13 at 500 m
    with pytest.raises(BehindCameraError, match=r"1 object point\(s\) are behind the camera or on its principal plane .*index \[0\]"):
        cam.project(X)
    np.testing.assert_allclose(cam.project(X[1:]), [[0.0, 0.0]], atol=1e-15)  # the nadir point is fine
