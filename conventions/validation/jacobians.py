"""Jacobians section: the matrix-model Jacobian checked against six independent references.

For every camera of :func:`conventions.validation.conversions.default_cameras` (nadir, oblique,
terrestrial; a large aerial and a small odd-sized interior; local and UTM-sized coordinates) and
a grid of object points covering the frame at varied depths:

- ``complex_step_rel`` (every rotation system): complex-step derivatives
  ``Im f(p + i h e_k) / h`` (h = 1e-30, no subtractive cancellation) of a collinearity function
  written here with its own complex-safe rotation formulas (not the registry's), for every
  exterior parameter, every object coordinate and f, x0, y0;
- ``fd_central_rel`` (every system): central differences through the registry's ``matrix`` (the
  parametrisation a solver updates: additive steps on the parameters; the quaternion is
  renormalised by ``matrix``), step per parameter ``h = eps^(1/3) * scale`` (scale 1 for
  rotation parameters, the object distance for coordinates, f for interior), the effective step
  ``(p + h) - p`` used. UTM-sized coordinates cost nothing here: ``X - (Xs +- h)`` of close
  numbers is exact (Sterbenz), so the error stays ~ eps^(2/3);
- ``closed_form_rel``: phi-omega-kappa against Wang Zhizhuo's a11..a26, omega-phi-kappa against
  Wolf & Dewitt (``conventions.analytic``, written element by element);
- ``opencv_rel``: ``cv2.projectPoints`` jacobian (d/drvec, d/dtvec, d/df, d/dc) against the
  matrix model in the ``opencv-rvec`` system (the paper's claim: only dM/dparams changes), with
  the explicit chain rule for tvec = -R_cv C and mm -> px; ``opencv_chain_rel`` maps every
  other system's rotation columns to d/drvec by ``A_s G_s^+ G_rvec`` (G = vec dR/dparams);
- ``gtsam_rel``: ``PinholeCameraCal3_S2.project`` with Dpose (right perturbation, rotation
  first), Dpoint and Dcal against the ``local-perturbation`` system at R0 = R
  (``rotations.right_perturbation``), GTSAM's tangent w being ``delta = F w``;
- ``colmap_autodiff_rel`` / ``colmap_analytic_rel``: the Jacobian of COLMAP's reprojection
  cost as its Ceres bundle adjuster evaluates it (the ``pyceres.Problem`` of
  ``pycolmap.create_default_ceres_bundle_adjuster``, ``Problem.evaluate_jacobian``) against the
  ``quaternion`` system, mapped to the tangent of COLMAP's pose manifold (EigenQuaternion x
  Euclidean(3), Ceres' PlusJacobian) and to COLMAP pixels. pycolmap 4.2.1 has no
  ``pycolmap.cost_functions`` module; and in COLMAP 4.2 the plain ``ReprojErrorCostFunctor`` is
  swapped for a hand-written analytic cost, so Ceres' AUTOMATIC derivatives are reached through
  a rig image of a non-reference sensor (``RigReprojErrorConstantRigCostFunctor``, autodiff);
  the trivial-rig image gives COLMAP's analytic Jacobian (see :func:`colmap_blocks`).

Every value is ``max_rows |J - J_ref|_2 / |J_ref|_2`` over the rows (one per observation and
image axis) of the compared block, and every library gets ``X - origin`` with the camera
converted at that origin for UTM cases (the libraries compute ``R X + t``); ours gets raw
coordinates.
"""

from __future__ import annotations

import cv2
import gtsam
import numpy as np
import pycolmap
import pyceres

from .. import rotations as _rot
from ..adapters import F
from ..adapters.colmap import rigid3d
from ..adapters.gtsam import to_gtsam
from ..adapters.opencv import to_opencv
from ..analytic import omega_phi_kappa, phi_omega_kappa
from ..camera import Camera
from ..matrix_model import jacobians_batch
from . import Record
from .conversions import UTM_OFFSET, default_cameras, grid_points, nominal_distance

__all__ = [
    "SYSTEMS",
    "cases",
    "ours",
    "row_rel",
    "complex_step",
    "central_differences",
    "opencv_blocks",
    "gtsam_blocks",
    "colmap_blocks",
    "run",
]

SECTION = "jacobians"
#: systems checked (the registered ones; local-perturbation is used at R0 = the camera's R)
SYSTEMS = ("phi-omega-kappa", "omega-phi-kappa", "quaternion", "axis-angle", "cayley", "opencv-rvec", "local-perturbation")
EPS = np.finfo(np.float64).eps


# -- cases -------------------------------------------------------------------------------------


def cases(quick: bool = False):
    """``(case id, camera (phi-omega-kappa), X_world (N, 3), origin (3,))`` over the default cameras.

    Interiors with lens distortion are used without it (the matrix model is the undistorted
    collinearity of the paper); ``quick`` keeps 3 geometries of the first interior.
    """
    out = []
    first = None
    for case, cam in default_cameras("phi-omega-kappa"):
        interior_name = case.split("/")[1]
        first = first or interior_name
        if quick and (interior_name != first or case.split("/")[0] not in ("nadir", "oblique-60", "terrestrial-az123")):
            continue
        if cam.interior.distortion is not None:
            cam = Camera(cam.interior.with_(distortion=None), cam.exterior)
        n = (4, 3) if quick else (7, 5)
        X = grid_points(cam, nominal_distance(case), n)
        origin = UTM_OFFSET if case.endswith("/utm") else np.zeros(3)
        out.append((case, cam, X, origin))
    return out


def _params(camera: Camera, system: str) -> tuple[object, np.ndarray]:
    """(system object, parameters) of the camera's rotation in ``system``."""
    if system == "local-perturbation":
        return _rot.right_perturbation(camera.R), np.zeros(3)
    return _rot.get(system), _rot.get(system).from_matrix(camera.R)


def ours(camera: Camera, X, system: str, *, with_interior: bool = True):
    """Matrix-model ``(xy, A, B[, Ci])`` of ``camera`` with its rotation expressed in ``system``."""
    sys_, p = _params(camera, system)
    i = camera.interior
    n = X.shape[0]
    return jacobians_batch(i.f, camera.position[None], p[None], sys_, X, np.zeros(n, dtype=np.intp), np.arange(n),
                           x0=i.x0, y0=i.y0, with_interior=with_interior)


def row_rel(J, J_ref) -> float:
    """``max_rows |J - J_ref| / |J_ref|`` over rows (all but the last axis flattened)."""
    J = np.asarray(J, dtype=np.float64)
    J_ref = np.asarray(J_ref, dtype=np.float64)
    if J.shape != J_ref.shape:
        raise ValueError(f"shapes differ: {J.shape} vs {J_ref.shape}")
    a = J.reshape(-1, J.shape[-1])
    b = J_ref.reshape(-1, J.shape[-1])
    nb = np.linalg.norm(b, axis=1)
    if np.any(nb == 0):
        raise ValueError("a reference row is identically zero; relative difference undefined")
    return float(np.max(np.linalg.norm(a - b, axis=1) / nb))


# -- complex step: an independent, complex-safe collinearity -----------------------------------


def _c_elem(a, axis):
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((3, 3), dtype=complex)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[axis, axis] = 1
    R[i, i] = c
    R[j, j] = c
    R[i, j] = -s
    R[j, i] = s
    return R


def _c_rodrigues(r):
    """exp([r]x) by Rodrigues' formula, analytic in r (series in theta^2 near 0)."""
    t2 = r @ r
    K = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]], dtype=complex)
    if abs(t2) < 1e-8:
        a = 1 - t2 / 6 + t2**2 / 120
        b = 0.5 - t2 / 24 + t2**2 / 720
    else:
        t = np.sqrt(t2)
        a = np.sin(t) / t
        b = (1 - np.cos(t)) / t2
    return np.eye(3) + a * K + b * (K @ K)


def _c_matrix(system: str, p, R0=None):
    """R (image -> object, PG) for complex parameters, from each system's defining formula."""
    if system == "phi-omega-kappa":  # Wang: R_phi = Ry(-phi)
        return _c_elem(-p[0], 1) @ _c_elem(p[1], 0) @ _c_elem(p[2], 2)
    if system == "omega-phi-kappa":  # Rx(omega) Ry(phi) Rz(kappa)
        return _c_elem(p[0], 0) @ _c_elem(p[1], 1) @ _c_elem(p[2], 2)
    if system == "quaternion":  # Hamilton, w first, normalised by q.q (analytic)
        w, x, y, z = p
        P = np.array([
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ])
        return P / (p @ p)
    if system == "axis-angle":
        return _c_rodrigues(p)
    if system == "cayley":  # R = (I + S)(I - S)^-1, S = [[0, -c, -b], [c, 0, -a], [b, a, 0]]
        a, b, c = p
        S = np.array([[0, -c, -b], [c, 0, -a], [b, a, 0]], dtype=complex)
        return (np.eye(3) + S) @ np.linalg.inv(np.eye(3) - S)
    if system == "opencv-rvec":  # R_cv = exp([r]x) = F R^T
        return _c_rodrigues(p).T @ F
    if system == "local-perturbation":
        return R0 @ _c_rodrigues(p)
    raise ValueError(f"no complex-safe formula for {system!r}")


def _c_project(f, x0, y0, Xs, R, X):
    d = X - Xs
    Xb = d @ R  # rows: R^T (X - Xs)
    return np.stack([x0 - f * Xb[:, 0] / Xb[:, 2], y0 - f * Xb[:, 1] / Xb[:, 2]], axis=-1)


def complex_step(camera: Camera, X, system: str, h: float = 1e-30):
    """Complex-step ``(A (N, 2, 3 + p), B (N, 2, 3), Ci (N, 2, 3))`` of the independent collinearity."""
    sys_, p = _params(camera, system)
    R0 = camera.R if system == "local-perturbation" else None
    i = camera.interior
    Xs = camera.position.astype(complex)
    X = np.asarray(X, dtype=np.float64)
    n, np_ = X.shape[0], p.size
    A = np.zeros((n, 2, 3 + np_))
    B = np.zeros((n, 2, 3))
    Ci = np.zeros((n, 2, 3))
    R = _c_matrix(system, p.astype(complex), R0)
    for k in range(3):
        e = np.zeros(3, dtype=complex)
        e[k] = 1j * h
        A[:, :, k] = _c_project(i.f, i.x0, i.y0, Xs + e, R, X).imag / h
        B[:, :, k] = _c_project(i.f, i.x0, i.y0, Xs, R, X + e).imag / h
    for k in range(np_):
        q = p.astype(complex)
        q[k] += 1j * h
        A[:, :, 3 + k] = _c_project(i.f, i.x0, i.y0, Xs, _c_matrix(system, q, R0), X).imag / h
    for k in range(3):
        fx = [complex(i.f), complex(i.x0), complex(i.y0)]
        fx[k] += 1j * h
        Ci[:, :, k] = _c_project(*fx, Xs, R, X).imag / h
    return A, B, Ci


# -- central differences through the registry ---------------------------------------------------


def _project(f, x0, y0, Xs, R, X):
    Xb = (X - Xs) @ R
    return np.stack([x0 - f * Xb[:, 0] / Xb[:, 2], y0 - f * Xb[:, 1] / Xb[:, 2]], axis=-1)


def central_differences(camera: Camera, X, system: str, distance: float):
    """Central differences ``(A, B, Ci)`` with ``h = eps^(1/3) * scale`` and the effective step."""
    sys_, p = _params(camera, system)
    i = camera.interior
    Xs = camera.position
    X = np.asarray(X, dtype=np.float64)
    R = sys_.matrix(p)
    h0 = EPS ** (1 / 3)

    def diff(fun, v, k, scale):
        vp, vm = v.copy(), v.copy()
        vp[k] = v[k] + h0 * scale
        vm[k] = v[k] - h0 * scale
        return (fun(vp) - fun(vm)) / (vp[k] - vm[k])

    n = X.shape[0]
    A = np.zeros((n, 2, 3 + p.size))
    B = np.zeros((n, 2, 3))
    Ci = np.zeros((n, 2, 3))
    for k in range(3):
        A[:, :, k] = diff(lambda v: _project(i.f, i.x0, i.y0, v, R, X), Xs.copy(), k, distance)
        B[:, :, k] = np.stack([
            diff(lambda v, j=j: _project(i.f, i.x0, i.y0, Xs, R, v[None]), X[j].copy(), k, distance)[0] for j in range(n)
        ])
    for k in range(p.size):
        A[:, :, 3 + k] = diff(lambda v: _project(i.f, i.x0, i.y0, Xs, sys_.matrix(v), X), p.astype(float).copy(), k, 1.0)
    fi = np.array([i.f, i.x0, i.y0])
    for k in range(3):
        Ci[:, :, k] = diff(lambda v: _project(v[0], v[1], v[2], Xs, R, X), fi.copy(), k, i.f)
    return A, B, Ci


# -- OpenCV ---------------------------------------------------------------------------------------


def _pixel_rows(J, pixel_size):
    """d(x, y) mm -> d(u, v) px: u = .. + x / ps, v = .. - y / ps."""
    return J * (np.array([1.0, -1.0]) / pixel_size)[:, None]


def opencv_blocks(camera: Camera, X, origin):
    """``(ours, cv2)``: d(u, v)/d(rvec, tvec, fx, fy, cx, cy), ``(N, 2, 10)`` each."""
    K, dist, rvec, tvec = to_opencv(camera, origin=origin)
    uv, J = cv2.projectPoints((X - origin).reshape(-1, 1, 3), rvec, tvec, K, dist)
    J_cv = J.reshape(-1, 2, J.shape[1])[:, :, :10]
    xy, A, B, Ci = ours(camera, X, "opencv-rvec")
    ps, f = camera.interior.pixel_size, camera.interior.f
    A_C, A_r = A[:, :, :3], A[:, :, 3:]
    R_cv = F @ camera.R.T
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    dR = _rot.get("opencv-rvec").d_matrix(rvec.reshape(3))  # dR/dr_i, R = R_cv^T F
    # C = -R_cv^T t, R_cv = F R^T  =>  dC/dr_i = -(F dR_i^T)^T t = -dR_i F t
    dC_dr = np.stack([-(dR[k] @ F) @ t for k in range(3)], axis=-1)
    J_ours = np.concatenate([
        A_r + A_C @ dC_dr,  # d/drvec at fixed tvec
        A_C @ (-R_cv.T),  # d/dtvec: C = -R_cv^T t
        np.zeros(xy.shape + (4,)),
    ], axis=-1)
    J_ours = _pixel_rows(J_ours, ps)
    # fx = f / ps: u - cx = fx X_cv / Z_cv  =>  du/dfx = (x - x0) / f = dx/df, dv/dfy = -dy/df
    J_ours[:, 0, 6] = Ci[:, 0, 0]
    J_ours[:, 1, 7] = -Ci[:, 1, 0]
    J_ours[:, 0, 8] = 1.0
    J_ours[:, 1, 9] = 1.0
    return J_ours, J_cv


def opencv_chain_blocks(camera: Camera, X, origin, system: str):
    """``(ours, cv2)`` d(u, v)/drvec, ours from ``system``'s A by the chain rule ``A_s G_s^+ G_rvec``."""
    K, dist, rvec, tvec = to_opencv(camera, origin=origin)
    _, J = cv2.projectPoints((X - origin).reshape(-1, 1, 3), rvec, tvec, K, dist)
    J_cv = J.reshape(-1, 2, J.shape[1])[:, :, :3]
    sys_, p = _params(camera, system)
    _, A, _ = ours(camera, X, system, with_interior=False)
    G_s = sys_.d_matrix(p).reshape(p.size, 9).T  # (9, p)
    G_r = _rot.get("opencv-rvec").d_matrix(rvec.reshape(3)).reshape(3, 9).T  # (9, 3)
    dp_dr = np.linalg.lstsq(G_s, G_r, rcond=None)[0]  # (p, 3): exact, both span the tangent of SO(3)
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    dR = _rot.get("opencv-rvec").d_matrix(rvec.reshape(3))
    dC_dr = np.stack([-(dR[k] @ F) @ t for k in range(3)], axis=-1)
    J_ours = A[:, :, 3:] @ dp_dr + A[:, :, :3] @ dC_dr
    return _pixel_rows(J_ours, camera.interior.pixel_size), J_cv


# -- GTSAM ----------------------------------------------------------------------------------------


def gtsam_blocks(camera: Camera, X, origin):
    """``(ours, gtsam)``: d(u, v)/d(w (3), v (3), point (3), fx, fy, s, u0, v0), ``(N, 2, 14)``."""
    pc = to_gtsam(camera, origin=origin)
    n = X.shape[0]
    J_g = np.zeros((n, 2, 14))
    for j, x in enumerate(X - origin):
        Dpose = np.zeros((2, 6), order="F")
        Dpoint = np.zeros((2, 3), order="F")
        Dcal = np.zeros((2, 5), order="F")
        pc.project(x, Dpose, Dpoint, Dcal)
        J_g[j] = np.concatenate([Dpose, Dpoint, Dcal], axis=1)
    xy, A, B, Ci = ours(camera, X, "local-perturbation")
    R_gt = camera.R @ F  # GTSAM's world_from_cam rotation
    J_o = np.zeros((n, 2, 14))
    J_o[:, :, 0:3] = A[:, :, 3:] @ F  # delta = F w
    J_o[:, :, 3:6] = A[:, :, :3] @ R_gt  # retract: C + R_gt v (first order, Expmap or Cayley)
    J_o[:, :, 6:9] = B
    J_o = _pixel_rows(J_o, camera.interior.pixel_size)
    f = camera.interior.f
    J_o[:, 0, 9] = Ci[:, 0, 0]  # du/dfx = (x - x0)/f
    J_o[:, 1, 10] = -Ci[:, 1, 0]  # dv/dfy = -(y - y0)/f
    J_o[:, 0, 11] = -(xy[:, 1] - camera.interior.y0) / f  # du/ds = y_cv / z_cv = -(y - y0)/f
    J_o[:, 0, 12] = 1.0
    J_o[:, 1, 13] = 1.0
    return J_o, J_g


# -- COLMAP / Ceres -------------------------------------------------------------------------------


def _qmul(a, b):
    """Hamilton product, w first."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def _ceres_eigen_quaternion_plus_jacobian(q_xyzw):
    """Ceres' ``EigenQuaternionManifold::PlusJacobian`` (4 x 3), transcribed from
    ceres-solver internal/ceres/manifold.cc (``QuaternionPlusJacobianImpl<EigenQuaternionOrder>``):
    ``x + delta = q_delta * x`` with ``q_delta = (cos|d|, sin|d| d/|d|)``."""
    x, y, z, w = q_xyzw
    J = np.zeros((4, 3))
    iw, ix, iy, iz = 3, 0, 1, 2
    J[iw] = [-x, -y, -z]
    J[ix] = [w, z, -y]
    J[iy] = [-z, w, x]
    J[iz] = [y, -x, w]
    return J


#: the non-reference sensor's ``sensor_from_rig`` of the autodiff path (any proper rigid motion)
_SENSOR_FROM_RIG = (np.array([0.2, -0.1, 0.3]), np.array([0.3, -0.2, 0.1]))  # axis-angle (CV), translation


def _pinhole(interior, camera_id):
    K = interior.K("colmap")
    return pycolmap.Camera(model="PINHOLE", width=interior.width, height=interior.height,
                           params=[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], camera_id=camera_id)


def colmap_blocks(camera: Camera, X, origin, *, autodiff: bool = True):
    """``(ours, colmap)``: d(residual u, v)/d(pose tangent (6), point (3), fx, fy, cx, cy), ``(N, 2, 13)``.

    The Jacobian comes from the ``pyceres.Problem`` that ``pycolmap.create_default_ceres_bundle_adjuster``
    builds, evaluated with ``Problem.evaluate_jacobian`` (Ceres maps it to the tangent of the pose
    manifold, EigenQuaternion x Euclidean(3), rotation first). Which COLMAP cost function fills it
    (COLMAP 4.2 ``CreateCameraCostFunction``, ``estimators/cost_functions``):

    - ``autodiff=False``: an image of a trivial rig -> ``ReprojErrorCostFunctor``, which COLMAP 4.2
      replaces by its hand-written ``AnalyticalReprojErrorCostFunction`` (every camera model has
      ``ImgFromCamWithJac``): COLMAP's ANALYTIC Jacobian;
    - ``autodiff=True``: an image of a non-reference sensor of a rig with constant
      ``sensor_from_rig`` -> ``RigReprojErrorConstantRigCostFunctor``, a Ceres
      ``AutoDiffCostFunction``: Ceres' AUTOMATIC derivatives of COLMAP's reprojection error. The
      pose block is then the frame's ``rig_from_world`` (cam_from_world = sensor_from_rig *
      rig_from_world), mapped by the chain rule below.

    Two frames with the same pose give every point a track of length 2 (COLMAP's bundle adjuster
    requires it); the camera is PINHOLE (fx, fy, cx, cy) in COLMAP pixels.
    """
    rec, T_rig, sensor_from_rig, pids = _colmap_two_view_reconstruction(camera, X, origin, autodiff)
    J_c = _ceres_reprojection_jacobian(rec, pids, cam_id=2 if autodiff else 1)
    return _ours_in_colmap_parameters(camera, X, T_rig, sensor_from_rig), J_c


def _colmap_two_view_reconstruction(camera: Camera, X, origin, autodiff: bool):
    """The reconstruction :func:`colmap_blocks` evaluates: two frames with one pose, every point
    in both (a track of length 2); the camera of a rig sensor (``autodiff``) or a trivial rig."""
    i = camera.interior
    Xl = X - origin
    R_cv = F @ camera.R.T
    t = -R_cv @ (camera.position - origin)
    T_cam = rigid3d(R_cv, t)
    if autodiff:
        R_S = cv2.Rodrigues(_SENSOR_FROM_RIG[0])[0]
        t_S = _SENSOR_FROM_RIG[1]
    else:
        R_S, t_S = np.eye(3), np.zeros(3)
    S = rigid3d(R_S, t_S)
    T_rig = S.inverse() * T_cam  # rig_from_world
    uv = camera.project_pixels(X, "colmap")
    rec = pycolmap.Reconstruction()
    if autodiff:
        rec.add_camera(_pinhole(i, 1))
        rec.add_camera(_pinhole(i, 2))
        rig = pycolmap.Rig()
        rig.rig_id = 1
        rig.add_ref_sensor(pycolmap.sensor_t(pycolmap.SensorType.CAMERA, 1))
        rig.add_sensor(pycolmap.sensor_t(pycolmap.SensorType.CAMERA, 2), S)
        rec.add_rig(rig)
        for fid in (1, 2):
            frame = pycolmap.Frame()
            frame.frame_id = fid
            frame.rig_id = 1
            frame.rig_from_world = T_rig
            frame.add_data_id(pycolmap.data_t(pycolmap.sensor_t(pycolmap.SensorType.CAMERA, 2), fid))
            rec.add_frame(frame)
            rec.register_frame(fid)
            image = pycolmap.Image(name=f"img{fid}", keypoints=uv, camera_id=2, image_id=fid)
            image.frame_id = fid
            rec.add_image(image)
    else:
        rec.add_camera_with_trivial_rig(_pinhole(i, 1))
        for image_id in (1, 2):
            rec.add_image_with_trivial_frame(
                pycolmap.Image(name=f"img{image_id}", keypoints=uv, camera_id=1, image_id=image_id), T_cam)
    pids = []
    for j in range(len(X)):
        tr = pycolmap.Track()
        tr.add_element(1, j)
        tr.add_element(2, j)
        pid = rec.add_point3D(Xl[j], tr)
        rec.image(1).set_point3D_for_point2D(j, pid)
        rec.image(2).set_point3D_for_point2D(j, pid)
        pids.append(pid)
    return rec, T_rig, (S, R_S, t_S), pids


def _ceres_reprojection_jacobian(rec, pids, cam_id: int) -> np.ndarray:
    """Image 1's residual Jacobian ``(N, 2, 13)`` from the problem of COLMAP's default bundle
    adjuster: pose tangent (6), point (3), camera params (4), one row pair per point."""
    n = len(pids)
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length = True
    opts.refine_principal_point = True
    opts.refine_extra_params = False
    opts.refine_sensor_from_rig = False
    cfg = pycolmap.BundleAdjustmentConfig()
    cfg.add_image(1)
    cfg.add_image(2)
    ba = pycolmap.create_default_ceres_bundle_adjuster(opts, cfg, rec)
    prob = ba.problem
    blocks = [rec.frame(1).rig_from_world.params, rec.frame(2).rig_from_world.params] + \
        [rec.point3D(pid).xyz for pid in pids] + [rec.camera(cam_id).params]
    for b in blocks:
        if not prob.has_parameter_block(b):
            raise RuntimeError("pycolmap's problem does not hold the expected parameter block (layout changed?)")
    eo = pyceres.EvaluateOptions()
    eo.set_parameter_blocks(blocks)
    crs = prob.evaluate_jacobian(eo)
    J = np.zeros((crs.num_rows, crs.num_cols))
    rows, cols, vals = np.asarray(crs.rows), np.asarray(crs.cols), np.asarray(crs.values)
    for r in range(crs.num_rows):
        J[r, cols[rows[r]:rows[r + 1]]] = vals[rows[r]:rows[r + 1]]
    del ba, prob  # the problem references the reconstruction's memory
    # rows of image 1: nonzero in the first pose block; the point is told by its block's columns
    ncam = 4
    col_pt = 12
    J_c = np.full((n, 2, 13), np.nan)
    for r in range(0, J.shape[0], 2):
        if not np.any(J[r:r + 2, 0:6]):
            continue
        j = int(np.argmax(np.abs(J[r:r + 2, col_pt:col_pt + 3 * n]).reshape(2, n, 3).sum(axis=(0, 2))))
        J_c[j] = np.concatenate([J[r:r + 2, 0:6], J[r:r + 2, col_pt + 3 * j:col_pt + 3 * j + 3],
                                 J[r:r + 2, col_pt + 3 * n:col_pt + 3 * n + ncam]], axis=1)
    if np.isnan(J_c).any():
        raise RuntimeError("could not attribute every residual of image 1 to its point")
    return J_c


def _ours_in_colmap_parameters(camera: Camera, X, T_rig, sensor_from_rig) -> np.ndarray:
    """The matrix model's blocks mapped by the chain rule onto COLMAP's rig pose, point and
    PINHOLE parameters, in COLMAP pixels, ``(N, 2, 13)``. ``sensor_from_rig`` is
    ``(Rigid3d, R, t)`` of the sensor the images belong to."""
    i, n = camera.interior, X.shape[0]
    S, R_S, t_S = sensor_from_rig
    # ours, in COLMAP's parameters: the rig pose q_r (x, y, z, w), t_r, with cam_from_world
    # R_c = R_S R_r, t_c = R_S t_r + t_S; R = R_c^T F  <=>  q_pg = conj(q_r) (x) conj(q_S) (x) q_F
    # (Hamilton, w first; F = rotation by pi about x) and C = -R_r^T (t_r + R_S^T t_S)
    q_r = np.asarray(T_rig.rotation.quat, dtype=np.float64)  # x, y, z, w
    t_r = np.asarray(T_rig.translation, dtype=np.float64)
    q_r_wxyz = np.array([q_r[3], q_r[0], q_r[1], q_r[2]])
    q_S = np.asarray(S.rotation.quat, dtype=np.float64)
    q_S_wxyz = np.array([q_S[3], q_S[0], q_S[1], q_S[2]])
    conj = np.array([1.0, -1.0, -1.0, -1.0])
    tail = _qmul(q_S_wxyz * conj, np.array([0.0, 1.0, 0.0, 0.0]))
    q_pg = _qmul(q_r_wxyz * conj, tail)
    L = np.stack([_qmul(e * conj, tail) for e in np.eye(4)], axis=-1)[:, [1, 2, 3, 0]]  # dq_pg/dq_r (x,y,z,w)
    xy, A, B, Ci = _ours_quaternion(camera, X, q_pg)
    A_C, A_q = A[:, :, :3], A[:, :, 3:]
    R_r = _rot.get("quaternion").matrix(q_r_wxyz)
    dRr = _rot.get("quaternion").d_matrix(q_r_wxyz)  # (4, 3, 3), wxyz
    w = t_r + R_S.T @ t_S
    dC_dq = np.stack([-(dRr[k].T @ w) for k in range(4)], axis=-1)[:, [1, 2, 3, 0]]
    J_amb_q = A_q @ L + A_C @ dC_dq  # (N, 2, 4) over (x, y, z, w)
    J_o = np.zeros((n, 2, 13))
    J_o[:, :, 0:3] = J_amb_q @ _ceres_eigen_quaternion_plus_jacobian(q_r)
    J_o[:, :, 3:6] = A_C @ (-R_r.T)
    J_o[:, :, 6:9] = B
    J_o = _pixel_rows(J_o, i.pixel_size)
    J_o[:, 0, 9] = Ci[:, 0, 0]
    J_o[:, 1, 10] = -Ci[:, 1, 0]
    J_o[:, 0, 11] = 1.0
    J_o[:, 1, 12] = 1.0
    return J_o


def _ours_quaternion(camera: Camera, X, q_wxyz):
    i = camera.interior
    n = X.shape[0]
    return jacobians_batch(i.f, camera.position[None], q_wxyz[None], "quaternion", X, np.zeros(n, dtype=np.intp),
                           np.arange(n), x0=i.x0, y0=i.y0, with_interior=True)


# -- the section ----------------------------------------------------------------------------------


def _rec(check, case, value, tol, system=None, library=None, **extra):
    return Record(SECTION, check, case, float(value), "rel", f"{SECTION}.{tol}" if tol else None, system, library, extra)


def run(config: dict) -> list[Record]:
    """All Jacobian records (``config['quick']``: 3 geometries x local/UTM, aerial interior)."""
    quick = bool(config.get("quick", False))
    out: list[Record] = []
    for case, cam, X, origin in cases(quick):
        dist = nominal_distance(case)
        for system in SYSTEMS:
            xy, A, B, Ci = ours(cam, X, system)
            full = np.concatenate([A, B, Ci], axis=-1)
            Ac, Bc, Cc = complex_step(cam, X, system)
            out.append(_rec("complex_step_rel", case, row_rel(full, np.concatenate([Ac, Bc, Cc], -1)), "complex_step_rel", system))
            Af, Bf, Cf = central_differences(cam, X, system, dist)
            tol = "fd_central_rel"
            out.append(_rec(tol, case, row_rel(full, np.concatenate([Af, Bf, Cf], -1)), tol, system,
                            step=f"eps^(1/3) x (1 rad | {dist:g} m | f)"))
            if system in ("phi-omega-kappa", "omega-phi-kappa"):
                fn = phi_omega_kappa if system == "phi-omega-kappa" else omega_phi_kappa
                p = _rot.get(system).from_matrix(cam.R)
                i = cam.interior
                xa, Aa, Ba = fn(i.f, cam.position, p, X, x0=i.x0, y0=i.y0)
                out.append(_rec("closed_form_rel", case, row_rel(np.concatenate([A, B], -1), np.concatenate([Aa, Ba], -1)),
                                "closed_form_rel", system, "analytic",
                                source="Wang Zhizhuo a11..a26" if system == "phi-omega-kappa" else "Wolf & Dewitt App. D"))
            if system != "opencv-rvec":
                Jo, Jc = opencv_chain_blocks(cam, X, origin, system)
                out.append(_rec("opencv_chain_rel", case, row_rel(Jo, Jc), "library_rel", system, "opencv"))
        Jo, Jc = opencv_blocks(cam, X, origin)
        out.append(_rec("opencv_rel", case, row_rel(Jo, Jc), "library_rel", "opencv-rvec", "opencv",
                        columns="rvec, tvec, fx, fy, cx, cy"))
        Jo, Jg = gtsam_blocks(cam, X, origin)
        out.append(_rec("gtsam_rel", case, row_rel(Jo, Jg), "library_rel", "local-perturbation", "gtsam",
                        columns="Dpose (w, v), Dpoint, Dcal (fx, fy, s, u0, v0)"))
        for autodiff, check, what in ((True, "colmap_autodiff_rel", "Ceres autodiff (RigReprojErrorConstantRigCostFunctor)"),
                                      (False, "colmap_analytic_rel", "COLMAP AnalyticalReprojErrorCostFunction")):
            Jo, Jcm = colmap_blocks(cam, X, origin, autodiff=autodiff)
            out.append(_rec(check, case, row_rel(Jo, Jcm), "library_rel", "quaternion", "colmap",
                            cost_function=what,
                            columns="pose tangent (EigenQuaternion 3, t 3), point, fx, fy, cx, cy",
                            versions=f"pycolmap {pycolmap.__version__}, pyceres {pyceres.__version__}"))
    return out
