"""plant-server calibrate TABLE --out FILE: fit the pantograph parameters the thesis kept
confidential to a published table of contact-force statistics.

Writes FILE, a parameter set usable as `plant.model = "FILE"` in any scenario, and a
report (FILE with .md, or --report) of the fit: table vs fitted per speed, parameters,
bounds, cost, evaluations, wall time. The fitting itself is plant_server/calibration/fit.py, the
outputs plant_server/calibration/report.py.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

from plant_server.calibration.fit import (EXTREMES, WEIGHTS, FitParam, FitSettings, check_settings,
                                          default_fit_params, fit)
from plant_server.calibration.checks import holdout, run_checks, split_speeds
from plant_server.calibration.report_checks import bound_message
from plant_server.calibration.settings import DEFAULT_FIT, THESIS_BOUNDS, catenary_start, is_catenary
from plant_server.calibration.report import command_line, write_param_file, write_report
from plant_server.models.pantograph.params import load_params
from plant_server.calibration.stat_table import TableError, load_table
from plant_server.cluster.evaluations import EvaluationFailed, open_evaluations
from plant_server.cluster.manifest import Manifest
from plant_server.cluster.progress import RunsProgress
from plant_server.cluster.spec import ClusterError, add_executor_arguments, parse_executor, stopped

__all__ = ["register", "main", "settings_from"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_BOUNDS = 0, 1, 2, 3
CONFIG_KEYS = ("model", "fit", "overrides", "weights", "extremes", "spans", "skip_spans", "dt", "substeps",
               "max_evals", "starts", "local_starts", "workers", "seed")
INT_KEYS = ("spans", "skip_spans", "substeps", "max_evals", "starts", "local_starts", "workers", "seed")

_DEFAULTS = ", ".join(f"{k} {THESIS_BOUNDS[k][0]:g}-{THESIS_BOUNDS[k][1]:g}" for k in DEFAULT_FIT)
EPILOG = f"""\
TABLE holds one table shaped like [table_3_2] in plant_server/data/thesis_tables.toml
(catenary, direction, preload; arrays speed, mean, std, max, min); pick one of several
with FILE.toml#NAME. The mean is not fitted (preload + aerodynamic table fix it): it is
checked. The residuals are std (weight 1) and max, min (weight 0.2) per speed, in N.

what is fitted: pantograph parameters of the set (m1, k1, c1, c2, ...) and, with the prefix
catenary., catenary rules: catenary.damping_factor (x the wire impedance 2 sqrt(T rho)),
catenary.presag_design_force [N] (the pre-sag that levels the path under that force), or the
absolute catenary.damping [N s/m], catenary.presag [m] (these two do not transfer to another
catenary). Fitted catenary rules go to the runs' catenary_params and into FILE's [catenary]
table, so plant.model = "FILE" reproduces the fit on the named catenaries.
Default fit for the thesis sets (why each bound, and why c2 stays at 90 N s/m:
plant_server/calibration/settings.py):
  {_DEFAULTS}   (c2 20-150 on a table of the analytic catenary)

the report checks whether the fit means something:
  bounds       a fitted value within 1e-3 of its range from a bound: reported, exit 3
               (the files are still written) unless --allow-bounds
  leave-out    the same fit on every other speed (or --holdout 175,225,275), the other
               speeds predicted; --no-holdout skips it (it costs about half the fit again)
  plausibility max |roll|, head stroke margin to the stops, stop engagement, and the eigenmodes
               of the fitted set against the span-passing band v/L (only the
               pantograph-catenary mode may sit in it: the thesis's first resonance)

examples:
  plant-server calibrate plant_server/data/thesis_tables.toml#table_3_2 --out my-set.toml
  plant-server calibrate table.toml --out fit.toml --fit k1=2000:8000 --fit catenary.damping_factor=0.25:1.7
  plant-server calibrate table.toml --out fit.toml --fit k1=1000:10000:4200 --override m2=12 \\
      --override catenary.presag_design_force=80 --holdout 200,250,300 --max-evals 80
      then:  plant-server run scenarios/thesis/syt15-closed-60N.toml --set plant.model="fit.toml"

the fit set-up can also live in a [calibrate] section (of TABLE's file or --config FILE):
  [calibrate]
  model = "thesis-2mass"
  fit = {{ k1 = [1000, 10000], c2 = [20, 150, 90], catenary = {{ damping_factor = [0.25, 1.7] }} }}
  max_evals = 160                                     # [lo, hi] or [lo, hi, start]
command-line options win over --config, which wins over TABLE's own [calibrate].

where the runs go: --executor local (--workers processes here, the default), dask://HOST:PORT
or dask-local:N (every run of one speed of one parameter set a Dask task; docs/cluster.md).
Every run is recorded in FILE.runs.jsonl (--manifest); after a crash, a killed worker or
Ctrl-C the same command with --reuse takes the runs recorded there and simulates only the
rest (the fit and the leave-out check are deterministic: they walk the same path).
exit status: 0 fitted; 1 a simulation failed; 2 bad TABLE, bad options (every problem listed),
or a Dask cluster that cannot be used; 3 fitted, but a parameter ended on a bound (see the
report; --allow-bounds: 0); 130 interrupted (--reuse goes on).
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
                   help="a parameter to fit with its bounds (repeatable; default below)")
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
                             ("workers", int, "processes (default 2, fewer on a 1-core machine)"), ("seed", int, "Sobol seed")):
        p.add_argument(f"--{name}", type=kind, help=what)
    p.add_argument("--holdout", metavar="V1,V2,...", type=_speeds,
                   help="speeds [km/h] the leave-speeds-out check fits on; the others are predicted "
                        "(default every other speed from the first)")
    p.add_argument("--no-holdout", action="store_true", help="skip the leave-speeds-out check")
    p.add_argument("--allow-bounds", action="store_true",
                   help="exit 0 even when a fitted parameter ends on a bound (the report says so anyway)")
    add_executor_arguments(p, "run")
    p.add_argument("--manifest", type=Path, metavar="JSONL", help="the record of every run (default: FILE with "
                   ".runs.jsonl)")
    p.add_argument("--reuse", action="store_true", help="take the runs the manifest has instead of running them "
                   "again (resume an interrupted fit)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=main)


class UsageError(ValueError):
    pass


def _speeds(text: str) -> tuple[float, ...]:
    try:
        out = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected speeds in km/h separated by commas, got {text!r}") from None
    if not out:
        raise argparse.ArgumentTypeError("expected at least one speed")
    return out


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


def _flat(section: dict) -> dict:
    """A [calibrate] fit/overrides table with catenary rules as a sub-table (catenary = {...}
    or dotted keys catenary.damping_factor = ...) -> flat names with the catenary. prefix."""
    out = {}
    for k, v in section.items():
        if k == "catenary" and isinstance(v, dict):
            out.update({f"catenary.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def _start(name: str, base: dict, table, model: str, overrides: dict) -> float:
    if is_catenary(name):
        try:
            return catenary_start(table, model, name, overrides)
        except ValueError as exc:
            raise UsageError(f"--fit {name}: {exc}") from None
    return base[name]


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
    overrides = {k: _number(v, f"calibrate.overrides.{k}") for k, v in _flat(cfg.get("overrides", {})).items()}
    overrides.update({k: _number(v, f"--override {k}") for k, v in _pairs(args.override, "--override").items()})
    weights = dict(WEIGHTS)
    weights.update({k: _number(v, f"calibrate.weights.{k}") for k, v in cfg.get("weights", {}).items()})
    weights.update({k: _number(v, f"--weight {k}") for k, v in _pairs(args.weight, "--weight").items()})
    specs = {k: _bounds(k, v, f"calibrate.fit.{k}") for k, v in _flat(cfg.get("fit", {})).items()}
    specs.update({k: _bounds(k, v, f"--fit {k}") for k, v in _pairs(args.fit, "--fit").items()})
    try:
        base = dict(load_params(model, {k: v for k, v in overrides.items() if not is_catenary(k)}).values)
        params = default_fit_params(model, overrides, table) if not specs else ()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if specs:
        for key in ("preload", "static_uplift"):
            if key in specs:
                raise UsageError(f"--fit {key}: the preload is the table's ({table.preload:g} N), not a fit parameter")
        unknown = [k for k in [*specs, *overrides] if k not in base and not is_catenary(k)]
        if unknown:
            raise UsageError(f"--fit/--override {unknown[0]}: not a parameter of {model!r}; its parameters: "
                             f"{', '.join(sorted(base))}, or a catenary rule catenary.NAME")
        params = tuple(replace(p, start=min(max(_start(p.name, base, table, model, overrides), p.lo), p.hi))
                       if math.isnan(p.start) else p for p in specs.values())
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


def main(args) -> int:
    try:
        table = load_table(args.table)
        settings = settings_from(args, table)
        executor = parse_executor(args.executor)
        if args.retries < 0:
            raise UsageError("--retries must be >= 0")
    except TableError as exc:
        print(f"plant-server calibrate: bad TABLE {exc.source}:", file=sys.stderr)
        for p in exc.problems:
            print(f"  {p}", file=sys.stderr)
        return EXIT_USAGE
    except UsageError as exc:
        print(f"plant-server calibrate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # the --executor value
        print(f"plant-server calibrate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    bar = None if args.quiet else RunsProgress(settings.max_evals * len(table.speed), label="runs (at most)")
    say = (lambda msg: None) if args.quiet else (lambda msg: bar.say(f"calibrate: {msg}"))
    where = f"{settings.workers} process(es)" if not executor.is_dask else executor.text
    say(f"{table.name}: {table.catenary}, {table.direction} knee, {table.preload:g} N; fitting "
        + ", ".join(f"{p.name} in [{p.lo:g}, {p.hi:g}]" for p in settings.params)
        + f"; at most {settings.max_evals} sets on {where}")
    if args.holdout is not None and args.no_holdout:
        print("plant-server calibrate: --holdout and --no-holdout: give one", file=sys.stderr)
        return EXIT_USAGE
    try:
        if not args.no_holdout:
            split_speeds(table, args.holdout)
    except ValueError as exc:
        print(f"plant-server calibrate: --{exc}", file=sys.stderr)
        return EXIT_USAGE
    manifest = Manifest(args.manifest or args.out.with_suffix(".runs.jsonl"))
    try:
        with open_evaluations(executor, workers=settings.workers, retries=args.retries, manifest=manifest,
                              reuse=args.reuse, progress=bar) as pool:
            res = fit(table, settings, progress=say, pool=pool)
            held = None if args.no_holdout else holdout(table, settings, args.holdout, progress=say, pool=pool)
            if held is not None:
                held["full_fitted"] = res.fitted
            checks = run_checks(table, settings, res.fitted, res.stats)
            if bar:
                bar.close()
                reused = f", {pool.reused} taken from {manifest.path}" if pool.reused else ""
                say(f"{pool.ran} runs on {pool.label}{reused} ({bar.rate():.1f} per minute)")
    except (KeyboardInterrupt, ClusterError) as exc:
        return stopped("calibrate", exc, manifest.path, "simulates only the others")
    except (ValueError, ArithmeticError, RuntimeError, EvaluationFailed) as exc:
        print(f"plant-server calibrate: a simulation failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    report = args.report or args.out.with_suffix(".md")
    cmd = command_line(args.table, args.out, settings, args.report,
                       holdout=False if args.no_holdout else args.holdout, allow_bounds=args.allow_bounds)
    write_param_file(res, args.out, cmd, holdout=held)
    write_report(res, report, args.out, cmd, checks=checks, holdout=held)
    if not args.quiet:
        print(f"fitted {', '.join(f'{k} = {v:.6g}' for k, v in res.fitted.items())}")
        print(f"cost {res.cost_start:.4g} -> {res.cost:.4g} in {res.evaluations} parameter sets, {res.wall_s:.1f} s")
        if held is not None:
            worst = max(held["errors"], key=lambda e: abs(e["rel"]))
            print(f"leave-out: held-out std error up to {100 * worst['rel']:+.1f} % ({worst['speed']:g} km/h)")
        if not checks["modes_ok"]:
            print("plausibility: a pantograph mode other than the pantograph-catenary one is in the "
                  "span-passing band (see the report)")
        print(f"wrote {args.out} and {report}")
    if res.at_bounds:
        print(f"plant-server calibrate: on a bound: {bound_message(res)}", file=sys.stderr)
        if not args.allow_bounds:
            return EXIT_BOUNDS
    return EXIT_OK
