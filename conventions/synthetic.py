"""Synthetic blocks: layouts of the three kinds, terrain, visibility, noise, gross errors and control.

:func:`make_block` turns a :class:`~conventions.blocks.BlockOptions` into a
:class:`~conventions.blocks.Block`, deterministically by ``options.seed`` (one
``np.random.default_rng(seed)``, drawn in a fixed order). The geometry of each kind is described
in :mod:`conventions.blocks`.
"""

from __future__ import annotations

import numpy as np

from . import rotations as _rot
from .blocks import Block, BlockOptions, BlockTruth, project_cameras, readonly, sigma3
from .camera import Camera, Exterior, Interior, image_space, normalised_rays

__all__ = ["make_block"]


def _surface(rng: np.random.Generator, relief: float, extent: np.ndarray):
    """A smooth seeded height function ``Z(X, Y)`` of peak-to-peak about ``relief`` around 0."""
    lx, ly = np.maximum(extent, 1e-9)
    k = rng.uniform(0.6, 1.6, (3, 2)) * 2.0 * np.pi / np.array([lx, ly]) * np.array([[1.0], [2.0], [3.5]])
    ph = rng.uniform(0.0, 2.0 * np.pi, (3, 2))
    amp = np.array([1.0, 0.35, 0.12])
    norm = amp.sum()

    def height(X, Y):
        z = np.zeros(np.broadcast(X, Y).shape)
        for i in range(3):
            z = z + amp[i] * np.sin(k[i, 0] * X + ph[i, 0]) * np.cos(k[i, 1] * Y + ph[i, 1])
        return 0.5 * relief * z / norm

    return height


def _look_at(C: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """R_world_from_cam (PG frame: the camera looks along its -z) of cameras at C looking at target."""
    z = C - target
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(up, z)
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _jitter(rng, n: int, sigma_deg: float) -> np.ndarray:
    a = np.deg2rad(rng.normal(0.0, sigma_deg, (n, 3))) if sigma_deg > 0 else np.zeros((n, 3))
    return _rot.rx(a[:, 0]) @ _rot.ry(a[:, 1]) @ _rot.rz(a[:, 2])


def _footprint_candidates(interior: Interior, C, R, zmin, zmax):
    """Centre and radius (XY) of the surface region a camera can see, or None if unbounded."""
    hw = interior.width * interior.pixel_size / 2
    hh = interior.height * interior.pixel_size / 2
    corners = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh], [0.0, 0.0]])
    d_cam = np.concatenate([corners - [interior.x0, interior.y0], -np.full((5, 1), interior.f)], axis=1)
    d = d_cam @ R.T
    if np.any(d[:, 2] >= -1e-9):
        return None
    pts = []
    for z in (zmin, zmax):
        t = (z - C[2]) / d[:, 2]
        pts.append(C[:2] + t[:, None] * d[:, :2])
    pts = np.concatenate(pts)
    centre = pts.mean(axis=0)
    return centre, float(np.max(np.linalg.norm(pts - centre, axis=1)))


def _layout(opt: BlockOptions, rng):
    """Cameras (interiors, positions, R) and the point region of the chosen kind."""
    ps = opt.pixel_size_mm
    interior = Interior(opt.f_mm, opt.x0_mm, opt.y0_mm, ps, opt.width_px, opt.height_px)
    sens_x, sens_y = opt.width_px * ps, opt.height_px * ps
    if opt.kind in ("aerial", "oblique"):
        H = opt.flying_height
        fx, fy = sens_x * H / opt.f_mm, sens_y * H / opt.f_mm  # nadir ground footprint, m
        base, spacing = (1 - opt.forward_overlap) * fx, (1 - opt.side_overlap) * fy
        ns, ni = opt.n_strips, opt.images_per_strip
        pos, Rs, names = [], [], []
        for s in range(ns):
            cols = range(ni) if s % 2 == 0 else range(ni - 1, -1, -1)
            kappa = 0.0 if s % 2 == 0 else np.pi  # odd strips fly back along -X
            for j in cols:
                pos.append([j * base, s * spacing, H])
                Rs.append(_rot.rz(kappa))
                names.append(f"s{s:03d}_{j:04d}")
        pos = np.array(pos) + rng.normal(0.0, opt.position_jitter, (len(pos), 3))
        R_station = np.array(Rs) @ _jitter(rng, len(Rs), opt.attitude_jitter_deg)
        area_lo = np.array([-fx / 2, -fy / 2])
        area_hi = np.array([(ni - 1) * base + fx / 2, (ns - 1) * spacing + fy / 2])
        density = opt.tie_points_per_image / (fx * fy)
        if opt.kind == "aerial":
            interiors = [interior] * len(pos)
            return interiors, pos, R_station, names, area_lo, area_hi, density
        t = np.deg2rad(opt.oblique_tilt_deg)
        # tilts in the station frame (image x = flight direction): forward looks to +x, etc.
        tilts = {"n": np.eye(3), "f": _rot.ry(-t), "b": _rot.ry(t), "l": _rot.rx(-t), "r": _rot.rx(t)}
        obl = interior.with_(f=opt.oblique_f_mm) if opt.oblique_f_mm else interior
        interiors, P2, R2, N2 = [], [], [], []
        for i in range(len(pos)):
            for tag, T in tilts.items():
                interiors.append(interior if tag == "n" else obl)
                P2.append(pos[i])
                R2.append(R_station[i] @ T)
                N2.append(f"{names[i]}_{tag}")
        reach = H * np.tan(t + np.arctan(max(sens_x, sens_y) / 2 / min(opt.f_mm, obl.f)))
        reach = min(reach, 4 * H)
        return interiors, np.array(P2), np.array(R2), N2, area_lo - reach, area_hi + reach, density
    # close range: facade in the XY plane, Z towards the cameras, Y up
    W = opt.object_size
    Hh = 2.0 * W / 3.0
    D = opt.camera_distance
    target = np.array([0.0, 0.0, 0.0])
    a = np.deg2rad(np.linspace(-opt.convergence_deg, opt.convergence_deg, opt.n_stations))
    heights = np.where(np.arange(opt.n_stations) % 2 == 0, -0.15, 0.15) * Hh
    C0 = np.stack([D * np.sin(a), heights, D * np.cos(a)], axis=-1)
    C0 = C0 + rng.normal(0.0, opt.position_jitter * 0.01, C0.shape)
    R0 = _look_at(C0, target, np.array([0.0, 1.0, 0.0])) @ _jitter(rng, len(C0), opt.attitude_jitter_deg)
    interiors, pos, Rs, names = [], [], [], []
    for i in range(len(C0)):
        for roll in opt.close_range_rolls_deg:
            interiors.append(interior)
            pos.append(C0[i])
            Rs.append(R0[i] @ _rot.rz(np.deg2rad(roll)))
            names.append(f"st{i:03d}_r{int(round(roll)):+04d}")
    fx, fy = sens_x * D / opt.f_mm, sens_y * D / opt.f_mm
    density = opt.tie_points_per_image / (fx * fy)
    return interiors, np.array(pos), np.array(Rs), names, np.array([-W / 2, -Hh / 2]), np.array([W / 2, Hh / 2]), density


def _place(candidates_xy: np.ndarray, n: int, placement: str, lo, hi, taken: np.ndarray) -> np.ndarray:
    """Greedy choice of ``n`` candidate indices nearest to targets of ``placement``."""
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    inset = 0.05 * (hi - lo)
    a, b = lo + inset, hi - inset
    corners = np.array([[a[0], a[1]], [b[0], a[1]], [b[0], b[1]], [a[0], b[1]]])
    if placement == "spread":
        k = int(np.ceil(np.sqrt(n)))
        gx, gy = np.meshgrid(np.linspace(a[0], b[0], k), np.linspace(a[1], b[1], k))
        targets = np.stack([gx.ravel(), gy.ravel()], axis=-1)
        targets = targets[np.round(np.linspace(0, len(targets) - 1, n)).astype(int)] if len(targets) > n else targets
    else:
        # points along the perimeter, starting at the corners for "corners"
        per = 2 * ((b[0] - a[0]) + (b[1] - a[1]))
        s = np.arange(n) / n * per
        if placement == "corners":
            m = min(n, 4)
            extra = np.arange(n - m) / max(n - m, 1) * per + per / (2 * max(n - m, 1))
            s = np.concatenate([np.array([0.0, b[0] - a[0], (b[0] - a[0]) + (b[1] - a[1]), 2 * (b[0] - a[0]) + (b[1] - a[1])])[:m], extra])
        L = np.cumsum([0.0, b[0] - a[0], b[1] - a[1], b[0] - a[0], b[1] - a[1]])
        targets = []
        for si in s % per:
            e = int(np.searchsorted(L, si, side="right") - 1)
            e = min(e, 3)
            u = (si - L[e]) / (L[e + 1] - L[e])
            targets.append(corners[e] + u * (corners[(e + 1) % 4] - corners[e]))
        targets = np.array(targets)
    free = ~taken.copy()
    out = []
    for t in targets:
        if not free.any():
            raise ValueError(f"not enough candidate points to place {n} control/check points")
        d = np.linalg.norm(candidates_xy - t, axis=1)
        d[~free] = np.inf
        i = int(np.argmin(d))
        out.append(i)
        free[i] = False
    return np.array(out, dtype=np.intp)


def make_block(options: BlockOptions | None = None, **overrides) -> Block:
    """Generate the synthetic block of ``options`` (keyword overrides are applied on top).

    Raises ValueError when the options give an image that sees fewer than 3 points (raise
    ``tie_points_per_image``) or too few points for the requested control.
    """
    opt = options if options is not None else BlockOptions()
    if not isinstance(opt, BlockOptions):
        raise TypeError(f"options must be a BlockOptions, got {type(opt).__name__}")
    if overrides:
        opt = opt.with_(**overrides)
    rng = np.random.default_rng(opt.seed)
    interiors, pos, R, names, lo, hi, density = _layout(opt, rng)
    C = len(pos)
    height = _surface(rng, opt.terrain_relief, hi - lo)
    n_pts = max(int(rng.poisson(density * np.prod(hi - lo))), 1)
    XY = rng.uniform(lo, hi, (n_pts, 2))
    X = np.concatenate([XY, height(XY[:, 0], XY[:, 1])[:, None]], axis=1)
    cam_idx, pt_idx = _visible(opt, interiors, pos, R, X)
    cam_idx, pt_idx, X = _intersecting(opt, pos, X, cam_idx, pt_idx)
    per_cam = np.bincount(cam_idx, minlength=C)
    if np.any(per_cam < 3):
        bad = np.flatnonzero(per_cam < 3)
        raise ValueError(
            f"image(s) {[names[b] for b in bad[:5]]} see fewer than 3 tie points "
            f"({per_cam[bad[:5]].tolist()}); raise tie_points_per_image or the overlaps"
        )
    X = X + np.asarray(opt.utm_offset, dtype=np.float64)
    pos = pos + np.asarray(opt.utm_offset, dtype=np.float64)

    rot = _rot.from_matrix(opt.system, R)
    cams = tuple(Camera(interiors[i], Exterior(pos[i], rot[i], opt.system)) for i in range(C))
    xy_true = project_cameras(cams, pos, R, X, cam_idx, pt_idx)
    xy, outlier = _observe(opt, rng, xy_true)
    control = _control(opt, rng, X, pt_idx)

    prior_pos = prior_sig = None
    if opt.camera_prior_sigma is not None:
        prior_sig = np.broadcast_to(sigma3(opt.camera_prior_sigma, "camera_prior_sigma", allow_zero=False), (C, 3)).copy()
        prior_pos = pos + rng.normal(0.0, 1.0, (C, 3)) * prior_sig

    truth = BlockTruth(cameras=cams, X_world=readonly(X), xy_photo=readonly(xy_true), outlier=readonly(outlier))
    sigma = opt.sigma_xy_mm
    return Block(
        # a noise-free block keeps an a-priori sigma of 1 px (any positive weight would do)
        cameras=cams, X_world=X, cam_idx=cam_idx, pt_idx=pt_idx, xy_photo=xy, sigma_xy=sigma if sigma > 0 else opt.pixel_size_mm,
        **control, camera_prior_position=prior_pos, camera_prior_sigma=prior_sig, names=tuple(names), truth=truth,
        options=opt,
    )


def _visible(opt: BlockOptions, interiors, pos, R_world_from_cam, X_world) -> tuple[np.ndarray, np.ndarray]:
    """Observations ``(cam_idx, pt_idx)`` of the points in front of each camera, inside its
    sensor less ``opt.border_px``: candidates by footprint (KD-tree on XY), then the sensor test."""
    from scipy.spatial import cKDTree

    tree = cKDTree(X_world[:, :2])
    zmin, zmax = -opt.terrain_relief, opt.terrain_relief
    cam_list, pt_list = [], []
    for i, inn in enumerate(interiors):
        fp = _footprint_candidates(inn, pos[i], R_world_from_cam[i], zmin, zmax)
        cand = np.arange(len(X_world)) if fp is None else np.asarray(tree.query_ball_point(fp[0], fp[1] * 1.01), dtype=np.intp)
        if cand.size == 0:
            continue
        Xc = image_space(pos[i], R_world_from_cam[i], X_world[cand])
        ok = Xc[:, 2] < 0
        # the sensor test of the points behind is masked by ``ok``; their rays are not used
        xy = inn.model.project(normalised_rays(Xc, require_in_front=False), inn.params)
        hw = inn.width * inn.pixel_size / 2 - opt.border_px * inn.pixel_size
        hh = inn.height * inn.pixel_size / 2 - opt.border_px * inn.pixel_size
        with np.errstate(invalid="ignore"):
            ok &= (np.abs(xy[:, 0]) <= hw) & (np.abs(xy[:, 1]) <= hh)
        cam_list.append(np.full(int(ok.sum()), i, dtype=np.intp))
        pt_list.append(cand[ok])
    if not cam_list:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    return np.concatenate(cam_list), np.concatenate(pt_list)


def _intersecting(opt: BlockOptions, pos, X_world, cam_idx, pt_idx):
    """Keep the points seen ``opt.min_views`` times from at least two distinct stations.

    Rays from one projection centre do not intersect: a point also needs two distinct stations
    (the cameras of an oblique rig, or the rolled images of a close-range station, share one).
    Returns the kept observations, renumbered, and the kept points.
    """
    C, n_pts = len(pos), len(X_world)
    views = np.bincount(pt_idx, minlength=n_pts)
    _, station = np.unique(pos, axis=0, return_inverse=True)
    station = station.ravel()
    pairs = np.unique(pt_idx.astype(np.int64) * C + station[cam_idx])
    n_stations = np.bincount((pairs // C).astype(np.intp), minlength=n_pts)
    keep_pt = (views >= opt.min_views) & (n_stations >= 2)
    keep_obs = keep_pt[pt_idx]
    new_id = np.cumsum(keep_pt) - 1
    return cam_idx[keep_obs], new_id[pt_idx[keep_obs]], X_world[keep_pt]


def _observe(opt: BlockOptions, rng: np.random.Generator, xy_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Measured photo coordinates: ``xy_true`` plus Gaussian noise and the options' gross errors."""
    xy = xy_true + rng.normal(0.0, 1.0, xy_true.shape) * opt.sigma_xy_mm
    n_obs = xy.shape[0]
    outlier = np.zeros(n_obs, dtype=bool)
    n_out = int(round(opt.gross_error_fraction * n_obs))
    if n_out:
        which = rng.choice(n_obs, n_out, replace=False)
        ang = rng.uniform(0, 2 * np.pi, n_out)
        size = opt.gross_error_size * (opt.pixel_size_mm if opt.noise_unit == "px" else 1.0)
        xy[which] += size * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        outlier[which] = True
    return xy, outlier


def _control(opt: BlockOptions, rng: np.random.Generator, X_world: np.ndarray, pt_idx: np.ndarray) -> dict:
    """Ground control and check points placed among the well-observed points (Block fields)."""
    views = np.bincount(pt_idx, minlength=X_world.shape[0])
    cand = np.flatnonzero(views >= min(opt.gcp_min_views, views.max()))
    if cand.size < opt.n_gcp + opt.n_check:
        cand = np.arange(X_world.shape[0])
    XYc = X_world[cand, :2] - np.asarray(opt.utm_offset[:2], dtype=np.float64)
    vis_lo, vis_hi = XYc.min(axis=0), XYc.max(axis=0)
    taken = np.zeros(cand.size, dtype=bool)
    g_local = _place(XYc, opt.n_gcp, opt.gcp_placement, vis_lo, vis_hi, taken)
    taken[g_local] = True
    q_local = _place(XYc, opt.n_check, opt.check_placement, vis_lo, vis_hi, taken)
    gcp_idx, check_idx = cand[g_local], cand[q_local]
    gsig = sigma3(opt.gcp_sigma, "gcp_sigma", allow_zero=True)
    gcp_sig = np.broadcast_to(gsig, (gcp_idx.size, 3)).copy()
    gcp_X = X_world[gcp_idx] + (rng.normal(0.0, 1.0, (gcp_idx.size, 3)) * gcp_sig if opt.gcp_noise else 0.0)
    return dict(gcp_idx=gcp_idx, gcp_X_world=gcp_X, gcp_sigma=gcp_sig, check_idx=check_idx,
                check_X_world=X_world[check_idx].copy())
