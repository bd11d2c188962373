"""Rebuild a run's summary and plots from its results folder (also after a crash).

:func:`build_report` reads ``trace.csv`` (complete rows only) and ``run.json``,
runs :func:`plant_server.analysis.summary.analyse`, merges the result into
``summary.json`` - keys the run wrote itself (steps, wall_s, steps_per_s,
transport, controllers, trace_sha256, complete, ...) are kept, the analysis
keys are replaced - writes ``plots/*.png`` and returns the summary.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

from plant_server.analysis.summary import analyse, jsonable
from plant_server.results.format import RUN_FILE, SHADOW_FILE, SUMMARY_FILE, TRACE_FILE
from plant_server.results.json_file import write_json_atomic
from plant_server.results.trace import read_shadows, read_trace, trace_names

__all__ = ["build_report", "read_summary", "trace_sha256", "ANALYSIS_KEYS", "PLOTS_DIR"]

PLOTS_DIR = "plots"

ANALYSIS_KEYS = ("contact_force", "contact_force_unfiltered", "head", "roll", "catenary", "bands",
                 "passing", "window", "en50318", "periods", "notes", "segments", "shadows", "validity",
                 "pantographs")
TRACE_COLUMNS = ("k", "t", "x", "v", "contact_force", "in_contact", "z_head", "roll",
                 "z_frame", "control_force", "uplift_support", "controller")


def analysed_columns(names) -> tuple[str, ...]:
    """The trace columns the analysis and the plots read: TRACE_COLUMNS, the controls, and in a
    grouped run (several pantographs) every pantograph's `G.<one of TRACE_COLUMNS>`."""
    wanted = set(TRACE_COLUMNS)
    return TRACE_COLUMNS + tuple(n for n in names if n.startswith("u_") or
                                 (n.partition(".")[1] and n.partition(".")[2] in wanted))


def trace_sha256(path, nbytes: int | None = None) -> str:
    """sha256 of the first ``nbytes`` bytes of a file (all of it when None)."""
    h = hashlib.sha256()
    left = nbytes
    with open(path, "rb") as fh:
        while left is None or left > 0:
            chunk = fh.read(1 << 20 if left is None else min(1 << 20, left))
            if not chunk:
                break
            h.update(chunk)
            if left is not None:
                left -= len(chunk)
    return h.hexdigest()


def _read_json(path: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return data


def build_report(results_dir, *, plots: bool = True) -> dict:
    """Statistics + plots for one results folder; returns the summary written."""
    rdir = Path(results_dir)
    trace_path = rdir / TRACE_FILE
    if not trace_path.exists():
        raise FileNotFoundError(f"{rdir}: no trace.csv - is this a pantocosim results folder?")
    meta = _read_json(rdir / RUN_FILE)
    notes_extra = []
    if meta is None:
        meta = {}
        notes_extra.append("no run.json: span, droppers and analysis settings unknown")
    old = _read_json(rdir / SUMMARY_FILE)

    trace = read_trace(trace_path, columns=analysed_columns(trace_names(trace_path)))
    result = analyse(trace, meta, None, shadows=read_shadows(rdir / SHADOW_FILE))
    # the run's own notes first (run.json: the scenario's, an FMU's inputs left at their start values)
    run_notes = [n for n in meta.get("notes") or [] if isinstance(n, str)]
    result["notes"] = run_notes + notes_extra + result.get("notes", [])

    summary: dict[str, Any] = dict(old or {})
    for key in ANALYSIS_KEYS:
        summary.pop(key, None)
    summary.update(result)
    if old is None or not summary.get("trace_sha256"):
        summary["trace_sha256"] = trace_sha256(trace_path, trace.complete_nbytes)
    summary["rows"] = trace.n_rows
    summary["last_complete_step"] = trace.last_complete_step
    summary["trace_truncated"] = trace.truncated
    if old is not None and isinstance(old.get("complete"), bool):
        summary["complete"] = old["complete"]
    elif old is not None:
        # a final summary without the flag: complete if the rows it counted are all there
        steps = old.get("steps")
        summary["complete"] = (not trace.truncated
                               and (steps is None or int(steps) <= trace.n_rows))
    else:
        summary["complete"] = False
    if "steps" not in summary:
        summary["steps"] = trace.n_rows

    summary_path = rdir / SUMMARY_FILE
    summary = jsonable(summary)
    write_json_atomic(summary_path, summary, allow_nan=False)
    if plots:
        from plant_server.results.plots import make_plots  # matplotlib: ~0.8 s a --no-plots run need not pay
        if result.get("pantographs"):  # a grouped run: a row per pantograph
            from plant_server.results.pantograph_plots import grouped_plots as make_plots
        try:
            paths = make_plots(trace, result, meta, rdir)
            summary["plots"] = [os.path.relpath(p, rdir) for p in paths]
        except KeyboardInterrupt:  # Ctrl-C while plotting: no half-written PNG passes for a plot
            shutil.rmtree(rdir / PLOTS_DIR, ignore_errors=True)
            raise
        except Exception as exc:  # a plotting failure must not lose the statistics
            summary["plots"] = []
            summary.setdefault("notes", []).append(f"plots failed: {type(exc).__name__}: {exc}")
        write_json_atomic(summary_path, summary, allow_nan=False)
    return summary


def read_summary(results_dir) -> dict:
    """DIR/summary.json as written ({} when there is none)."""
    return _read_json(Path(results_dir) / SUMMARY_FILE) or {}
