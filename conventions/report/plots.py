"""The report's plots: matplotlib (imported only when a plot is drawn), no pyplot state.

Fields the plots read from the records (``Record.extra``) and rows
    - Jacobian plot: records of section ``jacobians`` with a ``system``; one bar per
      (system, check), the check labelled with its ``library`` unless the check's name already
      says it (``opencv_rel``), the worst ``value`` over cases, log scale.
    - Error-against-noise plot: records of sections ``resection`` and ``adjustment`` with a
      noise level: ``extra["noise_px"]`` (a number: the standard deviation of the simulated image
      noise, pixels), or else a ``<sigma>px`` segment of the case id (``"nadir/100pt/0.5px/utm"``,
      as the resection section writes it). One panel per check (at most 4 per section: those with
      >= 2 noise levels, error units mm, urad, px first), one line per ``library``: the median
      over the cases at each noise level, with a min-max band (log scale unless a value is negative).
    - Time-against-size plot: benchmark rows' ``n`` (problem size; ``n_unit`` names it),
      ``median_s`` and ``iqr_s``; one panel per scenario, one line per (``group``, contender).

Every PNG carries the run's command, seed, machine and versions in its text chunks and a footer.
"""

from __future__ import annotations

import json
import math
import os
import re
import statistics
from pathlib import Path

from ..provenance import error_line

__all__ = ["ACCURACY_PLOTS", "PERFORMANCE_PLOT", "NOISE_FIELD", "NOISE_SECTIONS", "record_noise_px",
           "plot_jacobians", "plot_noise", "plot_times", "draw"]

ACCURACY_PLOTS = ("jacobian_disagreement.png", "error_vs_noise.png")
PERFORMANCE_PLOT = "time_vs_size.png"
NOISE_FIELD = "noise_px"
#: the sections whose records the error-against-noise plot draws
NOISE_SECTIONS = ("resection", "adjustment")
_FLOOR = 1e-18  # exact zeros drawn here on log axes



def _figure(width: float, height: float):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height + 0.35), dpi=100)
    # keep a strip at the bottom for the footer (command, seed, machine, versions)
    fig.set_layout_engine("constrained", rect=(0, 0.35 / (height + 0.35), 1, 1 - 0.35 / (height + 0.35)))
    return fig


def _footer(fig, meta: dict) -> None:
    v, m = meta["versions"], meta["machine"]
    fig.text(0.005, 0.005, f"{meta['command']} · seed {meta['seed']} · {meta['started_utc']}\n"
             f"{m['cpu']}, {m['cores_usable']} cores · numpy {v['numpy']}, scipy {v['scipy']}, cv2 {v['cv2']}, "
             f"pycolmap {v['pycolmap']}, gtsam {v['gtsam']}, pyceres {v['pyceres']}",
             fontsize=5.5, color="0.4", ha="left", va="bottom")


def _save(fig, path: Path, meta: dict) -> None:
    _footer(fig, meta)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png", metadata={
        "Software": f"conventions {meta['versions'].get('conventions')}",
        "Comment": json.dumps({k: meta[k] for k in ("command", "seed", "quick", "started_utc", "versions", "machine")}),
    })
    os.replace(tmp, path)


def _positive(v: float) -> float:
    return max(v, _FLOOR)


def plot_jacobians(records: list[dict], path: Path, meta: dict) -> bool:
    rs = [r for r in records if r["section"] == "jacobians" and r["check"] != "section_run"
          and r["system"] and r["value"] is not None and math.isfinite(r["value"])]
    if not rs:
        return False
    units = {r["unit"] for r in rs}
    worst: dict[tuple[str, str], float] = {}
    for r in rs:
        label = r["check"] + (f" ({r['library']})" if r["library"] and r["library"] not in r["check"] else "")
        label += f" [{r['unit']}]" if len(units) > 1 else ""
        k = (r["system"], label)
        worst[k] = max(worst.get(k, -math.inf), abs(r["value"]))
    systems = list(dict.fromkeys(k[0] for k in worst))
    series = list(dict.fromkeys(k[1] for k in worst))
    fig = _figure(max(6.0, 1.2 * len(systems) + 2), 4.2)
    ax = fig.add_subplot()
    width = 0.8 / len(series)
    for j, s in enumerate(series):
        xs = [i + (j - (len(series) - 1) / 2) * width for i, sy in enumerate(systems) if (sy, s) in worst]
        ys = [_positive(worst[(sy, s)]) for sy in systems if (sy, s) in worst]
        ax.bar(xs, ys, width=width, label=s)
    ax.set_yscale("log")
    ax.set_xticks(range(len(systems)), systems, rotation=20, ha="right")
    ax.set_ylabel("worst disagreement" + (f" [{units.pop()}]" if len(units) == 1 else ""))
    ax.set_title("Jacobian disagreement by rotation system and library", fontsize=9)
    ax.set_xlabel("rotation system (an exact zero is drawn at 1e-18)", fontsize=7)
    ax.grid(True, axis="y", which="major", alpha=0.3)
    ax.legend(fontsize=7, ncols=min(4, len(series)))
    _save(fig, path, meta)
    return True


_NOISE_SEGMENT = re.compile(r"^(\d+(?:\.\d*)?(?:e-?\d+)?)px$")
_UNIT_ORDER = ("mm", "m", "urad", "mrad", "rad", "deg", "px", "std")


def record_noise_px(r: dict) -> float | None:
    """The image noise sigma (px) of a record: ``extra["noise_px"]``, else a ``<sigma>px`` segment
    of its case id (``"nadir/100pt/0.5px/utm"`` -> 0.5); None when neither is there."""
    v = r["extra"].get(NOISE_FIELD) if isinstance(r.get("extra"), dict) else None
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    for seg in str(r.get("case", "")).split("/"):
        m = _NOISE_SEGMENT.match(seg)
        if m:
            return float(m.group(1))
    return None


def plot_noise(records: list[dict], path: Path, meta: dict, *, max_checks: int = 4) -> bool:
    """One row of panels per section (resection, adjustment), one panel per check (at most
    ``max_checks``, those with >= 2 noise levels, error units first), one line per library."""
    grid: list[tuple[str, str, str, list[dict]]] = []
    for sec in NOISE_SECTIONS:
        by_check: dict[tuple[str, str], list[dict]] = {}
        for r in records:
            if (r["section"] == sec and r["check"] != "section_run" and r["value"] is not None
                    and math.isfinite(r["value"]) and record_noise_px(r) is not None):
                by_check.setdefault((r["check"], r["unit"]), []).append(r)
        usable = [(k, g) for k, g in by_check.items() if len({record_noise_px(r) for r in g}) >= 2]
        usable.sort(key=lambda kg: _UNIT_ORDER.index(kg[0][1]) if kg[0][1] in _UNIT_ORDER else len(_UNIT_ORDER))
        grid += [(sec, check, unit, g) for (check, unit), g in usable[:max_checks]]
    if not grid:
        return False
    sections = list(dict.fromkeys(g[0] for g in grid))
    ncols = max(sum(1 for g in grid if g[0] == s) for s in sections)
    fig = _figure(4.2 * ncols, 3.6 * len(sections))
    axes = fig.subplots(len(sections), ncols, squeeze=False)
    col = {s: 0 for s in sections}
    used = set()
    for sec, check, unit, g in grid:
        i, j = sections.index(sec), col[sec]
        col[sec] += 1
        ax = axes[i][j]
        used.add((i, j))
        curves: dict[str, dict[float, list[float]]] = {}
        for r in g:
            c = curves.setdefault(r["library"] or r["system"] or "conventions", {})
            c.setdefault(record_noise_px(r), []).append(r["value"])
        positive = all(v >= 0 for c in curves.values() for vs in c.values() for v in vs)
        f = _positive if positive else float
        for label, c in curves.items():
            xs = sorted(c)
            (line,) = ax.plot(xs, [f(statistics.median(c[x])) for x in xs], marker="o", ms=3, label=label)
            if any(len(c[x]) > 1 for x in xs):
                ax.fill_between(xs, [f(min(c[x])) for x in xs], [f(max(c[x])) for x in xs],
                                color=line.get_color(), alpha=0.12, linewidth=0)
        if positive:
            ax.set_yscale("log")
        ax.set_xlabel("image noise sigma [px]", fontsize=8)
        ax.set_ylabel(f"median over cases, band min-max [{unit}]" if unit else "median over cases, band min-max",
                      fontsize=7)
        ax.set_title(f"{sec}: {check}", fontsize=9)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=6)
    for i in range(len(sections)):
        for j in range(ncols):
            if (i, j) not in used:
                axes[i][j].set_visible(False)
    _save(fig, path, meta)
    return True


def plot_times(rows: list[dict], path: Path, meta: dict) -> bool:
    if not rows:
        return False
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    ncols = min(3, len(scenarios))
    nrows = math.ceil(len(scenarios) / ncols)
    fig = _figure(5.0 * ncols, 4.0 * nrows)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, name in zip(axes, scenarios):
        rs = [r for r in rows if r["scenario"] == name]
        lines: dict[str, list[dict]] = {}
        for r in rs:
            label = (f"{r['group']}: " if r.get("group") else "") + r["contender"]
            lines.setdefault(label, []).append(r)
        for label, g in lines.items():
            g = sorted(g, key=lambda r: r["n"])
            ax.errorbar([r["n"] for r in g], [r["median_s"] for r in g],
                        yerr=[(r.get("iqr_s") or 0) / 2 for r in g], marker="o", ms=3, capsize=2, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        units = {r.get("n_unit") for r in rs} - {None}
        ax.set_xlabel("problem size n" + (f" [{units.pop()}]" if len(units) == 1 else ""))
        ax.set_ylabel("median time [s]")
        ax.set_title(name, fontsize=9)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes[len(scenarios):]:
        ax.set_visible(False)
    _save(fig, path, meta)
    return True


def draw(plot, data, path: Path, meta: dict, errors: dict[str, str]) -> bool:
    """Draw one plot; False when there is nothing to draw. A plot that raises is recorded in
    ``errors`` (a failure of the run, named like a check), never lost silently; in both cases a
    stale file from an earlier run is removed so it cannot misrepresent this one."""
    try:
        ok = plot(data, path, meta)
    except Exception as exc:
        errors[path.name] = error_line(exc)
        ok = False
    if not ok and path.exists():
        path.unlink()
    return ok
