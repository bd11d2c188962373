"""What `plant-server calibrate` writes: the fitted parameter file (loadable as
`plant.model = "FILE"`) and the fit report (Markdown), both from a FitResult."""
from __future__ import annotations

import math
import shlex
from pathlib import Path

from plant_server.calibration.fit import WEIGHTS, FitResult, FitSettings
from plant_server.calibration.report_checks import bounds_section, holdout_section, plausibility_section, rel_rms
from plant_server.calibration.settings import run_catenary_params, split_values, transferable
from plant_server.models.pantograph.params import load_params
from plant_server.config.sets import toml_value

__all__ = ["command_line", "write_param_file", "write_report"]


def _key(k: str) -> str:
    """A TOML key: quoted when dotted (catenary.damping_factor is one name, not a sub-table)."""
    return f'"{k}"' if "." in k else k


def _inline(d: dict) -> str:
    return "{ " + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in d.items()) + " }"


def command_line(table_spec: str, out: Path, s: FitSettings, report: Path | None = None, *,
                 holdout=None, allow_bounds: bool = False) -> str:
    """The command that regenerates a fit; holdout: the speeds of the leave-out fit, False
    for --no-holdout, None for the default split."""
    cmd = ["plant-server", "calibrate", table_spec, "--out", str(out)]
    if report is not None:
        cmd += ["--report", str(report)]
    cmd += ["--model", s.model]
    cmd += [x for p in s.params for x in ("--fit", f"{p.name}={p.lo:g}:{p.hi:g}:{p.start:g}")]
    cmd += [x for k, v in s.overrides.items() for x in ("--override", f"{k}={v:g}")]
    cmd += ["--max-evals", str(s.max_evals), "--starts", str(s.starts), "--local-starts", str(s.local_starts),
            "--spans", str(s.spans), "--skip-spans", str(s.skip_spans), "--dt", f"{s.dt:g}",
            "--substeps", str(s.substeps), "--seed", str(s.seed), "--extremes", s.extremes]
    cmd += [x for k, v in s.weights.items() if v != WEIGHTS.get(k) for x in ("--weight", f"{k}={v:g}")]
    if holdout is False:
        cmd.append("--no-holdout")
    elif holdout is not None:
        cmd += ["--holdout", ",".join(f"{v:g}" for v in holdout)]
    if allow_bounds:
        cmd.append("--allow-bounds")
    return shlex.join(cmd)


def write_param_file(res: FitResult, path: Path, cmd: str, *, holdout: dict | None = None) -> None:
    """The fitted set as a parameter file in the shape of data/pantographs.toml (one set at
    the top level), so that `plant.model = "PATH"` loads it; fitted catenary rules in its
    [catenary] table; provenance (and the leave-speeds-out check) in [calibration]."""
    s = res.settings
    values = {**s.overrides, **res.fitted}
    p = load_params(s.model, split_values(values)[0])
    v = dict(p.values)
    rules = run_catenary_params(res.table, s.model, values)
    rules = {k: x for k, x in rules.items() if k in dict(p.catenary_rules) or f"catenary.{k}" in values}
    lines = [f"# Pantograph parameters fitted by `plant-server calibrate` to {res.table.source}",
             f"# ({res.table.catenary}, {res.table.direction} knee, {res.table.preload:g} N).",
             f"# Regenerate: {cmd}",
             f'# Use: plant.model = "{path.as_posix()}"'
             " (every value stays overridable from [plant.overrides]).",
             f"# Fitted: {', '.join(res.fitted)}; the other values are {s.model!r}'s"
             + (f" with overrides {s.overrides}" if s.overrides else "") + "."]
    if p.modal:
        lines.append(f"# NOTE: {s.model!r} adds a modal catenary mass that a parameter file cannot ask for: "
                     f'use plant.model = "{s.model}" with these values in [plant.overrides].')
    lines += ["", f"description = {toml_value(f'{s.model} fitted to {res.table.name} ({res.table.catenary})')}",
              'status = "calibrated"']
    n = p.n_bodies
    if n == 2:
        keys = ["m1", "k1", "c1", "m2", "k2", "c2"]
        lines += [f"{k} = {toml_value(v[k])}" for k in keys]
    else:
        for letter in "mkc":
            lines.append(f"{letter} = {toml_value([v[f'{letter}{i}'] for i in range(1, n + 1)])}   # head first")
    extra = [k for k in ("j1", "b", "l", "ks", "ds", "contact_stiffness") if k in v]
    lines += [f"{k} = {toml_value(v[k])}" for k in extra]
    if p.preload_choices and "preload" not in s.overrides:
        lines.append(f"preload = {toml_value(list(p.preload_choices))}   # N, chosen per catenary as in {s.model!r}")
    elif p.preload is not None:
        lines.append(f"preload = {toml_value(p.preload)}")
    lines.append(f"aero = {toml_value(p.aero_formula if p.aero_kind == 'polynomial' else p.aero_kind)}")
    lines.append(f"aero_body = {toml_value(p.aero_body)}")
    if p.air_spring_range is not None:
        lines.append(f"air_spring_range = {toml_value(list(p.air_spring_range))}")
    if rules:
        lines += ["", "[catenary]   # catenary rules fitted with the set: applied to the named catenaries unless a "
                  "scenario's [plant.catenary_params] says otherwise"]
        lines += [f"{k} = {toml_value(x)}" + ("" if transferable(f"catenary.{k}") else
                                              f"   # an absolute value of {res.table.catenary}: it does not transfer")
                  for k, x in rules.items()]
    lines += ["", "[calibration]   # provenance (ignored by the loader)",
              f"table = {toml_value(res.table.source)}", f"base_model = {toml_value(s.model)}",
              f"fitted = {toml_value(list(res.fitted))}",
              f"bounds = {_inline({q.name: [q.lo, q.hi] for q in s.params})}",
              f"start = {_inline(res.start)}",
              f"at_bounds = {toml_value([name for name, _, _ in res.at_bounds])}",
              f"cost = {toml_value(res.cost)}", f"cost_start = {toml_value(res.cost_start)}",
              f"speed = {toml_value(list(res.table.speed))}",
              f"std = {toml_value([st['std'] for st in res.stats])}   # N, the fitted set's runs at those speeds",
              f"evaluations = {res.evaluations}",
              f"spans = {s.spans}", f"skip_spans = {s.skip_spans}", f"dt = {toml_value(s.dt)}",
              f"substeps = {s.substeps}", f"extremes = {toml_value('stat' if res.stat_extremes else 'raw')}",
              f"weights = {toml_value(s.weights)}"]
    for info in res.local:  # where each local search ended: the fit's other minima
        end = {"cost_start": info["cost_start"], "cost_end": info["cost_end"], **(info["end"] or {})}
        if info.get("end_std"):
            end["std"] = info["end_std"]
        lines += ["", "[[calibration.local_search]]"] + [f"{_key(k)} = {toml_value(x)}" for k, x in end.items()
                                                         if x is not None]
    if holdout is not None:  # the leave-speeds-out check, for docs/validation.md
        r = holdout["result"]
        lines += ["", "[calibration.holdout]   # the same fit on fit_speeds only; std predicted at held",
                  f"fit_speeds = {toml_value(list(holdout['fit_speeds']))}", f"held = {toml_value(list(holdout['held']))}",
                  f"fitted = {_inline(r.fitted)}", f"at_bounds = {toml_value([n for n, _, _ in r.at_bounds])}",
                  f"std_table = {toml_value([e['std_table'] for e in holdout['errors']])}",
                  f"std_predicted = {toml_value([e['std_pred'] for e in holdout['errors']])}",
                  f"std_fitted = {toml_value([st['std'] for st in r.stats])}"]
    lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")


def _f(x, nd=2) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def write_report(res: FitResult, path: Path, param_path: Path, cmd: str, *, checks: dict | None = None,
                 holdout: dict | None = None) -> None:
    """The Markdown report; `checks` (checks.run_checks) and `holdout` (command.run_holdout)
    add their sections when given."""
    t, s = res.table, res.settings
    kmax, kmin = ("stat_max", "stat_min") if res.stat_extremes else ("max", "min")
    errs = [st["std"] - sd for st, (_, _, sd, _, _) in zip(res.stats, t.rows())]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    rel = rel_rms(e / sd for e, sd in zip(errs, t.std))
    mean_err = max(abs(st["mean"] / m - 1) for st, (_, m, _, _, _) in zip(res.stats, t.rows()))
    out = [f"# Calibration: {s.model} fitted to {t.name}", "",
           f"Generated by `{cmd}`; do not edit by hand.", "",
           f"- **Table:** `{t.source}` — {t.catenary}, {t.direction} knee, preload {t.preload:g} N, "
           f"{len(t.speed)} speeds ({t.speed[0]:g}–{t.speed[-1]:g} km/h).",
           f"- **Parameter file:** `{param_path.as_posix()}` (use as `plant.model = \"{param_path.as_posix()}\"`).",
           f"- **Runs:** passive, actuator `{s.actuator}`, {s.spans} evaluated spans per speed plus {s.skip_spans} "
           f"skipped at each end, dt {s.dt * 1e3:g} ms, {s.substeps} RK4 substep(s), force low-pass "
           f"{s.filter_hz:g} Hz (EN 50317).",
           f"- **Objective:** 0.5·Σ r² over speeds, r = {s.weights['std']:g}·Δstd, {s.weights['max']:g}·Δmax, "
           f"{s.weights['min']:g}·Δmin [N]. "
           + ("The table's max/min are mean ± 3 std at every speed (statistical extremes), so they are "
              "compared with our mean ± 3 std." if res.stat_extremes else
              "max/min are compared with the filtered maximum/minimum over the window.")
           + " The mean is not a target: preload + aerodynamic uplift fix it; it is checked below.",
           f"- **Search:** start point + {res.sobol_points} Sobol points (seed {s.seed}), then bounded least "
           f"squares from the best {len(res.local)}; {res.evaluations} parameter sets simulated "
           f"(budget {s.max_evals}), {s.workers} worker process(es), wall time {res.wall_s:.1f} s.",
           f"- **Cost:** {res.cost_start:.4g} at the start → **{res.cost:.4g}** fitted; RMS std error "
           f"{rms:.2f} N (relative: **{100 * rel:.2f} % RMS**), largest mean error {100 * mean_err:.2f} %.", "",
           "## Parameters", "", "| name | start | fitted | lower | upper | note |", "|---|---:|---:|---:|---:|---|"]
    on_bound = {name for name, _, _ in res.at_bounds}
    for p in s.params:
        note = "**on a bound**" if p.name in on_bound else ("catenary rule" if p.name.startswith("catenary.") else "")
        out.append(f"| {p.name} | {p.start:.6g} | **{res.fitted[p.name]:.6g}** | {p.lo:g} | {p.hi:g} | {note} |")
    out += ["", "## Table vs fitted, per speed", "",
            f"Statistics of the 20 Hz filtered contact force over the evaluation window; max/min columns "
            f"of ours are `{kmax}`/`{kmin}`; 'start' is the starting set.", "",
            "| speed km/h | mean table | mean fit | std table | std start | std fit | std error % | max table "
            "| max fit | min table | min fit | loss % | stop % |", "|" + "---:|" * 13]
    for st, s0, (v, m, sd, mx, mn) in zip(res.stats, res.stats_start, t.rows()):
        std0 = f"{s0['std']:.2f}" if "std" in s0 else "–"
        out.append(f"| {v:g} | {m:.2f} | {st['mean']:.2f} | {sd:.2f} | {std0} | **{st['std']:.2f}** | "
                   f"{100 * (st['std'] / sd - 1):+.1f} | {mx:.2f} | {st[kmax]:.2f} | {mn:.2f} | {st[kmin]:.2f} | "
                   f"{st['loss_pct']:.2f} | {st['stop_pct']:.1f} |")
    out += [""] + bounds_section(res)[:-1]
    if holdout is not None or checks is not None:
        out += [""] + holdout_section(holdout)[:-1]
    if checks is not None:
        out += [""] + plausibility_section(checks, res)[:-1]
    out += ["", "## Search", "", "Each local search starts from one of the best points of the global stage; "
            "where they end apart, the table has more than one local fit.", "",
            "| local search | start | end | start cost | end cost | std at the end, N | fun calls | Jacobians "
            "| sets | status |", "|---|---|---|---:|---:|---|---:|---:|---:|---|"]
    for i, info in enumerate(res.local, 1):
        pts = [", ".join(f"{k} {v:.4g}" for k, v in (info[key] or {}).items()) or "–" for key in ("start", "end")]
        std = ", ".join(f"{x:.1f}" for x in info["end_std"]) if info.get("end_std") else "–"
        out.append(f"| {i} | {pts[0]} | {pts[1]} | {_f(info['cost_start'], 4)} | {_f(info['cost_end'], 4)} | "
                   f"{std} | {info['nfev']} | {info['njev']} | {info['evaluations']} | {info['message']} |")
    notes = []
    if res.failed:
        notes.append(f"{len(res.failed)} parameter set(s) could not be run and counted as far off; the first: "
                     f"{res.failed[0][1]} at " + ", ".join(f"{k} = {x:.4g}" for k, x in res.failed[0][0].items()))
    if any(st["stop_pct"] > 0 for st in res.stats):
        notes.append("the head-stroke stop engages in the window at some speed (column stop %): part of the "
                     "fitted force variation comes from the stop, not from the suspension alone.")
    if any(st["loss_pct"] > 0 for st in res.stats):
        notes.append("the fitted set loses contact at some speed (column loss %).")
    if notes:
        out += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
