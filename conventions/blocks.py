"""Synthetic photogrammetric blocks: aerial nadir strips, oblique multi-camera, close-range.

Every knob lives in one options dataclass, :class:`BlockOptions`; :func:`make_block` turns it into a
:class:`Block`, deterministically by ``options.seed`` (one ``np.random.default_rng(seed)``)::

    from conventions.blocks import BlockOptions, make_block
    block = make_block(BlockOptions(kind="aerial", n_strips=2, images_per_strip=12, seed=1))
    start = block.perturbed(seed=2)           # same observations, perturbed approximations
    rec = block.to_colmap()                   # pycolmap.Reconstruction (through the adapters)

Geometry (all kinds share one picture so that one footprint and visibility test serves them):

- the object surface is ``Z = height(X, Y)``, a smooth seeded relief of peak-to-peak
  ``terrain_relief`` around ``Z = 0``, and every camera looks roughly along world ``-Z``;
- ``kind="aerial"``: nadir strips flown along world X at ``flying_height`` above the mean surface,
  base and strip spacing from the forward / side overlap of the ground footprint; image x along
  the flight direction, so even strips have kappa = 0 and odd strips (flown back) kappa = pi;
- ``kind="oblique"``: the same stations, each carrying a nadir camera and four obliques tilted by
  ``oblique_tilt_deg`` (forward, backward, left, right: a Maltese-cross rig);
- ``kind="close-range"``: a facade in the world XY plane (X right, Y up, Z towards the cameras,
  relief along Z), stations on a convergent arc at ``camera_distance`` looking at the object
  centre, each taking one image per roll angle of ``close_range_rolls_deg``.

Units: object coordinates in metres (or the object unit), photo coordinates in millimetres
(x right, y up, origin at the sensor centre, see :mod:`conventions.camera`), angles in radians
unless a name ends in ``_deg``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import rotations as _rot
from .camera import Camera, Exterior, Interior, project_observations
from ._arrays import as_float_array

__all__ = ["BlockOptions", "Block", "BlockTruth", "make_block", "KINDS", "PLACEMENTS"]

# make_block and the geometry of the synthetic blocks live in conventions.synthetic (imported at
# the end of this module, which it builds on)

KINDS = ("aerial", "oblique", "close-range")
PLACEMENTS = ("corners", "perimeter", "spread")


# --------------------------------------------------------------------------------------------
# options


@dataclass(frozen=True)
class BlockOptions:
    """Every knob of a synthetic block (see the module docstring for the geometry).

    Camera
        f_mm (principal distance), pixel_size_mm (pitch), width_px, height_px, x0_mm, y0_mm;
        oblique_f_mm (principal distance of the oblique cameras, default f_mm); system (rotation
        system the cameras are expressed in).
    Aerial / oblique layout
        flying_height (m above the mean surface), forward_overlap, side_overlap (fractions of the
        nadir footprint), n_strips, images_per_strip, terrain_relief (peak-to-peak, m),
        position_jitter (m, std dev of random camera-centre offsets), attitude_jitter_deg (std dev
        of random rotations about each image axis), oblique_tilt_deg.
    Close range
        object_size (width of the facade, m; height is 2/3 of it), camera_distance (m),
        n_stations, convergence_deg (half-angle of the arc), close_range_rolls_deg (one image per
        roll at each station; 0 and 90 decouple the principal point from the exterior).
    Tie points
        tie_points_per_image: about how many points an image sees (density of the surface points =
        this / nadir footprint area); min_views: points seen fewer times are dropped (>= 2), and so
        are points seen from a single projection centre (no intersection);
        border_px: points nearer than this to the sensor edge are not observed.
    Control
        n_gcp, gcp_placement ("corners", "perimeter", "spread"), gcp_sigma (m, scalar or
        (sx, sy, sz): the survey std dev; the surveyed coordinates carry this noise when
        gcp_noise), n_check, check_placement, gcp_min_views (GCPs and check points are picked among
        points seen at least this often, when there are such points).
    Noise
        noise (std dev of each image coordinate) in noise_unit ("px" or "mm"); gross_error_fraction
        (share of observations displaced by gross_error_size, same unit as noise, in a random
        direction).
    Priors
        camera_prior_sigma (m, scalar or (sx, sy, sz), or None for none): GNSS-like camera-centre
        observations, truth plus this noise.
    Frame
        utm_offset: (E, N, h) added to every object coordinate (cameras, points, control), e.g.
        (500000, 4000000, 0) to exercise large coordinates in float64.
    seed: the single source of randomness.
    """

    kind: str = "aerial"
    seed: int = 0
    # camera
    f_mm: float = 50.0
    pixel_size_mm: float = 0.004
    width_px: int = 6000
    height_px: int = 4000
    x0_mm: float = 0.0
    y0_mm: float = 0.0
    oblique_f_mm: float | None = None
    system: str = "phi-omega-kappa"
    # aerial / oblique
    flying_height: float = 500.0
    forward_overlap: float = 0.6
    side_overlap: float = 0.3
    n_strips: int = 2
    images_per_strip: int = 12
    terrain_relief: float = 20.0
    position_jitter: float = 1.0
    attitude_jitter_deg: float = 1.0
    oblique_tilt_deg: float = 45.0
    # close range
    object_size: float = 10.0
    camera_distance: float = 15.0
    n_stations: int = 8
    convergence_deg: float = 30.0
    close_range_rolls_deg: tuple[float, ...] = (0.0, 90.0)
    # tie points
    tie_points_per_image: int = 400
    min_views: int = 2
    border_px: float = 10.0
    # control
    n_gcp: int = 4
    gcp_placement: str = "corners"
    gcp_sigma: Any = 0.02
    gcp_noise: bool = True
    n_check: int = 4
    check_placement: str = "spread"
    gcp_min_views: int = 3
    # noise
    noise: float = 0.5
    noise_unit: str = "px"
    gross_error_fraction: float = 0.0
    gross_error_size: float = 20.0
    # priors
    camera_prior_sigma: Any = None
    # frame
    utm_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise TypeError(f"seed must be an integer, got {self.seed!r}")
        _rot.get(self.system)  # raises naming the known systems
        for name in ("f_mm", "pixel_size_mm", "flying_height", "object_size", "camera_distance"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if self.oblique_f_mm is not None and not self.oblique_f_mm > 0:
            raise ValueError(f"oblique_f_mm must be > 0 or None, got {self.oblique_f_mm!r}")
        for name in ("width_px", "height_px", "n_strips", "images_per_strip", "n_stations", "tie_points_per_image"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        for name in ("forward_overlap", "side_overlap"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {v!r}")
        for name in ("terrain_relief", "position_jitter", "attitude_jitter_deg", "noise", "gross_error_size", "border_px"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if not 0.0 <= self.gross_error_fraction <= 1.0:
            raise ValueError(f"gross_error_fraction must be in [0, 1], got {self.gross_error_fraction!r}")
        if not 0.0 <= self.oblique_tilt_deg < 80.0:
            raise ValueError(f"oblique_tilt_deg must be in [0, 80), got {self.oblique_tilt_deg!r}")
        if not 0.0 <= self.convergence_deg < 80.0:
            raise ValueError(f"convergence_deg must be in [0, 80), got {self.convergence_deg!r}")
        if self.noise_unit not in ("px", "mm"):
            raise ValueError(f"noise_unit must be 'px' or 'mm', got {self.noise_unit!r}")
        for name in ("gcp_placement", "check_placement"):
            if getattr(self, name) not in PLACEMENTS:
                raise ValueError(f"{name} must be one of {PLACEMENTS}, got {getattr(self, name)!r}")
        for name in ("n_gcp", "n_check"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if self.min_views < 2:
            raise ValueError(f"min_views must be >= 2 (a tie point needs two rays), got {self.min_views!r}")
        if len(self.close_range_rolls_deg) < 1:
            raise ValueError("close_range_rolls_deg must hold at least one roll angle")
        sigma3(self.gcp_sigma, "gcp_sigma", allow_zero=True)
        if self.camera_prior_sigma is not None:
            sigma3(self.camera_prior_sigma, "camera_prior_sigma", allow_zero=False)
        off = np.asarray(self.utm_offset, dtype=np.float64)
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise ValueError(f"utm_offset must be three finite numbers (E, N, h), got {self.utm_offset!r}")

    @property
    def sigma_xy_mm(self) -> float:
        """Std dev of an image coordinate in mm (``noise`` converted from px when needed)."""
        return self.noise * (self.pixel_size_mm if self.noise_unit == "px" else 1.0)

    def with_(self, **changes) -> "BlockOptions":
        """A copy with some options changed (validated again)."""
        return replace(self, **changes)


def sigma3(value, name: str, *, allow_zero: bool) -> np.ndarray:
    s = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)) if np.ndim(value) == 0 else np.asarray(value, dtype=np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s < 0) or (not allow_zero and np.any(s == 0)):
        cond = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a scalar or (sx, sy, sz), finite and {cond}, got {value!r}")
    return np.array(s)


# --------------------------------------------------------------------------------------------
# the block


@dataclass(frozen=True, eq=False)
class BlockTruth:
    """The error-free state a synthetic block was made from.

    cameras : the true cameras. X_world : (P, 3) true points. xy_photo : (K, 2) error-free image
    coordinates, mm. outlier : (K,) bool, the observations given a gross error.
    """

    cameras: tuple
    X_world: np.ndarray
    xy_photo: np.ndarray
    outlier: np.ndarray


def readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _index_array(x, name: str, n: int | None) -> np.ndarray:
    a = np.asarray(x)
    if a.size == 0:
        a = a.astype(np.intp).reshape(0)
    if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
        raise TypeError(f"{name} must be a 1-D integer array, got dtype {a.dtype} shape {a.shape}")
    if n is not None and a.size and (a.min() < 0 or a.max() >= n):
        raise ValueError(f"{name} out of range [0, {n}): min {a.min()}, max {a.max()}")
    return a.astype(np.intp)


@dataclass(frozen=True, eq=False)
class Block:
    """A photogrammetric block: cameras, object points, image observations and control.

    cameras : tuple of :class:`conventions.Camera` (C), the current values (the truth for a
        generated block, the approximations after :meth:`perturbed`, the estimates after
        :func:`conventions.adjust`).
    X_world : (P, 3) object points (tie points, GCPs and check points alike), metres.
    cam_idx, pt_idx : (K,) integer index of the camera and the point of each observation.
    xy_photo : (K, 2) measured photo coordinates, mm (x right, y up).
    sigma_xy : a-priori std dev of one image coordinate, mm.
    gcp_idx : (G,) indices into the points of the ground control points; gcp_X_world (G, 3) their
        surveyed coordinates; gcp_sigma (G, 3) their std devs, m.
    check_idx : (Q,) indices of the check points; check_X_world (Q, 3) their surveyed coordinates
        (not used by the adjustment, only to score it).
    camera_prior_position : (C, 3) GNSS-like observed camera centres or None;
        camera_prior_sigma : (C, 3) their std devs (m) or None.
    names : image names. truth : :class:`BlockTruth` or None. options : the generating options.

    All arrays are copied and made read-only on construction: a Block never shares writable
    memory with its caller.
    """

    cameras: tuple
    X_world: np.ndarray
    cam_idx: np.ndarray
    pt_idx: np.ndarray
    xy_photo: np.ndarray
    sigma_xy: float
    gcp_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    gcp_X_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    gcp_sigma: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    check_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    check_X_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    camera_prior_position: np.ndarray | None = None
    camera_prior_sigma: np.ndarray | None = None
    names: tuple = ()
    truth: BlockTruth | None = None
    options: BlockOptions | None = None

    def __post_init__(self) -> None:
        cams = tuple(self.cameras)
        for i, c in enumerate(cams):
            if not isinstance(c, Camera):
                raise TypeError(f"cameras[{i}] must be a conventions.Camera, got {type(c).__name__}")
        if not cams:
            raise ValueError("a block needs at least one camera")
        systems = {c.exterior.system for c in cams}
        if len(systems) != 1:
            raise ValueError(f"all cameras of a block must use one rotation system, got {sorted(systems)}")
        object.__setattr__(self, "cameras", cams)
        X = as_float_array(self.X_world, "X_world", (3,))
        if X.ndim != 2:
            raise ValueError(f"X_world must have shape (P, 3), got {X.shape}")
        object.__setattr__(self, "X_world", readonly(X))
        C, P = len(cams), X.shape[0]
        ci = _index_array(self.cam_idx, "cam_idx", C)
        pi = _index_array(self.pt_idx, "pt_idx", P)
        if ci.shape != pi.shape:
            raise ValueError(f"cam_idx {ci.shape} and pt_idx {pi.shape} must have the same shape")
        xy = as_float_array(self.xy_photo, "xy_photo", (2,))
        if xy.shape != (ci.size, 2):
            raise ValueError(f"xy_photo must have shape ({ci.size}, 2) (one row per observation), got {xy.shape}")
        object.__setattr__(self, "cam_idx", readonly(ci))
        object.__setattr__(self, "pt_idx", readonly(pi))
        object.__setattr__(self, "xy_photo", readonly(xy))
        s = float(self.sigma_xy)
        if not np.isfinite(s) or s <= 0:
            raise ValueError(f"sigma_xy (std dev of an image coordinate, mm) must be > 0, got {self.sigma_xy!r}")
        object.__setattr__(self, "sigma_xy", s)
        for idx_name, xyz_name, sig_name in (("gcp_idx", "gcp_X_world", "gcp_sigma"), ("check_idx", "check_X_world", None)):
            idx = _index_array(getattr(self, idx_name), idx_name, P)
            xyz = as_float_array(getattr(self, xyz_name), xyz_name, (3,)).reshape(-1, 3)
            if xyz.shape[0] != idx.size:
                raise ValueError(f"{xyz_name} must have one row per {idx_name} entry: {xyz.shape[0]} != {idx.size}")
            if np.unique(idx).size != idx.size:
                raise ValueError(f"{idx_name} holds a point twice")
            object.__setattr__(self, idx_name, readonly(idx))
            object.__setattr__(self, xyz_name, readonly(xyz))
            if sig_name is not None:
                sig = np.broadcast_to(np.asarray(getattr(self, sig_name), dtype=np.float64), (idx.size, 3)) \
                    if np.ndim(getattr(self, sig_name)) < 2 else as_float_array(getattr(self, sig_name), sig_name, (3,))
                if sig.shape != (idx.size, 3) or not np.all(np.isfinite(sig)) or np.any(sig < 0):
                    raise ValueError(f"{sig_name} must be (G, 3) finite std devs >= 0 (0 = fixed), got shape {sig.shape}")
                object.__setattr__(self, sig_name, readonly(sig))
        if np.intersect1d(self.gcp_idx, self.check_idx).size:
            raise ValueError("a point cannot be both a GCP and a check point")
        if (self.camera_prior_position is None) != (self.camera_prior_sigma is None):
            raise ValueError("camera_prior_position and camera_prior_sigma must be given together")
        if self.camera_prior_position is not None:
            pp = as_float_array(self.camera_prior_position, "camera_prior_position", (3,))
            ps = np.broadcast_to(np.asarray(self.camera_prior_sigma, dtype=np.float64), (C, 3))
            if pp.shape != (C, 3):
                raise ValueError(f"camera_prior_position must have shape ({C}, 3), got {pp.shape}")
            if not np.all(np.isfinite(ps)) or np.any(ps <= 0):
                raise ValueError("camera_prior_sigma must be finite and > 0 (m)")
            object.__setattr__(self, "camera_prior_position", readonly(pp))
            object.__setattr__(self, "camera_prior_sigma", readonly(ps))
        names = tuple(self.names) if self.names else tuple(f"img{i:05d}" for i in range(C))
        if len(names) != C:
            raise ValueError(f"names must have one entry per camera: {len(names)} != {C}")
        object.__setattr__(self, "names", names)

    # -- sizes and structure ----------------------------------------------------------------

    @property
    def n_cameras(self) -> int:
        return len(self.cameras)

    @property
    def n_points(self) -> int:
        return int(self.X_world.shape[0])

    @property
    def n_observations(self) -> int:
        return int(self.cam_idx.size)

    @property
    def system(self) -> str:
        """The rotation system of the cameras."""
        return self.cameras[0].exterior.system

    def observations_per_camera(self) -> np.ndarray:
        """(C,) number of observations of each camera."""
        return np.bincount(self.cam_idx, minlength=self.n_cameras)

    def track_lengths(self) -> np.ndarray:
        """(P,) number of observations of each point."""
        return np.bincount(self.pt_idx, minlength=self.n_points)

    def tie_mask(self) -> np.ndarray:
        """(P,) True for points that are neither GCPs nor check points."""
        m = np.ones(self.n_points, dtype=bool)
        m[self.gcp_idx] = False
        m[self.check_idx] = False
        return m

    def with_(self, **changes) -> "Block":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    # -- derived arrays -----------------------------------------------------------------------

    def positions(self) -> np.ndarray:
        """(C, 3) projection centres."""
        return np.stack([c.exterior.position for c in self.cameras])

    def rotations(self) -> np.ndarray:
        """(C, p) rotation parameters in :attr:`system`."""
        return np.stack([c.exterior.rotation for c in self.cameras])

    def R_world_from_cam(self) -> np.ndarray:
        """(C, 3, 3) rotation matrices (PG frame)."""
        return np.stack([c.exterior.R for c in self.cameras])

    def project(self, X_world=None) -> np.ndarray:
        """(K, 2) photo coordinates (mm) of the observations predicted from the current state,
        each through its camera's interior model (lens distortion included)."""
        X = self.X_world if X_world is None else as_float_array(X_world, "X_world", (3,))
        return project_cameras(self.cameras, self.positions(), self.R_world_from_cam(), X, self.cam_idx, self.pt_idx)

    def uv_pixel(self, convention: str = "opencv") -> np.ndarray:
        """(K, 2) the measured observations in pixels of ``convention`` ("opencv" or "colmap")."""
        out = np.empty_like(self.xy_photo)
        for c in np.unique(self.cam_idx):  # one call per camera (interiors may differ)
            m = self.cam_idx == c
            out[m] = self.cameras[c].interior.photo_to_pixel(self.xy_photo[m], convention)
        return out

    # -- approximations -----------------------------------------------------------------------

    def perturbed(
        self,
        seed: int = 0,
        *,
        position_sigma: float = 2.0,
        angle_sigma_deg: float = 0.5,
        point_sigma: float = 1.0,
    ) -> "Block":
        """The same block with perturbed cameras and points: the approximations of an adjustment.

        Camera centres get N(0, position_sigma) (m) per axis, rotations a random rotation of
        N(0, angle_sigma_deg) about each image axis (applied on the right, ``R Rx Ry Rz``), points
        N(0, point_sigma) per axis. Observations, control and truth are unchanged. Deterministic
        by ``seed``.
        """
        rng = np.random.default_rng(seed)
        C, P = self.n_cameras, self.n_points
        dpos = rng.normal(0.0, position_sigma, (C, 3))
        dang = np.deg2rad(rng.normal(0.0, angle_sigma_deg, (C, 3)))
        dR = _rot.rx(dang[:, 0]) @ _rot.ry(dang[:, 1]) @ _rot.rz(dang[:, 2])
        R = self.R_world_from_cam() @ dR
        rot = _rot.from_matrix(self.system, R)
        cams = tuple(
            Camera(c.interior, Exterior(c.exterior.position + dpos[i], rot[i], self.system))
            for i, c in enumerate(self.cameras)
        )
        X = self.X_world + rng.normal(0.0, point_sigma, (P, 3))
        return replace(self, cameras=cams, X_world=X)

    # -- exports (through the adapters of conventions.adapters) ------------------------------

    def _origin(self, origin) -> np.ndarray:
        from .adapters import origin_offset

        return origin_offset(origin)

    def to_opencv(self, *, origin=None) -> dict:
        """OpenCV view of the block.

        Returns ``{"cameras": [(K, dist, rvec, tvec), ...], "X_world": (P, 3), "cam_idx",
        "pt_idx", "uv_pixel": (K, 2)}`` with pixels in OpenCV's convention ((0, 0) = centre of the
        top-left pixel), through :func:`conventions.to_opencv`. ``origin`` (3,) is subtracted from
        every object coordinate (keep UTM-sized numbers out of the libraries).
        """
        from . import to_opencv  # the lead's adapter (conventions.adapters.opencv)

        o = self._origin(origin)
        return {
            "cameras": [to_opencv(c, origin=o) for c in self.cameras],
            "X_world": np.array(self.X_world) - o,
            "cam_idx": np.array(self.cam_idx),
            "pt_idx": np.array(self.pt_idx),
            "uv_pixel": self.uv_pixel("opencv"),
        }

    def to_colmap(self, *, origin=None):
        """A ``pycolmap.Reconstruction``: one camera per distinct interior, one image (trivial rig
        and frame) per camera of the block with its ``cam_from_world`` pose, one 3D point per block
        point (id = index + 1) with its track, 2D points in COLMAP pixels ((0, 0) = top-left
        corner). Poses and cameras come from :func:`conventions.to_colmap`.

        Image ``i`` of the block has ``image_id = i + 1``; point ``j`` has ``point3D_id = j + 1``.
        ``origin`` (3,) is subtracted from every object coordinate.
        """
        import pycolmap

        from . import to_colmap

        o = self._origin(origin)
        rec = pycolmap.Reconstruction()
        uv = self.uv_pixel("colmap")
        order = np.argsort(self.cam_idx, kind="stable")
        starts = np.searchsorted(self.cam_idx[order], np.arange(self.n_cameras + 1))
        cam_ids: dict = {}
        point2D_idx = np.empty(self.n_observations, dtype=np.intp)
        for i, cam in enumerate(self.cameras):
            colmap_camera, cam_from_world = to_colmap(cam, origin=o)
            key = cam.interior
            if key not in cam_ids:
                cam_ids[key] = len(cam_ids) + 1
                colmap_camera.camera_id = cam_ids[key]
                rec.add_camera_with_trivial_rig(colmap_camera)
            obs = order[starts[i]:starts[i + 1]]
            point2D_idx[obs] = np.arange(obs.size)
            image = pycolmap.Image(name=self.names[i], keypoints=uv[obs], camera_id=cam_ids[key], image_id=i + 1)
            rec.add_image_with_trivial_frame(image, cam_from_world)
        # tracks, grouped by point
        porder = np.argsort(self.pt_idx, kind="stable")
        pstarts = np.searchsorted(self.pt_idx[porder], np.arange(self.n_points + 1))
        for j in range(self.n_points):
            obs = porder[pstarts[j]:pstarts[j + 1]]
            track = pycolmap.Track()
            for k in obs:
                track.add_element(int(self.cam_idx[k]) + 1, int(point2D_idx[k]))
            # add_point3D links the track's 2D points to the new point; ids count from 1
            pid = rec.add_point3D(self.X_world[j] - o, track)
            if pid != j + 1:
                raise RuntimeError(f"pycolmap numbered point {j} as {pid}, expected {j + 1}")
        return rec

    def to_gtsam(self, *, gcp: str = "weighted", camera_priors: bool = True, origin=None):
        """A GTSAM factor graph of the bundle adjustment, and its initial values.

        Keys: ``X(i)`` (``gtsam.symbol('x', i)``) the Pose3 (camera -> world, CV camera frame) of
        camera i, ``L(j)`` (``gtsam.symbol('l', j)``) the Point3 of point j. Factors:
        ``GenericProjectionFactorCal3_S2`` per observation (OpenCV pixels, isotropic sigma
        ``sigma_xy / pixel_size``, calibration of :func:`conventions.to_gtsam`), GCPs as
        ``PriorFactorPoint3`` with their sigmas (``gcp="weighted"``; a GCP of sigma 0 becomes a
        ``NonlinearEqualityPoint3``) or all as ``NonlinearEqualityPoint3`` (``gcp="fixed"``), and
        camera-centre priors as ``PoseTranslationPrior3D`` when present and ``camera_priors``.

        ``origin`` (3,) is subtracted from every object coordinate. Returns ``(graph, values)``.
        """
        import gtsam

        from . import to_gtsam

        if gcp not in ("weighted", "fixed"):
            raise ValueError(f"gcp must be 'weighted' or 'fixed', got {gcp!r}")
        o = self._origin(origin)
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        uv = self.uv_pixel("opencv")
        for i, cam in enumerate(self.cameras):
            pc = to_gtsam(cam, origin=o)
            values.insert(gtsam.symbol("x", i), pc.pose())
            k = pc.calibration()  # a fresh Cal3_S2: the factor needs a shared (held) instance
            cal = gtsam.Cal3_S2(k.fx(), k.fy(), k.skew(), k.px(), k.py())
            noise = gtsam.noiseModel.Isotropic.Sigma(2, self.sigma_xy / cam.interior.pixel_size)
            xk = gtsam.symbol("x", i)
            for k in np.flatnonzero(self.cam_idx == i):
                graph.add(gtsam.GenericProjectionFactorCal3_S2(
                    gtsam.Point2(uv[k]), noise, xk, gtsam.symbol("l", int(self.pt_idx[k])), cal))
        for j in range(self.n_points):
            values.insert(gtsam.symbol("l", j), gtsam.Point3(self.X_world[j] - o))
        for g, j in enumerate(self.gcp_idx):
            key = gtsam.symbol("l", int(j))
            sig = self.gcp_sigma[g]
            if gcp == "fixed" or np.any(sig == 0):
                graph.add(gtsam.NonlinearEqualityPoint3(key, gtsam.Point3(self.gcp_X_world[g] - o)))
                values.update(key, gtsam.Point3(self.gcp_X_world[g] - o))
            else:
                graph.add(gtsam.PriorFactorPoint3(key, gtsam.Point3(self.gcp_X_world[g] - o),
                                                  gtsam.noiseModel.Diagonal.Sigmas(sig)))
        if camera_priors and self.camera_prior_position is not None:
            for i in range(self.n_cameras):
                graph.add(gtsam.PoseTranslationPrior3D(
                    gtsam.symbol("x", i), gtsam.Point3(self.camera_prior_position[i] - o),
                    gtsam.noiseModel.Diagonal.Sigmas(self.camera_prior_sigma[i])))
        return graph, values


# --------------------------------------------------------------------------------------------
# kernels


def project_cameras(cameras, positions, R_world_from_cam, X_world, cam_idx, pt_idx) -> np.ndarray:
    """Observation lists through each camera's interior model, (K, 2) mm (one call per model)."""
    models = [c.interior.model for c in cameras]
    out = np.empty((len(cam_idx), 2))
    for model in {m.name: m for m in models}.values():
        cams = np.array([m is model for m in models])
        params = np.zeros((len(cameras), model.n_params))
        params[cams] = np.stack([c.interior.params for c, m in zip(cameras, models) if m is model])
        obs = cams[cam_idx]
        out[obs] = project_observations(model, params, positions, R_world_from_cam, X_world, cam_idx[obs], pt_idx[obs])
    return out


from .synthetic import make_block  # noqa: E402  (synthetic builds on the classes above)
