"""The main job: ``conventions report`` (accuracy + performance, gated) and ``conventions validate``.

``conventions report`` runs every validation section of :data:`conventions.validation.SECTIONS`
(in that order) and every benchmark scenario ``bench/<name>.py`` (see :mod:`conventions.bench`),
with the config ``{"seed": SEED, "quick": QUICK}``, and writes to ``--out`` (default ``reports/``):

- ``accuracy.json`` / ``accuracy.md``: every record with its tolerance, status and reason; a
  one-paragraph summary at the top of the Markdown; one table per section; the plots;
- ``jacobian_disagreement.png``: Jacobian disagreement by rotation system and library/check;
- ``error_vs_noise.png``: resection and adjustment errors against the image noise;
- ``performance.json`` / ``performance.md`` / ``time_vs_size.png``: median times, spreads, the
  ratios between contenders of the same case, time against problem size (and, with
  ``--compare BASELINE.json``, the regressions against a baseline).

Every file records the library versions, the machine, the seed and the command (PNG files in
their text chunks and a footer line). A progress display on stderr (``[i/n] name ... elapsed``)
shows where a long run is.

``conventions validate`` runs the sections only, on the quick case set unless ``--full``; it
prints the summary and writes the accuracy files only when ``--out DIR`` is given (so it never
overwrites the committed ``reports/`` with a partial run).

The gate
    A record passes when ``value <= tolerance``, with the tolerance looked up as
    ``tolerances[record.tolerance]`` (``"section.key"``) in ``conventions/tolerances.toml``,
    overridden by ``--tolerances FILE`` (a TOML file with any subset of the same keys; an
    unknown key, a non-numeric or negative value is an error naming it). A record with
    ``tolerance=None`` is informational. It FAILS when the value exceeds its tolerance, when its
    key is not in the tolerance file, or when the value is NaN/inf. A section that is missing
    (module not importable), raises, returns no records or returns something that is not a
    Record is a FAILED check named ``<section>/section_run`` with the error. A benchmark scenario
    that is missing or raises fails the same way (in the performance report). The exit code is
    1 when anything failed (each failed check named on stderr and in the summary), 2 for a usage
    error (bad tolerance file, unknown section), else 0.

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
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import difflib
import json
import importlib
import math
import os
import re
import shlex
import statistics
import sys
import time
import traceback
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Sequence

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the tomli backport (a dependency there, see pyproject.toml)
    import tomli as tomllib

from . import bench as _bench
from .bench import Progress, is_project
from .provenance import plain_json as _plain

__all__ = [
    "DEFAULT_TOLERANCES",
    "load_tolerances",
    "run_sections",
    "gate",
    "accuracy_document",
    "performance_document",
    "write_accuracy",
    "write_performance",
    "add_report_arguments",
    "run_report",
    "add_validate_arguments",
    "run_validate",
]

#: the packaged tolerance file (the defaults of the gate)
DEFAULT_TOLERANCES = "conventions/tolerances.toml"

ACCURACY_PLOTS = ("jacobian_disagreement.png", "error_vs_noise.png")
PERFORMANCE_PLOT = "time_vs_size.png"
NOISE_FIELD = "noise_px"
_NOISE_SECTIONS = ("resection", "adjustment")
_FLOOR = 1e-18  # exact zeros drawn here on log axes


# --------------------------------------------------------------------------------------------
# Tolerances


def _flatten(table: dict, prefix: str, source: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + ".", source))
            continue
        if not prefix:
            raise ValueError(f"tolerance {key!r} in {source} must sit in a [section] table")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"tolerance {key!r} in {source} must be a number, got {v!r}")
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"tolerance {key!r} in {source} must be finite and >= 0, got {v!r}")
        out[key] = float(v)
    return out


def _read_toml(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"tolerance file {source} is not valid TOML: {exc}") from None


def _default_tolerance_text() -> str:
    """The packaged tolerance file's text (a seam for tests)."""
    return resources.files("conventions").joinpath("tolerances.toml").read_text(encoding="utf-8")


def load_tolerances(path: str | os.PathLike | None = None) -> tuple[dict[str, float], dict[str, float]]:
    """The effective tolerances ``{"section.key": value}`` and the overrides taken from ``path``.

    Defaults come from the packaged ``conventions/tolerances.toml``; ``path`` (optional) is a
    TOML file with any subset of its keys. Raises ValueError naming the file and key(s) for an
    unreadable or invalid file, an unknown key, or a value that is not a finite number >= 0.
    """
    default_text = _default_tolerance_text()
    defaults = _flatten(_read_toml(default_text, DEFAULT_TOLERANCES), "", DEFAULT_TOLERANCES)
    if path is None:
        return dict(defaults), {}
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read tolerance file {str(p)!r}: {exc.strerror or exc}") from None
    overrides = _flatten(_read_toml(text, repr(str(p))), "", repr(str(p)))
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        hints = [f"{k} -> {m[0]}" for k in unknown if (m := difflib.get_close_matches(k, defaults, n=1))]
        raise ValueError(
            f"unknown tolerance key(s) in {str(p)!r}: {', '.join(unknown)}"
            + (f" (did you mean {'; '.join(hints)}?)" if hints else "")
            + f" (known keys: {', '.join(sorted(defaults)) or 'none'})"
        )
    return {**defaults, **overrides}, overrides


# --------------------------------------------------------------------------------------------
# Running the sections


def _failure(section: str, reason: str, exc: BaseException | None = None) -> dict:
    """A failed check standing for a section that could not produce its records."""
    extra: dict[str, Any] = {}
    if exc is not None:
        extra = {"error": f"{type(exc).__name__}: {exc}",
                 "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))}
    return {"section": section, "check": "section_run", "case": "-", "value": None, "unit": "",
            "tolerance": None, "system": None, "library": None, "extra": extra,
            "status": "fail", "limit": None, "reason": reason}


def _record_dict(rec: Any, section: str, index: int) -> dict:
    """A plain dict of one Record; ValueError/TypeError naming what is wrong with it."""
    from .validation import Record

    if not isinstance(rec, Record):
        raise TypeError(f"item {index} is a {type(rec).__name__}, not a conventions.validation.Record")
    d = rec.to_dict()
    for k in ("section", "check", "case", "unit"):
        if not isinstance(d[k], str):
            raise TypeError(f"record {index} ({d.get('check')!r}): {k} must be a str, got {d[k]!r}")
    if d["tolerance"] is not None and not isinstance(d["tolerance"], str):
        raise TypeError(f"record {index} ({d['check']!r}): tolerance must be a 'section.key' str or None, got {d['tolerance']!r}")
    try:
        value = float(d["value"])
    except (TypeError, ValueError):
        raise TypeError(f"record {index} ({d['check']!r}, {d['case']!r}): value must be a number, got {d['value']!r}") from None
    d["value"] = value
    if not isinstance(d["extra"], dict):
        raise TypeError(f"record {index} ({d['check']!r}): extra must be a dict, got {type(d['extra']).__name__}")
    d["extra"] = _plain(d["extra"])
    if d["section"] != section:  # grouped under the section that produced it; the claim is kept
        d["extra"] = {**d["extra"], "declared_section": d["section"]}
        d["section"] = section
    return d


def _section_records(name: str, config: dict) -> tuple[list[dict], list[dict]]:
    """(good record dicts, failure dicts) of one section; never raises for the section's faults."""
    from .validation import SECTIONS

    target = SECTIONS.get(name)
    if target is None:
        return [], [_failure(name, f"section {name!r} is not in conventions.validation.SECTIONS")]
    module_name, func_name = target.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name:
            return [], [_failure(name, f"section {name!r} is missing: module {module_name} not found", exc)]
        return [], [_failure(name, f"section {name!r} raised on import {_bench.error_line(exc)}", exc)]
    except Exception as exc:
        return [], [_failure(name, f"section {name!r} raised on import {_bench.error_line(exc)}", exc)]
    fn = getattr(module, func_name, None)
    if not callable(fn):
        return [], [_failure(name, f"section {name!r} is missing: {module_name} has no function {func_name}(config)")]
    try:
        out = fn(dict(config))
    except (Exception, SystemExit) as exc:  # a raising section is a failed check, never a skip
        return [], [_failure(name, f"section {name!r} raised {_bench.error_line(exc)}", exc)]
    if not isinstance(out, (list, tuple)):
        return [], [_failure(name, f"section {name!r} returned a {type(out).__name__}, not a list of Records")]
    if not out:
        return [], [_failure(name, f"section {name!r} returned no records (a check that checks nothing)")]
    good, bad = [], []
    for i, rec in enumerate(out):
        try:
            good.append(_record_dict(rec, name, i))
        except (TypeError, ValueError) as exc:
            why = _bench.error_line(exc).split(": ", 1)[1]
            bad.append(_failure(name, f"section {name!r} returned a bad record: {why}", exc))
    return good, bad


def run_sections(
    names: Sequence[str], config: dict, *, progress: Progress | None = None
) -> tuple[list[dict], list[dict]]:
    """Run each validation section with a copy of ``config``.

    Returns ``(records, sections)``: plain record dicts (not yet gated; a section that failed to
    run, or returned a bad item, contributes a failed ``section_run`` record naming the error) and
    per-section ``{name, status ("ok"|"failed"), records, seconds, error}``.
    """
    records: list[dict] = []
    sections: list[dict] = []
    for name in names:
        t0 = time.perf_counter()
        with (progress.step(name) if progress is not None else contextlib.nullcontext()) as step:
            with contextlib.redirect_stdout(sys.stderr):  # stdout carries the summary only
                good, bad = _section_records(name, config)
            entry = {"name": name, "status": "failed" if bad else "ok", "records": len(good),
                     "seconds": 0.0, "error": "; ".join(r["reason"] for r in bad) or None}
            if step is not None:
                step.note = f"ok, {len(good)} records" if not bad else f"FAILED: {entry['error']}"
        entry["seconds"] = time.perf_counter() - t0
        records.extend(good + bad)
        sections.append(entry)
    return records, sections


# --------------------------------------------------------------------------------------------
# The gate


def gate(records: Iterable[dict], tolerances: dict[str, float]) -> list[dict]:
    """Each record with ``status`` ("pass" | "fail" | "info"), ``limit`` and ``reason`` set.

    Records already failed (a section that did not run) keep their status.
    """
    out = []
    for r in records:
        r = dict(r)
        if r.get("status") == "fail":
            out.append(r)
            continue
        key = r.get("tolerance")
        value = r.get("value")
        if key is None:
            r.update(status="info", limit=None, reason="informational (no tolerance)")
        elif key not in tolerances:
            r.update(status="fail", limit=None, reason=f"no tolerance key {key!r} in the tolerance file")
        elif value is None or not math.isfinite(value):
            r.update(status="fail", limit=tolerances[key], reason=f"value is {value} (not a finite number)")
        elif value <= tolerances[key]:
            r.update(status="pass", limit=tolerances[key], reason="")
        else:
            r.update(status="fail", limit=tolerances[key],
                     reason=f"{_fmt(value)} {r['unit']} > {_fmt(tolerances[key])} ({key})".replace("  ", " "))
        out.append(r)
    return out


def check_id(r: dict) -> str:
    """``section/check [case, system, library]``: how a check is named on stderr and in reports."""
    where = ", ".join(str(x) for x in (r.get("case"), r.get("system"), r.get("library")) if x not in (None, "", "-"))
    return f"{r['section']}/{r['check']}" + (f" [{where}]" if where else "")


# --------------------------------------------------------------------------------------------
# Run facts


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _command(args: argparse.Namespace, name: str) -> str:
    """The effective command, every option spelled out (defaults included)."""
    parts = ["conventions", name]
    if getattr(args, "out", None) is not None:
        parts += ["--out", str(args.out)]
    if getattr(args, "tolerances", None):
        parts += ["--tolerances", str(args.tolerances)]
    parts += ["--seed", str(args.seed)]
    if name == "validate":
        parts += ["--full"] if getattr(args, "full", False) else ["--quick"]
    elif args.quick:
        parts += ["--quick"]
    if getattr(args, "sections", None):
        parts += ["--sections", ",".join(args.sections)]
    if getattr(args, "no_bench", False):
        parts += ["--no-bench"]
    if name in ("report", "bench") and not getattr(args, "no_bench", False):
        if args.bench_dir != "bench":
            parts += ["--bench-dir", str(args.bench_dir)]
        if args.scenarios:
            parts += ["--scenarios", ",".join(args.scenarios)]
        if args.compare:
            parts += ["--compare", str(args.compare), "--threshold", str(args.threshold)]
    if getattr(args, "save_baseline", None):
        parts += ["--save-baseline", str(args.save_baseline)]
    return shlex.join(parts)


def run_meta(args: argparse.Namespace, name: str, *, quick: bool) -> dict:
    """Versions, machine, seed, command and start time of this run."""
    return {
        "command": _command(args, name),
        "argv": list(sys.argv),
        "seed": int(args.seed),
        "quick": bool(quick),
        "started_utc": _utc_now(),
        "versions": _bench.library_versions(),
        "machine": _bench.machine_info(),
        "git": _bench.git_info(),
    }


# --------------------------------------------------------------------------------------------
# Documents


def accuracy_document(records: list[dict], sections: list[dict], meta: dict, *,
                      tolerances: dict[str, float], overrides: dict[str, float],
                      tolerance_file: str | None) -> dict:
    """The accuracy JSON: summary, per-section status, failures, every gated record, tolerances."""
    gated = [r for r in records if r["status"] in ("pass", "fail") and r["check"] != "section_run"]
    failures = [r for r in records if r["status"] == "fail"]
    per_section = []
    for s in sections:
        rs = [r for r in records if r["section"] == s["name"] or (r["check"] == "section_run" and r["section"] == s["name"])]
        per_section.append({**s,
                            "passed": sum(r["status"] == "pass" for r in rs),
                            "failed": sum(r["status"] == "fail" and r["check"] != "section_run" for r in rs),
                            "info": sum(r["status"] == "info" for r in rs)})
    used = {r["tolerance"] for r in records if r.get("tolerance")}
    return {
        "schema": "conventions.accuracy/1",
        "passed": not failures,
        "summary": {
            "sections": len(sections),
            "sections_failed": [s["name"] for s in sections if s["status"] != "ok"],
            "records": sum(1 for r in records if r["check"] != "section_run" or r["status"] != "fail"),
            "gated": len(gated),
            "passed": sum(r["status"] == "pass" for r in records),
            "failed": len(failures),
            "informational": sum(r["status"] == "info" for r in records),
        },
        "sections": per_section,
        "failures": [{"id": check_id(r), "section": r["section"], "check": r["check"], "case": r["case"],
                      "system": r["system"], "library": r["library"], "value": r["value"], "unit": r["unit"],
                      "tolerance": r["tolerance"], "limit": r["limit"], "reason": r["reason"]} for r in failures],
        "records": records,
        "tolerances": {"file": tolerance_file, "defaults": DEFAULT_TOLERANCES, "overrides": overrides,
                       "effective": tolerances, "unused": sorted(set(tolerances) - used)},
        "meta": meta,
    }


def performance_document(result: _bench.BenchResult, meta: dict, *, comparison: dict | None) -> dict:
    """The performance JSON: scenarios (status, error), rows with ratios, optional comparison."""
    regressions = [c for c in (comparison or {}).get("rows", []) if c["status"] == "regression"]
    # a comparison that compared nothing (a quick run against a full-size baseline) is a failure
    empty = comparison is not None and not any(c["ratio"] is not None for c in comparison["rows"])
    if comparison is not None:
        comparison["common_rows"] = sum(c["ratio"] is not None for c in comparison["rows"])
    return {
        "schema": "conventions.performance/1",
        "passed": not result.failures and not regressions and not empty,
        "summary": {"scenarios": len(result.scenarios), "scenarios_failed": [s["name"] for s in result.failures],
                    "rows": len(result.rows), "regressions": len(regressions)},
        "scenarios": result.scenarios,
        "rows": result.rows,
        "comparison": comparison,
        "meta": meta,
    }


# --------------------------------------------------------------------------------------------
# Markdown


def _fmt(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    a = abs(v)
    return f"{v:.2e}" if (a < 1e-3 or a >= 1e5) else f"{v:.4g}"


def _fmt_s(s: float | None) -> str:
    if s is None:
        return "n/a"
    if s >= 1:
        return f"{s:.3g} s"
    if s >= 1e-3:
        return f"{s * 1e3:.3g} ms"
    return f"{s * 1e6:.3g} µs"


def _cell(x: Any) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return lines + [""]


def _meta_lines(meta: dict) -> list[str]:
    m, v = meta["machine"], meta["versions"]
    git = meta.get("git") or {}
    commit = git.get("commit")
    rows = [
        ("command", f"`{meta['command']}`"),
        ("seed", meta["seed"]),
        ("case set", "quick" if meta["quick"] else "full"),
        ("started (UTC)", meta["started_utc"]),
        ("duration", f"{meta.get('seconds', 0):.1f} s"),
        ("git commit", "n/a" if not commit else commit[:12] + (" (with uncommitted changes)" if git.get("dirty") else "")),
        ("machine", f"{m['cpu']}, {m['cores_usable']} of {m['cores']} cores usable, "
                    f"{m['memory_gib']} GiB, {m['platform']}"),
        ("versions", ", ".join(f"{k} {val}" for k, val in v.items())),
    ]
    return ["## Run", ""] + _table(("", ""), rows)


def _section_phrase(s: dict) -> str:
    if s["status"] != "ok":
        return f"`{s['name']}` did not run ({s['error']})"
    g = s["passed"] + s["failed"]
    return f"`{s['name']}` {s['passed']}/{g} passed" + (f" ({s['info']} informational)" if s["info"] else "")


def _noise_note(records: list[dict]) -> list[str]:
    """Which sections gave the error-against-noise plot its noise levels, and which did not."""
    bits = []
    for sec in _NOISE_SECTIONS:
        levels = {record_noise_px(r) for r in records if r["section"] == sec and r["check"] != "section_run"}
        levels.discard(None)
        if not any(r["section"] == sec for r in records):
            continue
        if len(levels) >= 2:
            bits.append(f"{sec}: noise levels {', '.join(_fmt(x) for x in sorted(levels))} px")
        else:
            bits.append(f"{sec}: {'one noise level' if levels else 'no noise level'} in its records, not plotted "
                        f"(the plot needs `extra[\"{NOISE_FIELD}\"]` or a `<sigma>px` case segment at >= 2 levels)")
    return [("Error against noise: " + "; ".join(bits) + "."), ""] if bits else []


def accuracy_markdown(doc: dict) -> str:
    """accuracy.md: summary paragraph, run facts, per-section status, failures, tables, plots."""
    s, meta = doc["summary"], doc["meta"]
    tol = doc["tolerances"]
    tol_src = "`conventions/tolerances.toml`" + (f" overridden by `{tol['file']}`" if tol["file"] else "")
    sections_phrase = "; ".join(_section_phrase(x) for x in doc["sections"])
    if doc["passed"]:
        head = (f"**PASSED.** All {s['gated']} gated checks of the {s['sections']} sections run are within "
                f"their tolerances ({tol_src}): {sections_phrase}. {s['informational']} informational rows "
                "are shown but not gated.")
    else:
        names = [f["id"] for f in doc["failures"]]
        shown = ", ".join(f"`{n}`" for n in names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
        head = (f"**FAILED.** {s['failed']} failed check(s): {shown}. By section: {sections_phrase}. "
                f"Tolerances: {tol_src}. {s['passed']} checks passed.")
    head += (f" Seed {meta['seed']}, {'quick' if meta['quick'] else 'full'} case set, "
             f"{meta.get('seconds', 0):.0f} s on {meta['machine']['cores_usable']} cores.")
    lines = ["# Accuracy report", "", head, ""]
    lines += ["## Sections", ""]
    lines += _table(("section", "status", "records", "passed", "failed", "informational", "time"),
                    [(x["name"], "ok" if x["status"] == "ok" else "**did not run**", x["records"], x["passed"],
                      x["failed"], x["info"], f"{x['seconds']:.1f} s") for x in doc["sections"]])
    if doc["failures"]:
        lines += ["## Failed checks", ""]
        lines += _table(("check", "value", "tolerance", "reason"),
                        [(f["id"], _fmt(f["value"]) + (f" {f['unit']}" if f["unit"] else ""),
                          f"{_fmt(f['limit'])} (`{f['tolerance']}`)" if f["tolerance"] else "n/a", f["reason"])
                         for f in doc["failures"]])
    plots = doc.get("plots") or {}
    if any(plots.values()):
        lines += ["## Plots", ""]
        for name, title in (("jacobian_disagreement.png", "Jacobian disagreement by system and library"),
                            ("error_vs_noise.png", "Resection and adjustment error against noise")):
            if plots.get(name):
                lines += [f"### {title}", "", f"![{title}]({name})", ""]
        lines += _noise_note(doc["records"])
    for sec in doc["sections"]:
        rs = [r for r in doc["records"] if r["section"] == sec["name"] and r["check"] != "section_run"]
        lines += [f"## {sec['name']}", ""]
        if sec["status"] != "ok":
            lines += [f"**Did not run**: {sec['error']}", ""]
        if not rs:
            continue
        groups: dict[tuple, list[dict]] = {}
        for r in rs:
            groups.setdefault((r["check"], r["system"], r["library"], r["unit"], r["tolerance"]), []).append(r)
        table = []
        for (check, system, library, unit, key), g in groups.items():
            worst = max(g, key=lambda r: math.inf if r["value"] is None or not math.isfinite(r["value"]) else r["value"])
            nfail = sum(r["status"] == "fail" for r in g)
            status = ("❌ FAIL" + (f" ({nfail}/{len(g)})" if len(g) > 1 else "")) if nfail else \
                     ("✅ pass" if worst["status"] == "pass" else "info")
            table.append((check, system or "", library or "", len(g), f"{_fmt(worst['value'])} {unit}".strip(),
                          f"{_fmt(worst['limit'])}" if key else "", status, worst["case"]))
        lines += _table(("check", "system", "library", "cases", "worst", "tolerance", "status", "worst case"), table)
    lines += _meta_lines(meta)
    lines += [f"Tolerances: {tol_src}; every record, with its tolerance key, is in `accuracy.json`."
              + (f" Tolerance keys no record used: {', '.join('`' + k + '`' for k in tol['unused'])}." if tol["unused"] else ""), ""]
    return "\n".join(lines)


def _head_to_head(rows: list[dict]) -> dict[str, list[float]]:
    """peer -> speed-ups of the project over that peer, one per case: the peer's median over the
    fastest project row's median. Rows with ``"reference": true`` (a bound such as a memory copy)
    are not peers."""
    out: dict[str, list[float]] = {}
    cases: dict[tuple, list[dict]] = {}
    for r in rows:
        cases.setdefault((r["scenario"], r["case"]), []).append(r)
    for group in cases.values():
        ours = [r["median_s"] for r in group if is_project(r["contender"])]
        if not ours:
            continue
        for r in group:
            if not is_project(r["contender"]) and not r.get("reference"):
                out.setdefault(r["contender"], []).append(r["median_s"] / min(ours))
    return out


def _baseline_mode(comp: dict, meta: dict) -> str:
    bq = (comp.get("baseline_meta") or {}).get("quick")
    if bq is None or bool(bq) == bool(meta["quick"]):
        return ""
    return f" (the baseline has {'quick' if bq else 'full'} sizes, this run {'quick' if meta['quick'] else 'full'} ones)"


def performance_markdown(doc: dict) -> str:
    """performance.md: summary paragraph, run facts, a table per scenario, plot, comparison."""
    meta, rows = doc["meta"], doc["rows"]
    ok = [s["name"] for s in doc["scenarios"] if s["status"] == "ok"]
    bad = [s for s in doc["scenarios"] if s["status"] != "ok"]
    parts = []
    if not bad:
        parts.append(f"**All {len(ok)} benchmark scenarios ran** ({', '.join(ok)}; {len(rows)} timings).")
    else:
        parts.append(f"**FAILED: {len(bad)} of {len(doc['scenarios'])} benchmark scenarios did not run** ("
                     + "; ".join(f"`{s['name']}`: {s['error']}" for s in bad) + ")."
                     + (f" {', '.join(ok)} ran ({len(rows)} timings)." if ok else ""))
    h2h = _head_to_head(rows)
    if h2h:
        bits = []
        for peer, ratios in sorted(h2h.items()):
            wins = sum(x > 1 for x in ratios)
            med = sorted(ratios)[len(ratios) // 2]
            bits.append(f"faster than {peer} in {wins} of {len(ratios)} cases (median speed-up {med:.3g}×)")
        parts.append("Head to head (the fastest project variant of each case), the project is " + "; ".join(bits) + ".")
    parts.append("Times are medians of repeated runs after warm-up; all contenders of a case ran on identical "
                 "inputs in this run, and ratios are formed only within a case.")
    for k, v in (doc.get("plot_errors") or {}).items():
        parts.append(f"**FAILED: plot `{k}`**: {v}.")
    comp = doc.get("comparison")
    if comp:
        regs = [c for c in comp["rows"] if c["status"] == "regression"]
        if not comp.get("common_rows"):
            parts.append(f"**FAILED: nothing compared**: no row (scenario, case, contender) in common with the "
                         f"baseline `{comp['baseline']}`{_baseline_mode(comp, meta)}.")
        else:
            parts.append(f"Against the baseline `{comp['baseline']}`: {len(regs)} regression(s) beyond "
                         f"{comp['threshold'] * 100:.0f} % in {comp['common_rows']} rows in common" + (": " + ", ".join(
                             f"`{c['scenario']}/{c['case']}/{c['contender']}` ({c['ratio']:.2f}×)" for c in regs) if regs else "") + ".")
    parts.append(f"Seed {meta['seed']}, {'quick' if meta['quick'] else 'full'} sizes, "
                 f"{meta['machine']['cores_usable']} cores ({meta['machine']['cpu']}).")
    lines = ["# Performance report", "", " ".join(parts), ""]
    if doc.get("plots", {}).get(PERFORMANCE_PLOT):
        lines += ["## Time against problem size", "", f"![time against problem size]({PERFORMANCE_PLOT})", ""]
    std = {"scenario", "case", "contender", "n", "median_s", "iqr_s", "runs", "min_s", "max_s", "loops",
           "ratios", "group", "n_unit", "reference"}
    for name in dict.fromkeys(r["scenario"] for r in rows):
        rs = [r for r in rows if r["scenario"] == name]
        # ratio columns against the peers (and references); the project's own variants get none
        # when the project is in the scenario, since its rows already carry every peer ratio
        names = list(dict.fromkeys(r["contender"] for r in rs))
        peers = [c for c in names if not is_project(c)] if any(map(is_project, names)) else names
        lines += [f"## {name}", "",
                  "`vs X` = X's median / this row's median: above 1, this contender is that many times faster.", ""]
        table = []
        for r in rs:
            extra = ", ".join(f"{k}={_fmt(v)}" for k, v in r.items()
                              if k not in std and not isinstance(v, (dict, list)))  # nested: in the JSON
            table.append([r["case"], r["n"], r["contender"], _fmt_s(r["median_s"]),
                          _fmt_s(r.get("iqr_s")) if r.get("iqr_s") is not None else "", r.get("runs", "")]
                         + [f"{r['ratios'][p]:.3g}×" if p in r.get("ratios", {}) else "" for p in peers] + [extra])
        lines += _table(["case", "n", "contender", "median", "IQR", "runs"] + [f"vs {p}" for p in peers] + ["extra"], table)
    for s in bad:
        lines += [f"## {s['name']}", "", f"**Did not run**: {s['error']}", ""]
    if comp:
        lines += ["## Against the baseline", "",
                  f"Baseline `{comp['baseline']}` ({comp.get('baseline_machine', 'machine not recorded')}); "
                  f"a row regresses when it is more than {comp['threshold'] * 100:.0f} % slower. "
                  f"{comp.get('common_rows', 0)} row(s) in common{_baseline_mode(comp, meta)}.", ""]
        lines += _table(("scenario", "case", "contender", "baseline", "now", "now / baseline", "status"),
                        [(c["scenario"], c["case"], c["contender"], _fmt_s(c["baseline_s"]), _fmt_s(c["current_s"]),
                          "" if c["ratio"] is None else f"{c['ratio']:.2f}×",
                          "**regression**" if c["status"] == "regression" else c["status"]) for c in comp["rows"]])
        lines += ["Only the project's rows can regress; a peer library's row beyond the threshold is marked "
                  "`slower` (the machine or the library changed, not this code).", ""]
    lines += ["## Scenarios", ""]
    lines += _table(("scenario", "status", "rows", "time", "error"),
                    [(s["name"], s["status"], s["rows"], f"{s['seconds']:.1f} s", s["error"] or "") for s in doc["scenarios"]])
    lines += _meta_lines(meta)
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Plots (matplotlib, Agg, no pyplot state)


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


def _plot_jacobians(records: list[dict], path: Path, meta: dict) -> bool:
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


def _plot_noise(records: list[dict], path: Path, meta: dict, *, max_checks: int = 4) -> bool:
    """One row of panels per section (resection, adjustment), one panel per check (at most
    ``max_checks``, those with >= 2 noise levels, error units first), one line per library."""
    grid: list[tuple[str, str, str, list[dict]]] = []
    for sec in _NOISE_SECTIONS:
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


def _plot_times(rows: list[dict], path: Path, meta: dict) -> bool:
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


# --------------------------------------------------------------------------------------------
# Writing


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_json(path: Path, doc: dict) -> None:
    _write_text(path, json.dumps(_plain(doc), indent=1, allow_nan=False) + "\n")


def _make_plot(plot, data, path: Path, meta: dict, errors: dict[str, str]) -> bool:
    """Draw one plot; False when there is nothing to draw. A plot that raises is recorded in
    ``errors`` (a failure of the run, named like a check), never lost silently; in both cases a
    stale file from an earlier run is removed so it cannot misrepresent this one."""
    try:
        ok = plot(data, path, meta)
    except Exception as exc:
        errors[path.name] = _bench.error_line(exc)
        ok = False
    if not ok and path.exists():
        path.unlink()
    return ok


def write_accuracy(out: str | os.PathLike, doc: dict) -> list[Path]:
    """Write accuracy.json, accuracy.md and the accuracy plots into ``out``; return the paths.

    A plot that fails to draw becomes a failed check ``plot/<file>`` of ``doc``."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    meta, errors = doc["meta"], {}
    doc["plots"] = {name: _make_plot(fn, doc["records"], d / name, meta, errors)
                    for name, fn in (("jacobian_disagreement.png", _plot_jacobians), ("error_vs_noise.png", _plot_noise))}
    for name, why in errors.items():
        doc["failures"].append({"id": f"plot/{name}", "section": "plot", "check": name, "case": "-", "system": None,
                                "library": None, "value": None, "unit": "", "tolerance": None, "limit": None,
                                "reason": f"plot {name} failed: {why}"})
        doc["summary"]["failed"] += 1
        doc["passed"] = False
    _write_json(d / "accuracy.json", doc)
    _write_text(d / "accuracy.md", accuracy_markdown(doc) + "\n")
    written = [d / "accuracy.json", d / "accuracy.md"] + [d / k for k, v in doc["plots"].items() if v]
    return written + write_conversions(d, doc)


#: the checks of the conversions report, in column order: (check, heading)
CONVERSION_COLUMNS = (
    ("projection_px", "max projection disagreement, px"),
    ("projection_raw_utm_px", "same, raw UTM fed to the library, px"),
    ("round_trip_rel", "max round-trip error, rel."),
)


def conversions_document(doc: dict) -> dict | None:
    """The conversions summary: per rotation system and library, the worst value of each check of
    :data:`CONVERSION_COLUMNS` with its tolerance and status; None when the section did not run."""
    recs = [r for r in doc["records"] if r["section"] == "conversions" and r["check"] != "section_run"]
    if not recs:
        return None
    rows: dict[tuple[str, str], dict] = {}
    for r in recs:
        row = rows.setdefault((r["system"], r["library"]), {"system": r["system"], "library": r["library"], "cases": set()})
        row["cases"].add(r["case"])
        cell = row.setdefault(r["check"], {"value": -math.inf, "limit": r["limit"], "failed": 0, "case": None})
        if r["value"] is not None and r["value"] > cell["value"]:
            cell.update(value=r["value"], case=r["case"])
        cell["failed"] += r["status"] == "fail"
    table = []
    for row in rows.values():
        row["cases"] = len(row["cases"])
        table.append(row)
    failed = sum(r["status"] == "fail" for r in recs)
    return {"meta": doc["meta"], "passed": failed == 0, "checks": len(recs), "failed": failed, "rows": table}


def conversions_markdown(cdoc: dict) -> str:
    meta = cdoc["meta"]
    verdict = "PASSED" if cdoc["passed"] else "FAILED"
    lines = [
        "# Conversions: our collinearity against each library's own projection", "",
        f"**{verdict}.** {cdoc['checks'] - cdoc['failed']}/{cdoc['checks']} checks within their tolerances "
        "(`conventions/tolerances.toml` [conversions]). For every rotation system and library: the largest "
        "pixel disagreement between `Camera.project_pixels` and the library's own projection (`cv2.projectPoints`; "
        "`pycolmap.Camera.img_from_cam` after `cam_from_world * X`, and `pycolmap.Image.project_point` in a "
        "`Reconstruction`; `gtsam.PinholeCameraCal3_S2/Cal3DS2.project`) over the default camera set "
        "(nadir, oblique up to 60 deg, terrestrial; an even, an odd and a distorted camera; local and UTM "
        "coordinates, the latter fed with a local `origin=`), the same with raw UTM coordinates, and the "
        "largest round-trip error camera -> library -> camera.", "",
        "| system | library | cases | " + " | ".join(h for _, h in CONVERSION_COLUMNS) + " |",
        "|---|---|---|" + "---|" * len(CONVERSION_COLUMNS),
    ]
    for row in cdoc["rows"]:
        cells = []
        for check, _ in CONVERSION_COLUMNS:
            c = row.get(check)
            if c is None:
                cells.append("-")
            else:
                mark = "" if not c["failed"] else f" **{c['failed']} FAILED**"
                lim = f" (tol {c['limit']:.0e})" if c["limit"] is not None else ""
                cells.append(f"{c['value']:.2e}{lim}{mark}")
        lines.append(f"| {row['system']} | {row['library']} | {row['cases']} | " + " | ".join(cells) + " |")
    lines += ["", f"Command: `{meta.get('command', '')}`; versions: "
              + ", ".join(f"{k} {v}" for k, v in (meta.get("versions") or {}).items())
              + f"; machine: {(meta.get('machine') or {}).get('cpu', '')}, seed {meta.get('seed')}."]
    return "\n".join(lines)


def write_conversions(out: Path, doc: dict) -> list[Path]:
    """reports/conversions.{json,md} (issue 2's conversion report) when the section ran."""
    cdoc = conversions_document(doc)
    if cdoc is None:
        return []
    _write_json(out / "conversions.json", cdoc)
    _write_text(out / "conversions.md", conversions_markdown(cdoc) + "\n")
    return [out / "conversions.json", out / "conversions.md"]


def write_performance(out: str | os.PathLike, doc: dict) -> list[Path]:
    """Write performance.json, performance.md and time_vs_size.png into ``out``; return the paths.

    A plot that fails to draw is listed in ``doc["plot_errors"]`` and fails the run."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    errors: dict[str, str] = {}
    doc["plots"] = {PERFORMANCE_PLOT: _make_plot(_plot_times, doc["rows"], d / PERFORMANCE_PLOT, doc["meta"], errors)}
    doc["plot_errors"] = errors
    if errors:
        doc["passed"] = False
    _write_json(d / "performance.json", doc)
    _write_text(d / "performance.md", performance_markdown(doc) + "\n")
    return [d / "performance.json", d / "performance.md"] + ([d / PERFORMANCE_PLOT] if doc["plots"][PERFORMANCE_PLOT] else [])


# --------------------------------------------------------------------------------------------
# Command line


def _sections_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of section names, got {text!r}")
    return names


def _common_arguments(parser: argparse.ArgumentParser, *, out_default: str | None) -> None:
    from .validation import SECTIONS

    if out_default is None:
        parser.add_argument("--out", default=None, metavar="DIR",
                            help="also write accuracy.json, accuracy.md and the plots into DIR (default: write nothing)")
    else:
        parser.add_argument("--out", default=out_default, metavar="DIR",
                            help=f"directory for the report files (default {out_default}/)")
    parser.add_argument("--tolerances", default=None, metavar="FILE",
                        help="TOML file overriding any subset of conventions/tolerances.toml (unknown keys are an error)")
    parser.add_argument("--seed", type=int, default=0, help="seed passed to every section and scenario (default 0)")
    parser.add_argument("--sections", type=_sections_list, default=None, metavar="A,B",
                        help="run only these validation sections, of: " + ", ".join(SECTIONS))


_EPILOG = """\
exit status: 0 when every check passed; 1 when a check exceeded its tolerance, a record's
tolerance key is not in the tolerance file, or a section (or benchmark scenario) is missing or
raised -- each failed check is named on stderr and in the report's summary; 2 for a usage error
(bad --tolerances file, unknown section)."""


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``conventions report``."""
    _common_arguments(parser, out_default="reports")
    parser.add_argument("--quick", action="store_true", help="the small case set and tiny benchmark sizes (a smoke run)")
    parser.add_argument("--no-bench", action="store_true",
                        help="skip the benchmarks (performance files are left as they are)")
    _bench.add_bench_options(parser)
    parser.epilog = _EPILOG


def add_validate_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``conventions validate``."""
    _common_arguments(parser, out_default=None)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", default=True, help="the small case set (the default)")
    mode.add_argument("--full", action="store_true", help="the full case set of `conventions report`")
    parser.epilog = _EPILOG


# cli.py falls back on add_arguments/run when a module serves one command
add_arguments = add_report_arguments


def _usage_error(cmd: str, exc: Exception) -> int:
    print(f"conventions {cmd}: error: {exc}", file=sys.stderr)
    return 2


def _resolve_sections(names: Sequence[str] | None) -> list[str]:
    from .validation import SECTIONS

    if not names:
        return list(SECTIONS)
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown section(s) {', '.join(map(repr, unknown))}; known: {', '.join(SECTIONS)}")
    return list(dict.fromkeys(names))


def _print_failures(cmd: str, acc: dict | None, perf: dict | None) -> None:
    failed = []
    if acc is not None:
        failed += [f"{f['id']}: {f['reason']}" for f in acc["failures"]]
    if perf is not None:
        failed += [f"bench/{s['name']}: {s['error']}" for s in perf["scenarios"] if s["status"] != "ok"]
        failed += [f"plot/{k}: plot {k} failed: {v}" for k, v in (perf.get("plot_errors") or {}).items()]
        comp = perf.get("comparison") or {}
        failed += [f"bench/{c['scenario']}/{c['case']}/{c['contender']}: {c['ratio']:.2f}x the baseline time "
                   f"(threshold {comp['threshold']:.2f})" for c in comp.get("rows", []) if c["status"] == "regression"]
        if comp and not comp.get("common_rows"):
            failed.append(f"bench/compare: no row in common with the baseline {comp['baseline']}"
                          f"{_baseline_mode(comp, perf['meta'])}: nothing compared")
    if failed:
        print(f"conventions {cmd}: FAILED, {len(failed)} failed check(s):", file=sys.stderr)
        for line in failed:
            print(f"  FAILED {line}", file=sys.stderr)
    else:
        print(f"conventions {cmd}: PASSED", file=sys.stderr)


def _accuracy(args, cmd: str, *, quick: bool, meta: dict, progress: Progress, sections: list[str],
              tolerances, overrides) -> dict:
    records, sec = run_sections(sections, {"seed": int(args.seed), "quick": bool(quick)}, progress=progress)
    return accuracy_document(gate(records, tolerances), sec, meta, tolerances=tolerances,
                             overrides=overrides, tolerance_file=args.tolerances)


def _comparison(args, result: _bench.BenchResult) -> dict | None:
    if not args.compare:
        return None
    base = _bench.load_results(args.compare)
    bm = (base.get("meta") or {}).get("machine") or {}
    return {"baseline": str(args.compare), "threshold": args.threshold,
            "baseline_machine": f"{bm.get('cpu', '?')}, {bm.get('cores_usable', '?')} cores" if bm else "machine not recorded",
            "baseline_meta": base.get("meta"),
            "rows": _bench.compare(result.rows, base["rows"], threshold=args.threshold)}


def _scenario_names(args) -> list[str]:
    try:
        found = list(_bench.discover_scenarios(args.bench_dir))
    except ValueError:
        found = []
    return list(args.scenarios) if args.scenarios else list(dict.fromkeys([*_bench.EXPECTED_SCENARIOS, *found]))


def run_report(args: argparse.Namespace) -> int:
    """``conventions report``: sections, gate, benchmarks; write the files; the exit code."""
    t0 = time.perf_counter()
    try:
        tolerances, overrides = load_tolerances(args.tolerances)
        sections = _resolve_sections(args.sections)
        if args.compare and not args.no_bench:
            _bench.load_results(args.compare)  # fail on a bad baseline before the long run
    except ValueError as exc:
        return _usage_error("report", exc)
    meta = run_meta(args, "report", quick=args.quick)
    scenarios = [] if args.no_bench else _scenario_names(args)
    progress = Progress(len(sections) + len(scenarios))
    acc = _accuracy(args, "report", quick=args.quick, meta=meta, progress=progress, sections=sections,
                    tolerances=tolerances, overrides=overrides)
    acc["meta"] = {**meta, "seconds": time.perf_counter() - t0}
    written = write_accuracy(args.out, acc)
    perf = None
    if not args.no_bench:
        result = _bench.run_scenarios(args.bench_dir, {"seed": int(args.seed), "quick": bool(args.quick)},
                                      names=scenarios, progress=progress)
        perf = performance_document(result, {**meta, "seconds": time.perf_counter() - t0},
                                    comparison=_comparison(args, result))
        written += write_performance(args.out, perf)
    print(accuracy_markdown(acc).split("\n")[2])
    if perf is not None:
        print(performance_markdown(perf).split("\n")[2])
    print("wrote " + ", ".join(str(p) for p in written))
    _print_failures("report", acc, perf)
    return 0 if acc["passed"] and (perf is None or perf["passed"]) else 1


def run_validate(args: argparse.Namespace) -> int:
    """``conventions validate``: the sections only (quick unless --full), gate, exit code."""
    t0 = time.perf_counter()
    try:
        tolerances, overrides = load_tolerances(args.tolerances)
        sections = _resolve_sections(args.sections)
    except ValueError as exc:
        return _usage_error("validate", exc)
    quick = not args.full
    meta = run_meta(args, "validate", quick=quick)
    acc = _accuracy(args, "validate", quick=quick, meta=meta, progress=Progress(len(sections)),
                    sections=sections, tolerances=tolerances, overrides=overrides)
    acc["meta"] = {**meta, "seconds": time.perf_counter() - t0}
    written = write_accuracy(args.out, acc) if args.out is not None else []
    print(accuracy_markdown(acc).split("\n")[2])
    if written:
        print("wrote " + ", ".join(str(p) for p in written))
    _print_failures("validate", acc, None)
    return 0 if acc["passed"] else 1


def run_bench_command(args: argparse.Namespace) -> int:
    """``conventions bench`` (called by :func:`conventions.bench.run`)."""
    t0 = time.perf_counter()
    try:
        if args.compare:
            _bench.load_results(args.compare)
    except ValueError as exc:
        return _usage_error("bench", exc)
    meta = run_meta(args, "bench", quick=args.quick)
    names = _scenario_names(args)
    result = _bench.run_scenarios(args.bench_dir, {"seed": int(args.seed), "quick": bool(args.quick)},
                                  names=names, progress=Progress(len(names)))
    perf = performance_document(result, {**meta, "seconds": time.perf_counter() - t0},
                                comparison=_comparison(args, result))
    written = write_performance(args.out, perf)
    if args.save_baseline:
        Path(args.save_baseline).parent.mkdir(parents=True, exist_ok=True)
        _write_json(Path(args.save_baseline), perf)
        written.append(Path(args.save_baseline))
    print(performance_markdown(perf).split("\n")[2])
    print("wrote " + ", ".join(str(p) for p in written))
    _print_failures("bench", None, perf)
    return 0 if perf["passed"] else 1


run = run_report
