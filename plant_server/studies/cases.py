"""The study-file format of `plant-server study` (see plant_server/commands/study.py) and its
expansion into cases: a [study] file is merged over its base scenario and expanded into the
cartesian product of every [[study.case]]; plain scenario files are one case each. Every
case is validated (with the command line's --set), named, and a reference run of the
baseline controller is added for every (model, speed, catenary) that has none.
"""
from __future__ import annotations

import copy
import fnmatch
import math
import re
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path

from plant_server.config.errors import ScenarioError
from plant_server.config.sets import set_dotted
from plant_server.config.toml_file import read_toml
from plant_server.studies.paths import resolve, resolve_sections

__all__ = ["Case", "Study", "load_study", "slug", "STUDY_KEYS", "CASE_KEYS", "FACTORS"]

STUDY_KEYS = ("name", "title", "description", "base", "baseline", "jobs", "set", "params", "case")
MAX_CASES = 10_000  # cases per study: at ~1 s of CPU per short case, hours on a workstation

CASE_KEYS = ("controller", "controllers", "model", "speed", "actuator", "catenary", "params", "set", "name", "sweep")
FACTORS = ("controller", "model", "speed", "actuator", "catenary")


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
    variant: str = ""  # the study case's `name` (a prefix telling apart runs of one controller)
    sweep: dict | None = None  # {param: value} of a sweep point ([[study.case]] sweep = {...})
    layout: str = ""  # several pantographs ([[plant.pantographs]]): "lead@0 trail@200"; "" for one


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
def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def slug(text: str) -> str:
    """`text` as a piece of a file or folder name: runs of other characters become '-'."""
    return re.sub(r"[^A-Za-z0-9._-]+", "-", str(text)).strip("-") or "x"


def _speed_text(v) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def _finish_case(case: Case, sets: list[str]) -> Case:
    """Validate the case's scenario (with the command line's --set) and read its labels."""
    from plant_server.config.scenario import scenario_from_dict
    try:
        sc = scenario_from_dict(case.raw, name=case.name, source=case.source, sets=sets)
    except ScenarioError as e:
        case.invalid = "; ".join(e.problems) if hasattr(e, "problems") else str(e)
        p = case.raw.get("plant") or {}
        case.controller = str((case.raw.get("controller") or {}).get("name", case.controller))
        case.controller = controllers_label(case.raw) or case.controller
        case.model, case.actuator = str(p.get("model", case.model)), str(p.get("actuator", case.actuator))
        case.catenary = str(p.get("catenary", "analytic"))
        case.speed = p.get("speed", case.speed)
        case.layout = pantograph_layout(case.raw)
        return case
    case.raw = sc.raw
    case.hash = sc.hash
    case.controller, case.model, case.actuator = sc.controller.name, sc.plant.model, sc.plant.actuator
    case.catenary, case.speed = sc.plant.catenary, sc.plant.speed
    case.layout = pantograph_layout(case.raw)
    if (grouped := controllers_label(case.raw)) is not None:
        case.controller = grouped
    return case


def pantograph_layout(raw: dict) -> str:
    """"lead@0 trail@200": the pantographs of a scenario with [[plant.pantographs]] (their names
    and positions, m behind the first), "" for a single pantograph. Runs compare only with a
    reference run of the same layout."""
    entries = (raw.get("plant") or {}).get("pantographs")
    if not isinstance(entries, list) or len(entries) < 2:
        return ""
    return " ".join(f"{e.get('name', i)}@{float(e.get('position', 0.0)):g}" if isinstance(e, dict) else str(e)
                    for i, e in enumerate(entries))


def controllers_label(raw: dict) -> str | None:
    """A scenario with one controller per pantograph ([controllers.GROUP]): its controllers as the
    trace's controller column names them, `lead=lqr-actuator;trail=passive` (the pantographs'
    order), or the one name when every pantograph has the same; None without [controllers]."""
    tables = raw.get("controllers")
    if not isinstance(tables, dict) or not tables:
        return None
    entries = (raw.get("plant") or {}).get("pantographs")
    order = [e.get("name") for e in entries if isinstance(e, dict)] if isinstance(entries, list) else []
    groups = [g for g in order if g in tables] + [g for g in tables if g not in order]
    names = {g: str((tables[g] or {}).get("name", "?")) if isinstance(tables[g], dict) else "?" for g in groups}
    if len(set(names.values())) == 1:
        return next(iter(names.values()))
    return ";".join(f"{g}={n}" for g, n in names.items())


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
                base = read_toml(bp)
            except ScenarioError as e:
                problems.append(f"study.base: {bp}: " + "; ".join(getattr(e, "problems", [str(e)])))
    own = copy.deepcopy({k: v for k, v in raw.items() if k != "study"})
    resolve_sections(own, path.parent)  # the study file's paths are its folder's
    base = _merge(base, own)
    common_sets = st.get("set", {})
    params_by_ctl = st.get("params", {})
    for key, tbl in (("set", common_sets), ("params", params_by_ctl)):
        if not isinstance(tbl, dict):
            problems.append(f"study.{key}: expected a table")
    cases_raw = st.get("case", [])
    if not isinstance(cases_raw, list) or not cases_raw:
        problems.append("study.case: give at least one [[study.case]] with controller/model/speed/actuator lists")
        cases_raw = []
    out, total = [], 0
    for i, c in enumerate(cases_raw):
        where = f"study.case[{i}]"
        if not isinstance(c, dict):
            problems.append(f"{where}: expected a table")
            continue
        for k in sorted(set(c) - set(CASE_KEYS)):
            problems.append(f"{where}.{k}: unknown key; allowed: {', '.join(CASE_KEYS)}")
        per_pantograph: dict[str, dict] = {}
        if "controllers" in c:  # several pantographs: a controller per pantograph, each combination a case
            per_pantograph = _controller_combinations(c, where, problems)
            if not per_pantograph:
                continue
            c = {**c, "controller": list(per_pantograph)}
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
        points = _sweep_points(c.get("sweep"), f"{where}.sweep", problems)
        keys = list(lists)
        n_case = math.prod(len(v) for v in lists.values()) * len(points)
        if total + n_case > MAX_CASES:  # counted before building: a huge grid costs nothing here
            problems.append(f"{where}: {total + n_case:,} cases so far, more than a study runs ({MAX_CASES:,}; "
                            "each case is a whole run): split the study or give fewer values")
            break
        total += n_case
        for combo, point in product(product(*(lists[k] for k in keys)), points):
            labels = dict(zip(keys, combo))
            sc = copy.deepcopy(base)
            ctl = labels["controller"]
            ctl_params = {**(params_by_ctl.get(ctl, {}) if isinstance(params_by_ctl, dict) else {}),
                          **(c.get("params", {}) if isinstance(c.get("params"), dict) else {}), **(point or {})}
            if ctl in per_pantograph:  # [controllers.G] tables, no [controller]
                sc.pop("controller", None)
                sc["controllers"] = {g: {"name": resolve(name, path.parent),
                                         "params": dict(params_by_ctl.get(name, {}) if isinstance(params_by_ctl, dict)
                                                        else {})}
                                     for g, name in per_pantograph[ctl].items()}
            else:
                sc.setdefault("controller", {})
                if not isinstance(sc["controller"], dict):
                    sc["controller"] = {}
                sc["controller"]["name"] = resolve(ctl, path.parent)
                sc["controller"]["params"] = ctl_params
            plant = sc.setdefault("plant", {})
            for k in ("model", "actuator", "catenary"):
                if k in labels:
                    plant[k] = resolve(labels[k], path.parent)
            if "speed" in labels:
                plant.pop("speed_profile", None)
                plant["speed"] = labels["speed"]
            for tbl in (common_sets, c.get("set", {})):
                if isinstance(tbl, dict):
                    for key, value in tbl.items():
                        if (err := set_dotted(sc, str(key), value)):
                            problems.append(f"{where}: set {err}")
            prefix = c.get("name")
            if point:
                labels["sweep"] = point
                prefix = "-".join([str(prefix or "sweep")] + [f"{k}{v:g}" for k, v in point.items()])
            out.append((prefix, sc, labels))
    return st, out


def _controller_combinations(c: dict, where: str, problems: list[str]) -> dict[str, dict[str, str]]:
    """A case's `controllers = [{lead = "lqr-actuator", trail = "passive"}, ...]` (one table or a
    list of them: each a case) as {label: {pantograph: controller}}, the label as the trace's
    controller column names it (`lead=lqr-actuator;trail=passive`; one name when all are the same)."""
    for k in ("controller", "params", "sweep"):
        if k in c:
            problems.append(f"{where}.{k}: not with `controllers` (a controller per pantograph); give a "
                            "controller's parameters in [study.params.NAME]")
            return {}
    tables = c["controllers"] if isinstance(c["controllers"], list) else [c["controllers"]]
    out: dict[str, dict[str, str]] = {}
    for j, t in enumerate(tables):
        if not (isinstance(t, dict) and t and all(isinstance(g, str) and isinstance(n, str) for g, n in t.items())):
            problems.append(f"{where}.controllers[{j}]: expected a table pantograph = controller name, e.g. "
                            f"{{ lead = \"lqr-actuator\", trail = \"passive\" }}, got {t!r}")
            return {}
        label = controllers_label({"controllers": {g: {"name": n} for g, n in t.items()}})
        out[label] = dict(t)
    return out


def _sweep_points(sweep, where: str, problems: list[str]) -> list[dict | None]:
    """[{param: value}] of a case's `sweep = {param = [values], ...}`: one point per index, the
    lists zipped (equal lengths: kp and ki swept together), [None] without a sweep."""
    if sweep is None:
        return [None]
    if not isinstance(sweep, dict) or not sweep:
        problems.append(f"{where}: expected a table of controller parameters, each a list of numbers, "
                        "e.g. sweep = { r = [0.01, 0.1, 1.0] }")
        return [None]
    lens = set()
    for k, v in sweep.items():
        if not (isinstance(v, list) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                     for x in v)):
            problems.append(f"{where}.{k}: expected a non-empty list of numbers, got {v!r}")
            return [None]
        lens.add(len(v))
    if len(lens) > 1:
        problems.append(f"{where}: the lists are swept together (zipped) and must have one length, got "
                        + ", ".join(f"{k}: {len(v)}" for k, v in sweep.items()))
        return [None]
    return [{k: float(v[i]) for k, v in sweep.items()} for i in range(lens.pop())]


def load_study(paths, sets=(), only: str | None = None) -> Study:
    """Cases of one or more study/scenario files, references added, names unique."""
    problems_by_file: list[tuple[str, list[str]]] = []
    cases: list[Case] = []
    name = title = description = None
    jobs = baseline = None
    sources = []
    baseline_set = False
    for p in map(Path, paths):
        raw = read_toml(p)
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
                case_name = "_".join(slug(x) for x in ([prefix] if prefix else []) + [
                    labels.get("controller", "?"), labels.get("model", (sc.get("plant") or {}).get("model", "")),
                    labels.get("actuator", (sc.get("plant") or {}).get("actuator", "")),
                    _speed_text(labels.get("speed", (sc.get("plant") or {}).get("speed", "")))] if x != "")
                cases.append(Case(case_name, sc, str(p), expanded=True, variant=str(prefix or ""),
                                  sweep=labels.get("sweep")))
        else:
            cases.append(Case(slug(p.stem), raw, str(p)))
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
                c.name = f"{c.name}_{slug(c.catenary)}"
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
    return (c.model, c.speed, c.catenary, c.layout)


def _missing_references(cases: list[Case], baseline: str, sets: list[str]) -> list[Case]:
    """A reference run for every (model, speed, catenary, layout) that has none: a copy of the first
    case of the group with the baseline controller and no controller parameters (a case with a
    controller per pantograph, [controllers.GROUP], gets the baseline in each group, so that the
    reference runs as the case does: a process per pantograph)."""
    have = {_reference_key(c) for c in cases if c.controller == baseline and not c.invalid}
    added, done = [], set()
    for c in cases:
        key = _reference_key(c)
        if c.invalid or key in have or key in done:
            continue
        done.add(key)
        raw = copy.deepcopy(c.raw)
        groups = raw.pop("controllers", None)
        if isinstance(groups, dict) and groups:  # a controller per pantograph: the baseline on each, alike
            raw["controllers"] = {g: {"name": baseline, "params": {}} for g in groups}
        else:
            raw["controller"] = {"name": baseline, "params": {}}  # several pantographs: it answers them all
        raw.pop("swap", None)
        raw.pop("standby", None)
        if c.expanded:
            name = "_".join(slug(x) for x in (baseline, c.model, c.actuator, _speed_text(c.speed)))
            if c.name.endswith("_" + slug(c.catenary)):  # the study runs several catenaries
                name += "_" + slug(c.catenary)
        else:
            name = f"{slug(baseline)}_{c.name}"
        ref = _finish_case(Case(name, raw, c.source, added=True, expanded=c.expanded), sets)
        added.append(ref)
    return added
