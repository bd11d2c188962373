"""Running the cases of a study (plant-server study): every case a normal run, on the
--executor's backend (plant_server/cluster: a pool of worker processes here, each pinned
to its own CPU when there are enough, or a Dask cluster, where a run's folder is shipped
back); a case that fails is a row with its status and error, never an exception. The
rows carry the metrics of the run's evaluation window (read from its results folder);
RUNS/manifest.jsonl records every case that began and ended, for --reuse.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import re
import shutil
import tarfile
import time
from pathlib import Path
from typing import Any, Mapping

from plant_server.analysis.pantographs import has_statistics
from plant_server.config.errors import ScenarioError

from plant_server.cluster.backends import Outcome, one_line as _one_line
from plant_server.cluster.bundle import DEFAULT_LEVEL, pack, unpack
from plant_server.cluster.drive import Job, drive, opened
from plant_server.cluster.manifest import MANIFEST_FILE, Manifest
from plant_server.cluster.on_worker import scratch_dir
from plant_server.cluster.progress import RunsProgress
from plant_server.cluster.spec import RETRIES, ExecutorSpec
from plant_server.studies.cases import Study, slug
from plant_server.studies.pantographs import pantograph_metrics

LOCAL = ExecutorSpec("local")

__all__ = ["run_study", "run_case", "run_case_shipped", "window_mask", "row_metrics"]


# --------------------------------------------------------------------------- running
def run_case(task: dict) -> dict:
    """One case in a worker: the run, then its row. Never raises."""
    row = _base_row(task)
    if task.get("invalid"):
        row.update(status="invalid", error=task["invalid"])
        return row
    t0 = time.perf_counter()
    try:
        from plant_server.launch import run_scenario
        from plant_server.config.scenario import scenario_from_dict
        sc = scenario_from_dict(task["raw"], name=task["name"], source=task["source"])
        out = Path(task["out_dir"])
        kind = task.get("transport") or sc.transport.kind
        # on a Dask worker the run stays on that host's loopback, on a port of its own, whatever
        # endpoint the scenario names: no token, no port shared by two cases of one host
        endpoint = f"{kind}://127.0.0.1:0" if task.get("loopback") and kind in ("tcp", "zenoh") else None
        res = run_scenario(sc, out_dir=out, transport=task.get("transport"), pin=False, plots=False,
                           endpoint=endpoint, by="plant-server study")
        row["results"] = str(out)
        row["steps"] = res.summary.get("steps")
        row["wall_s"] = time.perf_counter() - t0
        if not res.ok:
            row.update(status="failed", error=_one_line(_dedupe(res.error or "the run did not complete")))
            return row
        row.update(row_metrics(out, res.summary))
        row["status"] = "ok"
    except ScenarioError as e:
        row.update(status="failed", error=_one_line("; ".join(getattr(e, "problems", [])) or str(e)))
    except Exception as e:  # noqa: BLE001 - a case must never take the study down
        row.update(status="failed", error=_one_line(f"{type(e).__name__}: {e}"))
    row.setdefault("wall_s", time.perf_counter() - t0)
    return row


def _dedupe(text: str) -> str:
    """'msg [detail]' where detail repeats what msg says already -> 'msg'."""
    m = re.fullmatch(r"(.*) \[(.*)\]", text.strip(), re.S)
    return m.group(1) if m and m.group(2) and m.group(2) in m.group(1) else text


def _reusable(out: Path, scenario_hash: str) -> dict | None:
    """The summary of a complete earlier run of the very same scenario in `out`, else None (also
    for a run stopped between its last step and its analysis: no contact_force block)."""
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if summary.get("complete") is True and summary.get("scenario_hash") == scenario_hash \
            and not summary.get("error") and has_statistics(summary) and (out / "trace.csv").exists():
        return summary
    return None


def _base_row(task: dict) -> dict:
    return {"scenario": task["name"], "controller": task["controller"], "speed": task["speed"],
            "model": task["model"], "actuator": task["actuator"], "catenary": task["catenary"],
            "status": None, "added": task.get("added", False), "results": task.get("out_dir"),
            "variant": task.get("variant", ""), "sweep": task.get("sweep"), "layout": task.get("layout", "")}


def window_mask(trace, summary: dict):
    """Samples of the evaluation window (the one the statistics use)."""
    import numpy as np
    win = summary.get("window") or {}
    x = np.asarray(trace["x"], float) if "x" in trace else None
    if x is not None and win.get("x_start") is not None and not win.get("reduced"):
        eps = 1e-9 * (win.get("span_m") or 1.0)
        return (x >= win["x_start"] - eps) & (x <= win["x_end"] + eps)
    return np.isfinite(np.asarray(trace["t"], float))


def row_metrics(out: Path, summary: dict) -> dict:
    """The row's numbers from the run's summary.json (analysis/summary.py): the contact force
    (filtered and not), the head's and frame's displacement, the control effort; a grouped
    run's, each pantograph's under `G.<key>` (studies/pantographs.py)."""
    if summary.get("pantographs"):
        return pantograph_metrics(summary, _block_metrics)
    m = _block_metrics(summary)
    segments = summary.get("segments") or []
    if len(segments) > 1:  # a scheduled swap: an A/B case, one std per controller segment
        m["segments"] = " → ".join(
            f"{g['name']} {g['contact_force']['std']:.2f}" if g["contact_force"].get("std") is not None
            else f"{g['name']} -" for g in segments)
    if summary.get("control") is None:  # a summary written before the control block: from the trace
        control = _control_from_trace(out, summary)
        m["control_rms"], m["control_peak"] = control.get("rms"), control.get("peak")
        m["control_hf_pct"], m["saturated_pct"] = control.get("hf_share_pct"), control.get("saturated_pct")
    return m


def _block_metrics(summary: Mapping) -> dict:
    """The numbers of one pantograph's analysis (a single run's summary, a grouped run's block)."""
    cf = summary.get("contact_force") or {}
    unf = summary.get("contact_force_unfiltered") or {}
    m: dict[str, Any] = {k: cf.get(k) for k in ("mean", "std", "max", "min", "loss_pct")}
    m["std_unfiltered"] = unf.get("std")
    mm = (lambda v: 1e3 * v if v is not None else None)  # noqa: E731
    for body in ("head", "frame"):
        block = summary.get(body) or {}
        m[f"{body}_pp_mm"], m[f"{body}_std_mm"] = mm(block.get("pp_max")), mm(block.get("std"))
    control = summary.get("control") or {}
    m["control_rms"], m["control_peak"] = control.get("rms"), control.get("peak")
    m["control_hf_pct"], m["saturated_pct"] = control.get("hf_share_pct"), control.get("saturated_pct")
    return m


def _control_from_trace(out: Path, summary: dict) -> dict:
    from plant_server.analysis.effort import control_effort
    from plant_server.results.trace import read_trace
    trace = read_trace(out / "trace.csv", columns=("x", "control_force", "actuator_saturated"))
    if "control_force" not in trace:
        return {}
    mask = window_mask(trace, summary)
    c = control_effort(trace["t"], trace["control_force"], mask)
    if "actuator_saturated" in trace and mask.any():
        import numpy as np
        c["saturated_pct"] = 100.0 * float(np.mean(np.asarray(trace["actuator_saturated"], float)[mask] > 0))
    return c


def _tasks(study: Study, runs_dir: Path, transport: str | None) -> list[dict]:
    return [{"name": c.name, "hash": c.hash, "raw": c.raw, "source": c.source, "controller": c.controller,
             "model": c.model, "speed": c.speed, "actuator": c.actuator, "catenary": c.catenary, "added": c.added,
             "invalid": c.invalid, "out_dir": str(runs_dir / c.name), "transport": transport, "variant": c.variant,
             "sweep": c.sweep, "layout": c.layout}
            for c in study.cases]


def run_study(study: Study, *, runs_dir: Path, jobs: int = 2, transport: str | None = None,
              pin: bool = True, reuse: bool = False, executor: ExecutorSpec = LOCAL, retries: int = RETRIES,
              ship: str = DEFAULT_LEVEL, progress: RunsProgress | None = None) -> list[dict]:
    """Rows in case order (every case has one, failed or not). `reuse`: a case done before
    (the manifest RUNS/manifest.jsonl says ok for the same scenario hash, or its results
    folder holds a complete run of it) is not rerun. `executor`: where the cases run
    (plant_server/cluster); `ship`: what of a run on a Dask worker comes back (bundle.py).
    Ctrl-C: KeyboardInterrupt, after cancelling what is left; the manifest keeps the rest."""
    runs_dir = Path(runs_dir)
    tasks = _tasks(study, runs_dir, transport)
    by_name = {t["name"]: t for t in tasks}
    manifest = Manifest(runs_dir / MANIFEST_FILE)
    before = manifest.load() if reuse else {}
    rows: dict[str, dict] = {}
    for t in tasks:
        if t["invalid"]:
            rows[t["name"]] = run_case(t)
        elif reuse and (row := _reused_row(t, before.get(t["name"]))) is not None:
            rows[t["name"]] = row
    n_all = len(tasks)
    for t in tasks:  # what needs no run, reported first
        if t["name"] in rows and progress:
            row = rows[t["name"]]
            progress.add_done(row["status"] == "ok", reused=bool(row.get("reused")))
            progress.say(_progress_line(progress.done, n_all, row))
    # the cheap reference runs last, so the workers finish together
    todo = sorted((t for t in tasks if t["name"] not in rows), key=lambda t: t["controller"] == "passive")

    def started(name: str, worker: str) -> None:
        manifest.record(name, "running", hash=by_name[name]["hash"], worker=worker)

    def finished(o: Outcome) -> None:
        t = by_name[o.tid]
        row = _row_of(t, o)
        rows[t["name"]] = row
        manifest.record(t["name"], row["status"], hash=t["hash"], transport=transport, attempts=o.attempts, row=row)
        if progress:
            progress.finished(row["status"] == "ok", _progress_line(progress.done + 1, n_all, row))

    if executor.is_dask:
        fn = run_case if ship == "none" else run_case_shipped  # none: RUNS is shared with the workers
        options: dict[str, Any] = {}
        for t in todo:
            t.update(ship=ship, loopback=True)
    else:
        fn, options = run_case, _local_options(jobs, pin)
    try:
        with opened(executor, jobs=jobs, retries=retries, unit="case", **options) as backend:
            if progress:
                progress.say(f"running {len(todo)} of {n_all} cases on {backend.label}")
            drive(backend, [Job(t["name"], fn, t) for t in todo], on_done=finished, on_start=started,
                  progress=progress)
    finally:
        manifest.close()
    return [rows[t["name"]] for t in tasks]


def _local_options(jobs: int, pin: bool) -> dict:
    """The process pool's start method (fork: the workers inherit the imported modules) and CPUs."""
    cpus = None
    try:
        avail = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        avail = []
    if pin and 1 <= jobs <= len(avail):
        cpus = avail[-jobs:]
    # import the heavy modules once here: forked workers inherit them (scipy, matplotlib)
    from plant_server import launch  # noqa: F401
    from plant_server.config import scenario  # noqa: F401
    from plant_server.results import report, trace  # noqa: F401
    try:  # the model-based controllers' design library: a run's controller (inline, memory) starts
        import control  # noqa: F401  # without importing it again (tens of seconds on a loaded machine)
    except ImportError:
        pass
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    return {"mp_context": ctx, "pin_cpus": cpus}


def run_case_shipped(task: dict) -> dict:
    """run_case on a Dask worker, into a scratch folder there; the row and the folder's files
    that task["ship"] asks for (gzip'd tar) go back to the client."""
    scratch = scratch_dir(slug(task["name"]))
    try:
        row = run_case({**task, "out_dir": str(scratch)})
        return {"row": row, "bundle": pack(scratch, task.get("ship", DEFAULT_LEVEL))}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _row_of(t: dict, o: Outcome) -> dict:
    """The table row of a finished task: the worker's row (with its shipped folder unpacked into
    RUNS/<case>), or a failed row with the reason."""
    if o.error is not None:
        row = {**_base_row(t), "status": "failed", "error": o.error}
    elif isinstance(o.result, dict) and "bundle" in o.result:
        row = o.result["row"]
        row["results"] = t["out_dir"]
        try:
            if o.result["bundle"]:
                unpack(o.result["bundle"], Path(t["out_dir"]))
        except (OSError, ValueError, tarfile.TarError) as e:
            row.update(status="failed", error=_one_line(f"the results could not be unpacked here: {e}"))
    else:
        row = o.result
    row["attempts"] = o.attempts
    return row


def _reused_row(t: dict, entry: dict | None) -> dict | None:
    """The row of a case done before: from the manifest (ok, same scenario hash and transport),
    else from its results folder (a complete run of the same scenario), else None."""
    if entry and entry.get("status") == "ok" and entry.get("hash") == t["hash"] and t["hash"] \
            and entry.get("transport") == t["transport"] and isinstance(entry.get("row"), dict):
        return {**entry["row"], "reused": True, "results": t["out_dir"]}
    out = Path(t["out_dir"])
    if t["hash"] and (old := _reusable(out, t["hash"])) is not None:
        row = _base_row(t)
        try:
            row.update(row_metrics(out, old), status="ok", steps=old.get("steps"), wall_s=old.get("wall_s"),
                       reused=True)
        except (OSError, ValueError, KeyError):
            return None
        return row
    return None


def _progress_line(i: int, n: int, row: dict) -> str:
    head = f"[{i}/{n}] {row['scenario']}: {row['status']}" + (" (reused)" if row.get("reused") else "")
    if row["status"] == "ok":
        std = row.get("std")
        each = "".join(f"  {g} std {row[f'{g}.std']:.2f} N" for g in row.get("groups") or ()
                       if row.get(f"{g}.std") is not None)  # a grouped run: each pantograph's
        return head + (f"  std {std:.2f} N" if std is not None else "") + each + \
            (f"  ({row['wall_s']:.1f} s)" if row.get("wall_s") else "")
    return head + f"  {row.get('error', '')}"
