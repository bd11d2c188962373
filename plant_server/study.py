"""plant-server study FILE... : run a set of scenarios on all cores, write ONE comparison table.

Every case is a normal run (`plant-server run` semantics: the plant here, the controller
as a separate process over TCP, or a thread with --transport memory), run in a pool of
worker processes (--jobs, default 2; each worker pinned to its own CPU, and so are the
plant and the controller it starts, when there are enough CPUs). A case that fails
(bad scenario, unknown controller, lost controller, crash) is reported in the table's
status column; the study goes on.

FILE is a plain scenario file (one case) or a study file that expands into many:

    [study]
    name = "thesis-study"          # default: the file's stem
    title = "..."                  # heading of the table (optional)
    base = "base.toml"             # a scenario every case starts from (relative to this
                                   # file); scenario sections in the study file itself
                                   # ([run], [plant], [analysis], ...) are merged over it
    baseline = "passive"           # the reference controller (false: none); a missing
                                   # reference run is added for every (model, speed, catenary)
    jobs = 2                       # default for --jobs (optional)

    [study.set]                    # dotted scenario keys set in every case (optional)
    "run.distance" = 520.0

    [study.params.pid-ideal]       # controller.params of one controller in every case
    kp = 1.0

    [[study.case]]                 # repeatable; every list is a factor of a cartesian product
    controller = ["passive", "lqr"]
    model = ["thesis-2mass", "thesis-3mass"]
    speed = [200.0, 250.0, 300.0]  # km/h
    actuator = ["frame"]           # none | head | frame | air-spring
    catenary = "SYT 15/15"         # optional, as the others: a value or a list
    params = { q = 1.0 }           # optional: controller.params for these cases (over study.params)
    set = { "plant.preload" = 60.0 }   # optional: more dotted keys for these cases

Case names are controller_model_actuator_<speed> (plus the catenary when the study has
several). --set KEY=VALUE applies to every case last. --only GLOB keeps the cases whose
name matches (references are kept too). --reuse takes a case whose results folder holds a
complete run of the very same scenario (same hash) from there instead of rerunning it.

Outputs: OUT/table.md, OUT/table.csv, OUT/study.json, OUT/*.png (contact-force spectra
and control force per (model, speed, actuator class), std reduction against speed);
RUNS/<case>/ the usual results folder of each run. --doc FILE puts the table and the
figures between the markers <!-- study:begin --> and <!-- study:end --> of FILE.

Table: std, max, min (contact force, 20 Hz low-pass, evaluation window; N), loss (% of the
window without contact), head pp (largest peak-to-peak of the head per span in the
window; mm), u RMS (RMS of the control force acting on the pantograph over the window;
for the air spring the delivered force deviation; N), sat (% of the window with the air
spring saturated), std red. = 100 (std_ref - std) / std_ref against the reference run of
the same model, speed and catenary (positive = the contact force varies less than
passive). The reference has the same actuator when the study ran one; a passive run
does not depend on the actuator (u = 0 is the same pantograph), so any passive run of the
same model, speed and catenary serves otherwise.
"""
from __future__ import annotations

import argparse
import copy
import csv
import fnmatch
import io
import json
import math
import multiprocessing as mp
import os
import re
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

from protocol.errors import ScenarioError

__all__ = ["Case", "load_study", "run_study", "run_case", "add_reductions", "markdown_table",
           "write_outputs", "register", "main", "COLUMNS"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
STUDY_KEYS = ("name", "title", "description", "base", "baseline", "jobs", "set", "params", "case")
CASE_KEYS = ("controller", "model", "speed", "actuator", "catenary", "params", "set", "name")
FACTORS = ("controller", "model", "speed", "actuator", "catenary")
IDEAL = ("none", "head", "frame")
BEGIN, END = "<!-- study:begin -->", "<!-- study:end -->"

# (key, CSV header, Markdown header, format)
COLUMNS = (
    ("scenario", "scenario", "scenario", "{}"),
    ("controller", "controller", "controller", "{}"),
    ("speed", "speed_kmh", "speed [km/h]", "{:g}"),
    ("model", "model", "model", "{}"),
    ("actuator", "actuator", "actuator", "{}"),
    ("catenary", "catenary", "catenary", "{}"),
    ("status", "status", "status", "{}"),
    ("mean", "mean_N", "mean [N]", "{:.1f}"),
    ("std", "std_N", "std [N]", "{:.2f}"),
    ("max", "max_N", "max [N]", "{:.1f}"),
    ("min", "min_N", "min [N]", "{:.1f}"),
    ("loss_pct", "loss_pct", "loss [%]", "{:.2f}"),
    ("head_pp_mm", "head_pp_mm", "head pp [mm]", "{:.1f}"),
    ("control_rms", "control_rms_N", "u RMS [N]", "{:.1f}"),
    ("saturated_pct", "saturated_pct", "sat [%]", "{:.1f}"),
    ("std_reduction_pct", "std_reduction_pct", "std red. [%]", "{:+.1f}"),
    ("reference", "reference", "reference", "{}"),
    ("steps", "steps", "steps", "{}"),
    ("wall_s", "wall_s", "wall [s]", "{:.1f}"),
    ("error", "error", "error", "{}"),
)
MD_KEYS = ("scenario", "controller", "speed", "model", "actuator", "catenary", "status", "std", "max", "min",
           "loss_pct", "head_pp_mm", "control_rms", "saturated_pct", "std_reduction_pct")


@dataclass
class Case:
    name: str
    raw: dict = field(repr=False)
    source: str
    controller: str = "?"
    model: str = "?"
    speed: float | None = None
    actuator: str = "?"
    catenary: str = "?"
    added: bool = False  # a reference run the study added
    expanded: bool = False  # named by the study's expansion (not a plain file's stem)
    invalid: str | None = None  # the scenario did not validate: reported, not run
    hash: str | None = None  # the validated scenario's hash (--reuse compares it)


@dataclass
class Study:
    name: str
    title: str
    cases: list[Case]
    jobs: int | None = None
    description: str = ""
    sources: list[str] = field(default_factory=list)
    baseline: str | None = "passive"


# --------------------------------------------------------------------------- loading
def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except OSError as e:
        raise ScenarioError(str(path), [f"cannot read the file: {e.strerror}"]) from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(str(path), [f"not valid TOML: {e}"]) from None


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _set_dotted(raw: dict, key: str, value: Any) -> str | None:
    *parents, leaf = key.split(".")
    node = raw
    for i, p in enumerate(parents):
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            return f"{key}: {'.'.join(parents[:i + 1])} is not a table"
        node = nxt
    node[leaf] = copy.deepcopy(value)
    return None


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", str(text)).strip("-") or "x"


def _speed_text(v) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def _finish_case(case: Case, sets: list[str]) -> Case:
    """Validate the case's scenario (with the command line's --set) and read its labels."""
    from .scenario import scenario_from_dict
    try:
        sc = scenario_from_dict(case.raw, name=case.name, source=case.source, sets=sets)
    except ScenarioError as e:
        case.invalid = "; ".join(e.problems) if hasattr(e, "problems") else str(e)
        p = case.raw.get("plant") or {}
        case.controller = str((case.raw.get("controller") or {}).get("name", case.controller))
        case.model, case.actuator = str(p.get("model", case.model)), str(p.get("actuator", case.actuator))
        case.catenary = str(p.get("catenary", "analytic"))
        case.speed = p.get("speed", case.speed)
        return case
    case.raw = sc.raw
    case.hash = sc.hash
    case.controller, case.model, case.actuator = sc.controller.name, sc.plant.model, sc.plant.actuator
    case.catenary, case.speed = sc.plant.catenary, sc.plant.speed
    return case


def _expand(path: Path, raw: dict, problems: list[str]) -> tuple[dict, list[tuple[str, dict, dict]]]:
    """(study table, [(name, scenario dict, labels)]) of a study file."""
    st = raw["study"]
    if not isinstance(st, dict):
        problems.append("study: expected a table [study]")
        return {}, []
    for k in sorted(set(st) - set(STUDY_KEYS)):
        problems.append(f"study.{k}: unknown key; allowed: {', '.join(STUDY_KEYS)}")
    base: dict = {}
    if "base" in st:
        bp = Path(st["base"]) if isinstance(st["base"], str) else None
        if bp is None:
            problems.append("study.base: expected a path to a scenario file")
        else:
            bp = bp if bp.is_absolute() else path.parent / bp
            try:
                base = _read_toml(bp)
            except ScenarioError as e:
                problems.append(f"study.base: {bp}: " + "; ".join(getattr(e, "problems", [str(e)])))
    base = _merge(base, {k: v for k, v in raw.items() if k != "study"})
    common_sets = st.get("set", {})
    params_by_ctl = st.get("params", {})
    for key, tbl in (("set", common_sets), ("params", params_by_ctl)):
        if not isinstance(tbl, dict):
            problems.append(f"study.{key}: expected a table")
    cases_raw = st.get("case", [])
    if not isinstance(cases_raw, list) or not cases_raw:
        problems.append("study.case: give at least one [[study.case]] with controller/model/speed/actuator lists")
        cases_raw = []
    out = []
    for i, c in enumerate(cases_raw):
        where = f"study.case[{i}]"
        if not isinstance(c, dict):
            problems.append(f"{where}: expected a table")
            continue
        for k in sorted(set(c) - set(CASE_KEYS)):
            problems.append(f"{where}.{k}: unknown key; allowed: {', '.join(CASE_KEYS)}")
        if "controller" not in c:
            problems.append(f"{where}.controller: missing (a controller name or a list of them)")
            continue
        lists = {}
        for k in FACTORS:
            if k in c:
                v = c[k]
                vals = v if isinstance(v, list) else [v]
                if not vals:
                    problems.append(f"{where}.{k}: empty list")
                lists[k] = vals
        for k in ("params", "set"):
            if k in c and not isinstance(c[k], dict):
                problems.append(f"{where}.{k}: expected a table")
        keys = list(lists)
        for combo in product(*(lists[k] for k in keys)):
            labels = dict(zip(keys, combo))
            sc = copy.deepcopy(base)
            ctl = labels["controller"]
            ctl_params = {**(params_by_ctl.get(ctl, {}) if isinstance(params_by_ctl, dict) else {}),
                          **(c.get("params", {}) if isinstance(c.get("params"), dict) else {})}
            sc.setdefault("controller", {})
            if not isinstance(sc["controller"], dict):
                sc["controller"] = {}
            sc["controller"]["name"] = ctl
            sc["controller"]["params"] = ctl_params
            plant = sc.setdefault("plant", {})
            for k in ("model", "actuator", "catenary"):
                if k in labels:
                    plant[k] = labels[k]
            if "speed" in labels:
                plant.pop("speed_profile", None)
                plant["speed"] = labels["speed"]
            for tbl in (common_sets, c.get("set", {})):
                if isinstance(tbl, dict):
                    for key, value in tbl.items():
                        if (err := _set_dotted(sc, key, value)):
                            problems.append(f"{where}: set {err}")
            out.append((c.get("name"), sc, labels))
    return st, out


def load_study(paths, sets=(), only: str | None = None) -> Study:
    """Cases of one or more study/scenario files, references added, names unique."""
    problems_by_file: list[tuple[str, list[str]]] = []
    cases: list[Case] = []
    name = title = description = None
    jobs = baseline = None
    sources = []
    baseline_set = False
    for p in map(Path, paths):
        raw = _read_toml(p)
        sources.append(str(p))
        if "study" in raw:
            problems: list[str] = []
            st, expanded = _expand(p, raw, problems)
            if problems:
                problems_by_file.append((str(p), problems))
                continue
            name = name or st.get("name") or p.stem
            title = title or st.get("title")
            description = description or st.get("description", "")
            jobs = jobs or st.get("jobs")
            if "baseline" in st and not baseline_set:
                baseline, baseline_set = st["baseline"], True
            for prefix, sc, labels in expanded:
                case_name = "_".join(_safe(x) for x in ([prefix] if prefix else []) + [
                    labels.get("controller", "?"), labels.get("model", (sc.get("plant") or {}).get("model", "")),
                    labels.get("actuator", (sc.get("plant") or {}).get("actuator", "")),
                    _speed_text(labels.get("speed", (sc.get("plant") or {}).get("speed", "")))] if x != "")
                cases.append(Case(case_name, sc, str(p), expanded=True))
        else:
            cases.append(Case(_safe(p.stem), raw, str(p)))
            name = name or p.stem
    if problems_by_file:
        src, probs = problems_by_file[0]
        raise ScenarioError(src, probs + [f"{s}: {q}" for s, qs in problems_by_file[1:] for q in qs])
    if not baseline_set:
        baseline = "passive"
    cases = [_finish_case(c, list(sets)) for c in cases]
    if len({c.catenary for c in cases if c.expanded and not c.invalid}) > 1:
        for c in cases:
            if c.expanded:
                c.name = f"{c.name}_{_safe(c.catenary)}"
    if baseline:
        cases += _missing_references(cases, str(baseline), list(sets))
    seen: dict[str, int] = {}
    for c in cases:
        n = seen.get(c.name, 0)
        seen[c.name] = n + 1
        if n:
            c.name = f"{c.name}-{n + 1}"
    if only:
        keep = {c.name for c in cases if fnmatch.fnmatch(c.name, only)}
        refs = {_reference_key(c) for c in cases if c.name in keep}
        cases = [c for c in cases if c.name in keep or
                 (c.controller == (baseline or "passive") and _reference_key(c) in refs)]
    return Study(name=name or "study", title=title or f"Control study: {name or 'study'}", cases=cases,
                 jobs=jobs, description=description or "", sources=sources,
                 baseline=str(baseline) if baseline else None)


def _reference_key(c) -> tuple:
    return (c.model, c.speed, c.catenary)


def _missing_references(cases: list[Case], baseline: str, sets: list[str]) -> list[Case]:
    """A reference run for every (model, speed, catenary) that has none: a copy of the first
    case of the group with the baseline controller and no controller parameters."""
    have = {_reference_key(c) for c in cases if c.controller == baseline and not c.invalid}
    added, done = [], set()
    for c in cases:
        key = _reference_key(c)
        if c.invalid or key in have or key in done:
            continue
        done.add(key)
        raw = copy.deepcopy(c.raw)
        raw["controller"] = {"name": baseline, "params": {}}
        raw.pop("swap", None)
        raw.pop("standby", None)
        if c.expanded:
            name = "_".join(_safe(x) for x in (baseline, c.model, c.actuator, _speed_text(c.speed)))
            if c.name.endswith("_" + _safe(c.catenary)):  # the study runs several catenaries
                name += "_" + _safe(c.catenary)
        else:
            name = f"{_safe(baseline)}_{c.name}"
        ref = _finish_case(Case(name, raw, c.source, added=True, expanded=c.expanded), sets)
        added.append(ref)
    return added


# --------------------------------------------------------------------------- running
_WORKER: dict[str, Any] = {}


def _init_worker(cpus: list[int] | None, counter) -> None:
    """Pin this worker (and the controller and trace writer it starts) to its own CPU."""
    if cpus:
        with counter.get_lock():
            i = counter.value
            counter.value += 1
        try:
            os.sched_setaffinity(0, {cpus[i % len(cpus)]})
            _WORKER["cpu"] = cpus[i % len(cpus)]
        except (AttributeError, OSError):
            pass


def run_case(task: dict) -> dict:
    """One case in a worker: the run, then its row. Never raises."""
    row = _base_row(task)
    if task.get("invalid"):
        row.update(status="invalid", error=task["invalid"])
        return row
    t0 = time.perf_counter()
    try:
        from .launch import run_scenario
        from .scenario import scenario_from_dict
        sc = scenario_from_dict(task["raw"], name=task["name"], source=task["source"])
        out = Path(task["out_dir"])
        if task.get("reuse") and (old := _reusable(out, sc.hash)) is not None:
            row.update(_metrics(out, old), status="ok", steps=old.get("steps"), wall_s=old.get("wall_s"),
                       reused=True)
            return row
        res = run_scenario(sc, out_dir=out, transport=task.get("transport"), pin=False, plots=False)
        row["results"] = str(out)
        row["steps"] = res.summary.get("steps")
        row["wall_s"] = time.perf_counter() - t0
        if not res.ok:
            row.update(status="failed", error=_one_line(_dedupe(res.error or "the run did not complete")))
            return row
        row.update(_metrics(out, res.summary))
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
    """The summary of a complete earlier run of the very same scenario in `out`, else None."""
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if summary.get("complete") is True and summary.get("scenario_hash") == scenario_hash \
            and not summary.get("error") and (out / "trace.csv").exists():
        return summary
    return None


def _one_line(text: str, limit: int = 400) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _base_row(task: dict) -> dict:
    return {"scenario": task["name"], "controller": task["controller"], "speed": task["speed"],
            "model": task["model"], "actuator": task["actuator"], "catenary": task["catenary"],
            "status": None, "added": task.get("added", False), "results": task.get("out_dir")}


def window_mask(trace, summary: dict):
    """Samples of the evaluation window (the one the statistics use)."""
    import numpy as np
    win = summary.get("window") or {}
    x = np.asarray(trace["x"], float) if "x" in trace else None
    if x is not None and win.get("x_start") is not None and not win.get("reduced"):
        eps = 1e-9 * (win.get("span_m") or 1.0)
        return (x >= win["x_start"] - eps) & (x <= win["x_end"] + eps)
    return np.isfinite(np.asarray(trace["t"], float))


def _metrics(out: Path, summary: dict) -> dict:
    import numpy as np

    from .tracefile import read_trace
    cf = summary.get("contact_force") or {}
    head = summary.get("head") or {}
    m: dict[str, Any] = {k: cf.get(k) for k in ("mean", "std", "max", "min", "loss_pct")}
    pp = head.get("pp_max")
    m["head_pp_mm"] = 1e3 * pp if pp is not None else None
    trace = read_trace(out / "trace.csv", columns=("x", "control_force", "actuator_saturated"))
    mask = window_mask(trace, summary)
    if "control_force" in trace and mask.any():
        u = np.asarray(trace["control_force"], float)[mask]
        m["control_rms"] = float(np.sqrt(np.mean(u * u)))
    if "actuator_saturated" in trace and mask.any():
        m["saturated_pct"] = 100.0 * float(np.mean(np.asarray(trace["actuator_saturated"], float)[mask] > 0))
    return m


def _tasks(study: Study, runs_dir: Path, transport: str | None, reuse: bool) -> list[dict]:
    return [{"name": c.name, "raw": c.raw, "source": c.source, "controller": c.controller, "model": c.model,
             "speed": c.speed, "actuator": c.actuator, "catenary": c.catenary, "added": c.added,
             "invalid": c.invalid, "out_dir": str(runs_dir / c.name), "transport": transport, "reuse": reuse}
            for c in study.cases]


def run_study(study: Study, *, runs_dir: Path, jobs: int = 2, transport: str | None = None,
              pin: bool = True, log=None, reuse: bool = False) -> list[dict]:
    """Rows in case order (every case has one, failed or not). `reuse`: a case whose results
    folder already holds a complete run of the same scenario (same hash) is not rerun."""
    tasks = _tasks(study, Path(runs_dir), transport, reuse)
    rows: dict[str, dict] = {}
    for t in tasks:
        if t["invalid"]:
            rows[t["name"]] = run_case(t)
    # the cheap reference runs last, so the workers finish together
    todo = sorted((t for t in tasks if t["name"] not in rows), key=lambda t: t["controller"] == "passive")
    n_all, done = len(tasks), len(rows)
    cpus = None
    try:
        avail = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        avail = []
    if pin and 1 <= jobs <= len(avail):
        cpus = avail[-jobs:]
    tries: dict[str, int] = {}
    # import the heavy modules once here: forked workers inherit them (scipy, matplotlib)
    from . import launch, report, scenario, tracefile  # noqa: F401
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    while todo:
        counter = ctx.Value("i", 0)
        retry = []
        with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx, initializer=_init_worker,
                                 initargs=(cpus, counter)) as pool:
            futures = {pool.submit(run_case, t): t for t in todo}
            for fut in as_completed(futures):
                t = futures[fut]
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    tries[t["name"]] = tries.get(t["name"], 0) + 1
                    if tries[t["name"]] < 2:
                        retry.append(t)
                        continue
                    row = {**_base_row(t), "status": "failed", "error": "the worker process died"}
                except Exception as e:  # noqa: BLE001
                    row = {**_base_row(t), "status": "failed", "error": _one_line(f"{type(e).__name__}: {e}")}
                rows[t["name"]] = row
                done += 1
                if log:
                    log(_progress_line(done, n_all, row))
        todo = retry
    for t in tasks:  # the invalid ones, reported at the start, are logged too
        if t["invalid"] and log:
            log(_progress_line(0, n_all, rows[t["name"]]))
    return [rows[t["name"]] for t in tasks]


def _progress_line(i: int, n: int, row: dict) -> str:
    head = f"[{i}/{n}] {row['scenario']}: {row['status']}" + (" (reused)" if row.get("reused") else "")
    if row["status"] == "ok":
        std = row.get("std")
        return head + (f"  std {std:.2f} N" if std is not None else "") + \
            (f"  ({row['wall_s']:.1f} s)" if row.get("wall_s") else "")
    return head + f"  {row.get('error', '')}"


# --------------------------------------------------------------------------- the table
LOST_CONTACT_PCT = 50.0  # a run without contact over this share of the window is no control result


def add_reductions(rows: list[dict], baseline: str = "passive") -> list[dict]:
    """std_reduction_pct = 100 (std_ref - std) / std_ref, reference = the baseline run of the
    same (model, speed, catenary), with the same actuator when there is one. A run that lost
    the wire for LOST_CONTACT_PCT % of the window or more gets the status 'lost-contact' and
    no reduction (its std is the std of a force that is mostly zero)."""
    for r in rows:
        if r.get("status") == "ok" and (r.get("loss_pct") or 0.0) >= LOST_CONTACT_PCT:
            r["status"] = "lost-contact"
            r["error"] = (f"no contact in {r['loss_pct']:.0f} % of the evaluation window: the pantograph "
                          "left the wire (unstable or saturated control)")
    refs = [r for r in rows if r["controller"] == baseline and r.get("status") == "ok" and r.get("std")]
    for r in rows:
        same = [q for q in refs if (q["model"], q["speed"], q["catenary"]) == (r["model"], r["speed"], r["catenary"])]
        ref = next((q for q in same if q["actuator"] == r["actuator"]), same[0] if same else None)
        r["reference"] = ref["scenario"] if ref else None
        if ref and r.get("status") == "ok" and r.get("std") is not None:
            r["std_reduction_pct"] = 100.0 * (ref["std"] - r["std"]) / ref["std"]
        else:
            r["std_reduction_pct"] = None
    return rows


def _fmt(key: str, value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return str(value)


def _status_text(r: dict) -> str:
    s = r.get("status") or "?"
    return s if s == "ok" else f"**{s}**"


def markdown_table(rows: list[dict]) -> str:
    keys = [k for k in MD_KEYS if k != "catenary" or len({r["catenary"] for r in rows}) > 1]
    spec = {k: (md, fmt) for k, _, md, fmt in COLUMNS}
    lines = ["| " + " | ".join(spec[k][0] for k in keys) + " |",
             "|" + "|".join("---" if k in ("scenario", "controller", "model", "actuator", "catenary", "status")
                            else "---:" for k in keys) + "|"]
    for r in rows:
        cells = [_status_text(r) if k == "status" else _fmt(k, r.get(k), spec[k][1]) for k in keys]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["", "Failed cases:", ""]
        lines += [f"- `{r['scenario']}` ({r['status']}): {r.get('error') or ''}".replace("|", "\\|") for r in failed]
    return "\n".join(lines)


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c for _, c, _, _ in COLUMNS])
    for r in rows:
        w.writerow(["" if r.get(k) is None else (repr(r[k]) if isinstance(r[k], float) else r[k])
                    for k, _, _, _ in COLUMNS])
    return buf.getvalue()


def _sort_rows(rows: list[dict], order: list[str]) -> list[dict]:
    ctl_order = {c: i for i, c in enumerate(dict.fromkeys(order))}
    act_class = lambda a: 0 if a in IDEAL else 1  # noqa: E731
    return sorted(rows, key=lambda r: (r["model"], r["catenary"], act_class(r["actuator"]),
                                       r["speed"] if isinstance(r["speed"], (int, float)) else 0.0,
                                       ctl_order.get(r["controller"], 99), r["actuator"], r["scenario"]))


def write_outputs(study: Study, rows: list[dict], out: Path, *, plots: bool = True, command: str = "",
                  doc: Path | None = None) -> dict:
    """table.md, table.csv, study.json and the figures in OUT; the block in DOC."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[tuple[str, str]] = []
    if plots:
        try:
            from .study_plots import study_figures
            figures = study_figures(rows, out, baseline=study.baseline or "passive")
        except Exception as e:  # noqa: BLE001 - the table matters more than the figures
            print(f"plant-server study: figures failed: {type(e).__name__}: {e}", file=sys.stderr)
    (out / "table.csv").write_text(csv_text(rows))
    (out / "study.json").write_text(json.dumps({"name": study.name, "title": study.title, "command": command,
                                                "sources": study.sources, "rows": rows}, indent=2,
                                               default=str) + "\n")
    md_self = _markdown(study, rows, figures, out, command)
    (out / "table.md").write_text(md_self)
    if doc is not None:
        update_doc(Path(doc), _markdown(study, rows, figures, Path(doc).parent, command, heading=False))
    return {"table_md": str(out / "table.md"), "table_csv": str(out / "table.csv"), "figures": figures}


def _markdown(study: Study, rows, figures, rel_to: Path, command: str, heading: bool = True) -> str:
    ok = sum(r.get("status") == "ok" for r in rows)
    parts = []
    if heading:
        parts += [f"# {study.title}", ""]
        if study.description:
            parts += [study.description.strip(), ""]
    parts += [f"{len(rows)} cases, {ok} ok, {len(rows) - ok} not. Regenerate with:", "",
              f"    {command}" if command else "", "",
              "std/max/min: contact force (20 Hz low-pass) over the evaluation window; loss: % of the window "
              "without contact; head pp: largest per-span peak-to-peak of the head; u RMS: the control force "
              "on the pantograph (air spring: the delivered force deviation); sat: % of the window with the air "
              "spring saturated (request at or beyond its range); std red.: 100 (std_passive - std) / "
              "std_passive against the passive run of the same model and speed (positive = better; none for a "
              f"run that lost the wire in >= {LOST_CONTACT_PCT:g} % of the window: status lost-contact).", "",
              markdown_table(rows), ""]
    if figures:
        parts += ["## Figures", ""]
        for caption, path in figures:
            parts += [f"![{caption}]({os.path.relpath(path, rel_to)})", "", f"*{caption}*", ""]
    return "\n".join(parts)


def update_doc(doc: Path, block: str) -> None:
    """Put `block` between the study markers of `doc` (appended, with markers, if absent)."""
    text = doc.read_text() if doc.exists() else ""
    new = f"{BEGIN}\n{block.rstrip()}\n{END}"
    if BEGIN in text and END in text and text.index(BEGIN) < text.index(END):
        a, b = text.index(BEGIN), text.index(END) + len(END)
        text = text[:a] + new + text[b:]
    else:
        text = (text.rstrip() + "\n\n" if text.strip() else "") + new + "\n"
    doc.parent.mkdir(parents=True, exist_ok=True)
    tmp = doc.with_name(doc.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, doc)


# --------------------------------------------------------------------------- CLI
EPILOG = """\
examples:
  plant-server study scenarios/study/ci-study.toml --out results/ci-study
  plant-server study scenarios/study/thesis-study.toml --out docs/control-study --doc docs/control-study.md
  plant-server study scenarios/pd.toml scenarios/quickstart.toml --jobs 2
  plant-server study scenarios/study/thesis-study.toml --only 'lqr*_thesis-2mass_*' --list
  plant-server study scenarios/study/thesis-study.toml --reuse ...   # rerun only what is not done

exit status: 0 every case ran; 1 some case failed (the table says which and why); 2 bad
study file or usage.
"""


def register(sub) -> None:
    p = sub.add_parser("study", help="run a set of scenarios on all cores, write one comparison table",
                       description=__doc__, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", metavar="FILE", help="study files ([study] …) and/or scenario files")
    p.add_argument("--out", type=Path, metavar="DIR", help="table and figures (default results/study/<name>)")
    p.add_argument("--runs", type=Path, metavar="DIR",
                   help="the runs' results folders (default results/study/<name>/runs)")
    p.add_argument("--jobs", type=int, metavar="N", help="runs at a time (default: the study's jobs, else 2)")
    p.add_argument("--transport", choices=("tcp", "memory"), help="override transport.kind of every case")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key in every case, e.g. run.distance=260; repeatable")
    p.add_argument("--only", metavar="GLOB", help="run only the cases whose name matches (plus their references)")
    p.add_argument("--doc", type=Path, metavar="FILE", help="also put the table and figures into FILE between "
                   f"{BEGIN} and {END}")
    p.add_argument("--reuse", action="store_true", help="do not rerun a case whose results folder holds a "
                   "complete run of the same scenario (e.g. rerun only what failed)")
    p.add_argument("--list", action="store_true", help="print the cases and exit")
    p.add_argument("--no-pin", action="store_true", help="do not pin each worker to its own CPU")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=main)


def main(args) -> int:
    try:
        study = load_study(args.files, args.sets, args.only)
    except ScenarioError as e:
        print(f"plant-server study: {e}", file=sys.stderr)
        return EXIT_USAGE
    if args.list:
        for c in study.cases:
            extra = " (reference, added)" if c.added else ""
            extra += f"  INVALID: {c.invalid}" if c.invalid else ""
            print(f"{c.name}: controller={c.controller} model={c.model} speed={c.speed} "
                  f"actuator={c.actuator} catenary={c.catenary}{extra}")
        print(f"{len(study.cases)} cases")
        return EXIT_OK
    jobs = args.jobs or study.jobs or 2
    if jobs < 1:
        print("plant-server study: --jobs must be >= 1", file=sys.stderr)
        return EXIT_USAGE
    base = Path("results") / "study" / _safe(study.name)
    out = args.out or base
    runs = args.runs or base / "runs"
    log = None if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    if log:
        log(f"plant-server study: {len(study.cases)} cases, {jobs} at a time; runs in {runs}/")
    t0 = time.perf_counter()
    rows = run_study(study, runs_dir=runs, jobs=jobs, transport=args.transport, pin=not args.no_pin, log=log,
                     reuse=args.reuse)
    add_reductions(rows, study.baseline or "passive")
    rows = _sort_rows(rows, [c.controller for c in study.cases if c.added] + [c.controller for c in study.cases])
    command = "plant-server study " + " ".join(_quote(a) for a in getattr(args, "argv", None) or _argv(args))
    paths = write_outputs(study, rows, out, plots=not args.no_plots, command=command, doc=args.doc)
    n_bad = sum(r.get("status") != "ok" for r in rows)
    if not args.quiet:
        print(markdown_table(rows))
        print(f"\n{len(rows) - n_bad}/{len(rows)} cases ok in {time.perf_counter() - t0:.0f} s; "
              f"table: {paths['table_md']} and {paths['table_csv']}")
    return EXIT_OK if n_bad == 0 else EXIT_FAILED


def _argv(args) -> list[str]:
    out = [str(f) for f in args.files]
    if args.out:
        out += ["--out", str(args.out)]
    if args.doc:
        out += ["--doc", str(args.doc)]
    for s in args.sets:
        out += ["--set", s]
    if args.only:
        out += ["--only", args.only]
    if args.transport:
        out += ["--transport", args.transport]
    return out


def _quote(a: str) -> str:
    return a if re.fullmatch(r"[A-Za-z0-9_./=:+-]+", a) else "'" + a.replace("'", "'\\''") + "'"
