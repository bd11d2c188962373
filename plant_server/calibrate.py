"""plant-server calibrate TABLE --out FILE: fit the pantograph parameters the thesis kept
confidential to a published table of contact-force statistics.

Writes FILE, a parameter set usable as `plant.model = "FILE"` in any scenario, and a
report (FILE with .md, or --report) of the fit: table vs fitted per speed, parameters,
bounds, cost, evaluations, wall time. The fitting itself is plant_server/fit.py.
"""
from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

from .fit import EXTREMES, WEIGHTS, FitParam, FitResult, FitSettings, check_settings, default_fit_params, fit
from .models.params import load_params
from .stat_table import TableError, load_table

__all__ = ["register", "main", "settings_from", "write_param_file", "write_report"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
CONFIG_KEYS = ("model", "fit", "overrides", "weights", "extremes", "spans", "skip_spans", "dt", "substeps",
               "max_evals", "starts", "local_starts", "workers", "seed")
INT_KEYS = ("spans", "skip_spans", "substeps", "max_evals", "starts", "local_starts", "workers", "seed")

EPILOG = """\
TABLE holds one table shaped like [table_3_2] in plant_server/data/thesis_tables.toml
(catenary, direction, preload; arrays speed, mean, std, max, min); pick one of several
with FILE.toml#NAME. The mean is not fitted (preload + aerodynamic table fix it): it is
checked. The residuals are std (weight 1) and max, min (weight 0.2) per speed, in N.
Default fit for the thesis sets: m1 4-12 kg, k1 1000-10000 N/m, c1 0-100 N s/m, c2 0-150 N s/m
(physical ranges of pantograph heads and frame dampers; why: plant_server/fit.py).

examples:
  plant-server calibrate plant_server/data/thesis_tables.toml#table_3_2 --out my-set.toml
  plant-server calibrate table.toml --out fit.toml --fit k1=2000:8000 --fit c1=0:100 --max-evals 80
  plant-server calibrate table.toml --out fit.toml --fit k1=1000:10000:4200 --override m2=12
      then:  plant-server run scenarios/thesis/syt15-closed-60N.toml --set plant.model="fit.toml"

the fit set-up can also live in a [calibrate] section (of TABLE's file or --config FILE):
  [calibrate]
  model = "thesis-2mass"
  fit = { k1 = [1000, 10000], c2 = [0, 150, 90] }    # [lo, hi] or [lo, hi, start]
  max_evals = 160
command-line options win over --config, which wins over TABLE's own [calibrate].
exit status: 0 fitted; 1 a simulation failed; 2 bad TABLE, bad options (every problem listed).
"""


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="fit confidential pantograph parameters to a published statistics table",
                       description=__doc__, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("table", metavar="TABLE", help="TOML file with the statistics table (FILE.toml[#NAME])")
    p.add_argument("--out", required=True, type=Path, metavar="FILE", help="parameter set to write (TOML)")
    p.add_argument("--report", type=Path, metavar="MD", help="fit report (default: FILE with .md)")
    p.add_argument("--config", type=Path, metavar="FILE", help="TOML file with a [calibrate] section")
    p.add_argument("--model", help="parameter set to start from (default thesis-2mass)")
    p.add_argument("--fit", action="append", default=[], metavar="NAME=LO:HI[:START]",
                   help="a parameter to fit with its bounds (repeatable; default m1, k1, c1, c2)")
    p.add_argument("--override", action="append", default=[], metavar="NAME=VALUE",
                   help="fix another parameter of the set (repeatable)")
    p.add_argument("--weight", action="append", default=[], metavar="std|max|min=W", help="residual weight")
    p.add_argument("--extremes", choices=EXTREMES,
                   help="compare max/min with mean +- 3 std (stat), filtered max/min (raw), or detect (auto)")
    for name, kind, what in (("max-evals", int, "parameter sets to simulate at most (one run per speed each)"),
                             ("starts", int, "Sobol points of the global stage"),
                             ("local-starts", int, "least-squares searches from the best points"),
                             ("spans", int, "evaluated spans per speed (8)"),
                             ("skip-spans", int, "spans skipped at each end (2)"),
                             ("dt", float, "exchange step, s (0.001)"), ("substeps", int, "RK4 substeps (1)"),
                             ("workers", int, "processes (default: all cores)"), ("seed", int, "Sobol seed")):
        p.add_argument(f"--{name}", type=kind, help=what)
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=main)


class UsageError(ValueError):
    pass


def _bounds(name: str, spec, where: str) -> FitParam:
    """FitParam from 'LO:HI[:START]' or [lo, hi(, start)]."""
    if isinstance(spec, str):
        parts = spec.split(":")
        try:
            nums = [float(x) for x in parts]
        except ValueError:
            nums = []
    elif isinstance(spec, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in spec):
        nums = [float(x) for x in spec]
    else:
        nums = []
    if len(nums) not in (2, 3):
        raise UsageError(f"{where}: expected {name}=LO:HI or LO:HI:START (numbers), got {spec!r}")
    lo, hi = nums[0], nums[1]
    return FitParam(name, lo, hi, nums[2] if len(nums) == 3 else math.nan)


def _pairs(items: list[str], flag: str) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"{flag} {item!r}: expected NAME=VALUE")
        out[key.strip()] = value.strip()
    return out


def _number(text, where: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise UsageError(f"{where}: expected a number, got {text!r}") from None


def _config(path: Path, where: str) -> dict:
    try:
        with open(path.as_posix().partition("#")[0], "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise UsageError(f"{where} {path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{where} {path}: not valid TOML: {exc}") from None
    sec = data.get("calibrate", {})
    if not isinstance(sec, dict):
        raise UsageError(f"{path}: calibrate: expected a table [calibrate]")
    unknown = [k for k in sec if k not in CONFIG_KEYS]
    if unknown:
        raise UsageError(f"{path}: calibrate.{unknown[0]}: unknown key; allowed: {', '.join(CONFIG_KEYS)}")
    return sec


def settings_from(args, table) -> FitSettings:
    """FitSettings from TABLE's [calibrate], --config and the options (in that order)."""
    cfg: dict = {}
    for source, where in ((Path(args.table), "TABLE"), (args.config, "--config")):
        if source is not None:
            sec = _config(source, where)
            for key in ("fit", "overrides", "weights"):
                if key in sec and not isinstance(sec[key], dict):
                    raise UsageError(f"{source}: calibrate.{key}: expected a table")
                cfg[key] = {**cfg.get(key, {}), **sec.get(key, {})}
            cfg.update({k: v for k, v in sec.items() if k not in ("fit", "overrides", "weights")})
    model = args.model or cfg.get("model", "thesis-2mass")
    overrides = {k: _number(v, f"calibrate.overrides.{k}") for k, v in cfg.get("overrides", {}).items()}
    overrides.update({k: _number(v, f"--override {k}") for k, v in _pairs(args.override, "--override").items()})
    weights = dict(WEIGHTS)
    weights.update({k: _number(v, f"calibrate.weights.{k}") for k, v in cfg.get("weights", {}).items()})
    weights.update({k: _number(v, f"--weight {k}") for k, v in _pairs(args.weight, "--weight").items()})
    specs = {k: _bounds(k, v, f"calibrate.fit.{k}") for k, v in cfg.get("fit", {}).items()}
    specs.update({k: _bounds(k, v, f"--fit {k}") for k, v in _pairs(args.fit, "--fit").items()})
    try:
        base = dict(load_params(model, overrides).values)
        params = default_fit_params(model, overrides) if not specs else ()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if specs:
        unknown = [k for k in specs if k not in base]
        if unknown:
            raise UsageError(f"--fit {unknown[0]}: not a parameter of {model!r}; its parameters: "
                             f"{', '.join(sorted(base))}")
        params = tuple(replace(p, start=min(max(base[p.name], p.lo), p.hi)) if math.isnan(p.start) else p
                       for p in specs.values())
    kw = {k: cfg[k] for k in INT_KEYS + ("dt", "extremes") if k in cfg}
    for key in INT_KEYS + ("dt", "extremes"):
        value = getattr(args, key, None)
        if value is not None:
            kw[key] = value
    kw.setdefault("workers", max(1, min(2, os.cpu_count() or 1)))
    s = FitSettings(model=model, params=params, overrides=overrides, weights=weights, **kw)
    problems = check_settings(s, table)
    if problems:
        raise UsageError("; ".join(problems))
    return s


# ---------------------------------------------------------------------- outputs
def _toml(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    return repr(float(v)) if isinstance(v, float) else repr(v)


def command_line(table_spec: str, out: Path, s: FitSettings, report: Path | None = None) -> str:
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
    return shlex.join(cmd)


def write_param_file(res: FitResult, path: Path, cmd: str) -> None:
    """The fitted set as a parameter file in the shape of data/pantographs.toml (one set at
    the top level), so that `plant.model = "PATH"` loads it; provenance in [calibration]."""
    s = res.settings
    p = load_params(s.model, {**s.overrides, **res.fitted})
    v = dict(p.values)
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
    lines += ["", f"description = {_toml(f'{s.model} fitted to {res.table.name} ({res.table.catenary})')}",
              'status = "calibrated"']
    n = p.n_bodies
    if n == 2:
        keys = ["m1", "k1", "c1", "m2", "k2", "c2"]
        lines += [f"{k} = {_toml(v[k])}" for k in keys]
    else:
        for letter in "mkc":
            lines.append(f"{letter} = {_toml([v[f'{letter}{i}'] for i in range(1, n + 1)])}   # head first")
    extra = [k for k in ("j1", "b", "l", "ks", "ds", "contact_stiffness") if k in v]
    lines += [f"{k} = {_toml(v[k])}" for k in extra]
    if p.preload_choices and "preload" not in s.overrides:
        lines.append(f"preload = {_toml(list(p.preload_choices))}   # N, chosen per catenary as in {s.model!r}")
    elif p.preload is not None:
        lines.append(f"preload = {_toml(p.preload)}")
    lines.append(f"aero = {_toml(p.aero_formula if p.aero_kind == 'polynomial' else p.aero_kind)}")
    lines.append(f"aero_body = {_toml(p.aero_body)}")
    if p.air_spring_range is not None:
        lines.append(f"air_spring_range = {_toml(list(p.air_spring_range))}")
    lines += ["", "[calibration]   # provenance (ignored by the loader)",
              f"table = {_toml(res.table.source)}", f"base_model = {_toml(s.model)}",
              f"fitted = {_toml(list(res.fitted))}",
              f"bounds = {_toml({q.name: [q.lo, q.hi] for q in s.params})}",
              f"start = {_toml(res.start)}",
              f"cost = {_toml(res.cost)}", f"cost_start = {_toml(res.cost_start)}",
              f"evaluations = {res.evaluations}",
              f"spans = {s.spans}", f"skip_spans = {s.skip_spans}", f"dt = {_toml(s.dt)}",
              f"substeps = {s.substeps}", f"extremes = {_toml('stat' if res.stat_extremes else 'raw')}",
              f"weights = {_toml(s.weights)}", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")


def _f(x, nd=2) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def write_report(res: FitResult, path: Path, param_path: Path, cmd: str) -> None:
    t, s = res.table, res.settings
    kmax, kmin = ("stat_max", "stat_min") if res.stat_extremes else ("max", "min")
    errs = [st["std"] - sd for st, (_, _, sd, _, _) in zip(res.stats, t.rows())]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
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
           f"{rms:.2f} N, largest mean error {100 * mean_err:.2f} %.", "",
           "## Parameters", "", "| name | start | fitted | lower | upper | note |", "|---|---:|---:|---:|---:|---|"]
    for p in s.params:
        note = "at a bound" if p.name in res.at_bounds else ""
        out.append(f"| {p.name} | {p.start:.6g} | **{res.fitted[p.name]:.6g}** | {p.lo:g} | {p.hi:g} | {note} |")
    out += ["", "## Table vs fitted, per speed", "",
            f"Statistics of the 20 Hz filtered contact force over the evaluation window; max/min columns "
            f"of ours are `{kmax}`/`{kmin}`; 'start' is the starting set.", "",
            "| speed km/h | mean table | mean fit | std table | std start | std fit | max table | max fit "
            "| min table | min fit | loss % | stop % |", "|" + "---:|" * 12]
    for st, s0, (v, m, sd, mx, mn) in zip(res.stats, res.stats_start, t.rows()):
        out.append(f"| {v:g} | {m:.2f} | {st['mean']:.2f} | {sd:.2f} | {s0['std']:.2f} | **{st['std']:.2f}** | "
                   f"{mx:.2f} | {st[kmax]:.2f} | {mn:.2f} | {st[kmin]:.2f} | {st['loss_pct']:.2f} | "
                   f"{st['stop_pct']:.1f} |")
    out += ["", "## Search", "", "| local search | start cost | end cost | fun calls | Jacobians | sets | status |",
            "|---|---:|---:|---:|---:|---:|---|"]
    for i, info in enumerate(res.local, 1):
        out.append(f"| {i} | {_f(info['cost_start'], 4)} | {_f(info['cost_end'], 4)} | {info['nfev']} | "
                   f"{info['njev']} | {info['evaluations']} | {info['message']} |")
    notes = []
    if res.at_bounds:
        notes.append(f"{', '.join(res.at_bounds)} ended at a bound: the table pulls beyond the physical range "
                     "allowed; widen it only with a reason.")
    if any(st["stop_pct"] > 0 for st in res.stats):
        notes.append("the head-stroke stop engages in the window at some speed (column stop %): part of the "
                     "fitted force variation comes from the stop, not from the suspension alone.")
    if any(st["loss_pct"] > 0 for st in res.stats):
        notes.append("the fitted set loses contact at some speed (column loss %).")
    if notes:
        out += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(out) + "\n", encoding="utf-8")


def main(args) -> int:
    say = (lambda msg: None) if args.quiet else (lambda msg: print(f"calibrate: {msg}", file=sys.stderr,
                                                                   flush=True))
    try:
        table = load_table(args.table)
        settings = settings_from(args, table)
    except TableError as exc:
        print(f"plant-server calibrate: bad TABLE {exc.source}:", file=sys.stderr)
        for p in exc.problems:
            print(f"  {p}", file=sys.stderr)
        return EXIT_USAGE
    except UsageError as exc:
        print(f"plant-server calibrate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    say(f"{table.name}: {table.catenary}, {table.direction} knee, {table.preload:g} N; fitting "
        + ", ".join(f"{p.name} in [{p.lo:g}, {p.hi:g}]" for p in settings.params)
        + f"; at most {settings.max_evals} sets on {settings.workers} process(es)")
    try:
        res = fit(table, settings, progress=say)
    except (ValueError, ArithmeticError) as exc:
        print(f"plant-server calibrate: a simulation failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    report = args.report or args.out.with_suffix(".md")
    cmd = command_line(args.table, args.out, settings, args.report)
    write_param_file(res, args.out, cmd)
    write_report(res, report, args.out, cmd)
    if not args.quiet:
        print(f"fitted {', '.join(f'{k} = {v:.6g}' for k, v in res.fitted.items())}")
        print(f"cost {res.cost_start:.4g} -> {res.cost:.4g} in {res.evaluations} parameter sets, {res.wall_s:.1f} s")
        print(f"wrote {args.out} and {report}")
    return EXIT_OK
