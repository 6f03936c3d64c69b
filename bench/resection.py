"""Benchmark "resection": the project's space resection against cv2.solvePnP (ITERATIVE).

Cases (all contenders of a case get identical inputs, timed in the same run, interleaved: each
timing round runs every contender once, so a change of the machine's load hits all alike; the
median of the rounds after a warm-up that also excludes numba's compile time):

- ``single image, 100 points``: ``conventions.resect`` vs ``cv2.solvePnP(..., SOLVEPNP_ITERATIVE)``
  (each from scratch: its own DLT start, then Levenberg-Marquardt). Target of issue 5: no slower.
- ``single image, 100 points, flat ground``: the same on coplanar control (our planar start; OpenCV
  ITERATIVE uses its own homography start for planar points).
- ``400 images, 80-120 points each``: ``conventions.resect_batch`` (one call) vs a Python loop of
  ``cv2.solvePnP`` ITERATIVE over the images. Target: >= 10x faster.
- ``400 images, 12 points each``: the same with few control points per image.

Contenders of the project: ``conventions`` (the defaults: the compiled path; for the batch cases
``parallel=True``, shares of the images on one thread per core), ``conventions.serial``
(``parallel=False``: the images one after the other on the calling thread; batch cases) and
``conventions.numpy`` (``backend="numpy"``: the NumPy reference path, the "before" of the compiled
path). Every contender's own solution is compared with OpenCV's (the accuracy columns).

Timing: each round runs every contender for at least 0.2 s (``loops`` calls; the per-call mean is
the round's value), rounds interleaved, median of 9 rounds. Looping matters for the threaded
contender on this virtual machine: after a stretch of single-threaded work (the OpenCV loop) the
idle second vCPU takes milliseconds to be scheduled again, a cost the first call of a round pays
and a steady stream of calls does not.

Scenes: ``conventions.validation.resection.make_scene`` (nadir and 45-degree oblique images with
UTM-sized coordinates, 0.5 px noise; OpenCV gets the coordinates offset by an explicit local
origin, float64). Accuracy columns: the largest difference between the two solutions (mm, and in
our standard deviations) and the RMS reprojection of each.

Run: ``.venv/bin/python bench/resection.py`` (writes reports/resection_bench.json and .md), or
through the harness: ``conventions bench --scenarios resection``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

COMMAND = ".venv/bin/python bench/resection.py"

NOTES = (
    "Before the compiled path (reports/resection_bench.md of commit ca7c66e, the NumPy path that is now "
    "`backend=\"numpy\"`): single image 2.213 ms vs OpenCV 0.124 ms (0.06x); 400 images x 80-120 points "
    "91.9 ms vs 51.7 ms (0.56x); 400 x 12 points 51.9 ms vs 29.8 ms (0.57x). The `conventions.numpy` rows "
    "above re-measure that path in this run.",
    "The compiled path runs the reference path's algorithm (same start, steps, damping, convergence rule, "
    "covariance), so the iteration counts and the solutions are the same to rounding "
    "(tests/test_resection_fast.py); the accuracy columns are the same for every project contender.",
    "Per image of 100 points the compiled path takes about 15 us on one core (was 31 us; the serial row "
    "above, Python included): each pass over the points forms the normal equations as the Gram matrix "
    "of weighted Jacobian rows in SIMD lanes, the DLT moments and the duplicate check (a hash table, no "
    "sort) are vectorised or O(n), the rotations and their derivatives are computed in registers, the "
    "per-pass helpers are inlined, and the condition number comes from a Frobenius bound (eigenvalues "
    "only where the bound reaches the 1e12 warning level). perf (100-point images) still puts about 30 % "
    "of the compiled time in numba's reference counting (NRT_incref/decref) of the small arrays the "
    "per-image helpers pass around: the next thing to remove for a faster single thread.",
    "parallel=True (the default for batches from 4000 observations): contiguous shares of the images on "
    "a persistent pool of one Python thread per core (the calling thread takes the first share), the "
    "compiled kernel releasing the GIL. On this 2-core virtual machine it gave 1.1x to 1.6x over one "
    "thread across this session's runs: the gain depends on the host scheduling the second vCPU "
    "promptly, which it does not always do (see the timing note in the module docstring).",
)


def _scenes(n_images: int, n_lo: int, n_hi: int, rng):
    from conventions.validation.resection import make_scene

    out = []
    for c in range(n_images):
        n = int(rng.integers(n_lo, n_hi + 1))
        out.append(make_scene("nadir" if c % 2 == 0 else "oblique", n, 0.5, utm=True, rng=rng))
    return out


def _cv_pose(cv2, inp):
    X, uv, K, dist = inp
    ok, rvec, tvec = cv2.solvePnP(X, uv, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    return rvec, tvec


def _time_interleaved(fns: dict, repeat: int, warmup: int, min_time: float) -> dict:
    """``conventions.bench.time_call``'s statistics for each of ``fns``, timed in interleaved
    rounds (round r runs every contender ``loops`` times, the same contender order each round)."""
    loops = {}
    for name, fn in fns.items():
        for _ in range(warmup):
            fn()
        t0 = time.perf_counter()
        fn()
        one = max(time.perf_counter() - t0, 1e-9)
        loops[name] = max(1, int(np.ceil(min_time / one))) if min_time > 0 else 1
    times: dict[str, list] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(loops[name]):
                fn()
            times[name].append((time.perf_counter() - t0) / loops[name])
    out = {}
    for name, t in times.items():
        t = np.asarray(t)
        q1, q3 = np.percentile(t, [25, 75])
        out[name] = {"median_s": float(np.median(t)), "min_s": float(t.min()), "max_s": float(t.max()),
                     "iqr_s": float(q3 - q1), "runs": int(repeat), "loops": int(loops[name])}
    return out


def run(config: dict) -> list[dict]:
    """Rows of the scenario (``config``: ``quick``, ``seed``)."""
    import cv2

    from conventions import resect, resect_batch
    from conventions.validation.resection import _cv_inputs, _from_cv, _rms_px

    quick = bool(config.get("quick", False))
    rng = np.random.default_rng(int(config.get("seed", 0)))
    repeat = 3 if quick else 9
    rows: list[dict] = []

    # --- single image -------------------------------------------------------------------------
    n1 = 20 if quick else 100
    from conventions.validation.resection import make_scene

    singles = [(f"single image, {n1} points", _scenes(1, n1, n1, rng)[0]),
               # flat ground seen from above (the planar start); its own generator keeps the other scenes
               (f"single image, {n1} points, flat ground",
                make_scene("planar", n1, 0.5, utm=True, rng=np.random.default_rng(int(config.get("seed", 0)) + 1)))]
    for case, sc in singles:
        inp = _cv_inputs(sc)
        fns = {"conventions": lambda: resect(sc.xy_photo, sc.X_world, sc.interior),
               "conventions.numpy": lambda: resect(sc.xy_photo, sc.X_world, sc.interior, backend="numpy"),
               "opencv-iterative": lambda: _cv_pose(cv2, inp)}
        times = _time_interleaved(fns, repeat=repeat, warmup=3, min_time=0.0 if quick else 0.2)
        cv_ext = _from_cv(sc, *_cv_pose(cv2, inp))
        for contender, t in times.items():
            ours = resect(sc.xy_photo, sc.X_world, sc.interior,
                          backend="numpy" if contender == "conventions.numpy" else "numba")
            dpos = cv_ext.position - ours.exterior.position
            acc = {"diff_mm": float(np.linalg.norm(dpos) * 1000),
                   "diff_over_std": float(np.max(np.abs(dpos) / ours.std[:3])),
                   "rms_px_ours": _rms_px(sc, ours.exterior), "rms_px_opencv": _rms_px(sc, cv_ext),
                   "iterations_ours": int(ours.iterations), "converged": bool(ours.converged), "start": str(ours.start)}
            rows.append({"scenario": "resection", "case": case, "contender": contender, "n": n1, "n_unit": "points",
                         "group": "single image" + (", flat ground" if "flat" in case else ""), **t, **acc})

    # --- batched block ------------------------------------------------------------------------
    C = 10 if quick else 400
    for lo, hi in ((8, 12),) if quick else ((80, 120), (12, 12)):
        scenes = _scenes(C, lo, hi, rng)
        xy = np.concatenate([s.xy_photo for s in scenes])
        X = np.concatenate([s.X_world for s in scenes])
        cam = np.concatenate([np.full(len(s.X_world), k) for k, s in enumerate(scenes)])
        interior = scenes[0].interior
        inputs = [_cv_inputs(s) for s in scenes]

        fns = {"conventions": lambda: resect_batch(xy, X, cam, interior),
               "conventions.serial": lambda: resect_batch(xy, X, cam, interior, parallel=False),
               "conventions.numpy": lambda: resect_batch(xy, X, cam, interior, backend="numpy"),
               "opencv-iterative": lambda: [_cv_pose(cv2, i) for i in inputs]}
        times = _time_interleaved(fns, repeat=repeat, warmup=2, min_time=0.0 if quick else 0.2)
        cvr = fns["opencv-iterative"]()
        cv_ext = [_from_cv(s, *cvr[k]) for k, s in enumerate(scenes)]
        rms_cv = [_rms_px(s, e) for s, e in zip(scenes, cv_ext)]
        case = f"{C} images, {lo}-{hi} points each" if lo != hi else f"{C} images, {lo} points each"
        for contender, t in times.items():
            res = fns["conventions" if contender == "opencv-iterative" else contender]()
            d_mm, d_std, rms_us = [], [], []
            for k, s in enumerate(scenes):
                d = cv_ext[k].position - res.positions[k]
                d_mm.append(np.linalg.norm(d) * 1000.0)
                d_std.append(np.max(np.abs(d) / res.std[k, :3]))
                rms_us.append(float(np.sqrt(np.mean(res.residuals[cam == k] ** 2)) / interior.pixel_size))
            acc = {"converged": int(np.sum(res.converged)), "images": C, "observations": int(xy.shape[0]),
                   "max_diff_mm": float(np.max(d_mm)), "rms_diff_mm": float(np.sqrt(np.mean(np.square(d_mm)))),
                   "max_diff_over_std": float(np.max(d_std)),
                   "mean_rms_px_ours": float(np.mean(rms_us)), "mean_rms_px_opencv": float(np.mean(rms_cv))}
            rows.append({"scenario": "resection", "case": case, "contender": contender, "n": int(xy.shape[0]),
                         "n_unit": "observations",
                         "group": f"block, {lo}-{hi} points" if lo != hi else f"block, {lo} points", **t, **acc})
    return rows


def _markdown(doc: dict) -> str:
    lines = ["# Resection benchmark", "", f"Command: `{doc['command']}`  ", f"Date (UTC): {doc['date']}  ",
             f"Machine: {doc['machine']}  ", f"Versions: {doc['versions']}  ",
             f"Load average (1, 5, 15 min) before the run: {doc['load_before']}, after: {doc['load_after']} "
             "(2 cores shared with other agents' work)", "",
             "Medians of repeated runs after warm-up (numba's compile time excluded by the warm-up); all "
             "contenders of a case on identical inputs in the same run, timed in interleaved rounds. "
             "`conventions` is the default (compiled; batches on one thread per core); `conventions.serial` "
             "the same with `parallel=False`; `conventions.numpy` the NumPy reference path (the implementation "
             "before the compiled path). Each round runs a contender for >= 0.2 s and takes the mean per call. Accuracy: each contender's solution against OpenCV's (mm; in our standard "
             "deviations) and the RMS reprojection of both (px).", "",
             "| case | contender | median | IQR | speed-up vs OpenCV | accuracy |", "|---|---|---|---|---|---|"]
    by_case: dict[str, dict] = {}
    for r in doc["rows"]:
        by_case.setdefault(r["case"], {})[r["contender"]] = r
    for case, d in by_case.items():
        cv = d["opencv-iterative"]["median_s"]
        for name, r in d.items():
            acc = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in r.items()
                   if k in ("diff_mm", "diff_over_std", "rms_px_ours", "rms_px_opencv", "max_diff_mm", "rms_diff_mm",
                            "max_diff_over_std", "mean_rms_px_ours", "mean_rms_px_opencv", "converged",
                            "iterations_ours", "start")}
            lines.append(f"| {case} | {name} | {r['median_s'] * 1e3:.3f} ms | {r['iqr_s'] * 1e3:.3f} ms | "
                         f"{cv / r['median_s']:.2f}x | {acc} |")
    lines += ["", "Targets of issue 5: single image no slower than cv2.solvePnP ITERATIVE; 400 images batched "
              ">= 10x faster than the loop. See the verdict lines below.", ""]
    for line in doc["verdict"]:
        lines.append(f"- {line}")
    lines += ["", "Notes:", ""] + [f"- {n}" for n in NOTES]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from conventions.bench import library_versions, machine_info

    quick = "--quick" in (argv or sys.argv[1:])
    load_before = [round(x, 2) for x in os.getloadavg()]
    rows = run({"quick": quick, "seed": 0})
    load_after = [round(x, 2) for x in os.getloadavg()]
    verdict = []
    by_case: dict[str, dict] = {}
    for r in rows:
        by_case.setdefault(r["case"], {})[r["contender"]] = r
    for case, d in by_case.items():
        ratio = d["opencv-iterative"]["median_s"] / d["conventions"]["median_s"]
        target = 1.0 if case.startswith("single") else 10.0
        verdict.append(f"{case}: conventions is {ratio:.2f}x the speed of OpenCV (target >= {target:g}x): "
                       + ("MET" if ratio >= target else "NOT MET"))
        if "conventions.serial" in d:
            rp = d["opencv-iterative"]["median_s"] / d["conventions.serial"]["median_s"]
            verdict.append(f"{case}: on one thread (parallel=False) {rp:.2f}x (informational)")
    doc = {"command": COMMAND + (" --quick" if quick else ""), "date": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
           "machine": machine_info(), "versions": library_versions(), "load_before": load_before,
           "load_after": load_after, "rows": rows, "verdict": verdict, "notes": list(NOTES)}
    out = Path(__file__).resolve().parents[1] / "reports"
    out.mkdir(exist_ok=True)
    stem = "resection_bench" + ("_quick" if quick else "")
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out / f"{stem}.md").write_text(_markdown(doc))
    print(_markdown(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
