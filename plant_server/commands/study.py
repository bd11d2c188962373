"""plant-server study FILE... : run a set of scenarios on all cores, write ONE comparison table.

Every case is a normal run (`plant-server run` semantics: the plant here, the controller
as a separate process over TCP, a thread with --transport memory, or called in the plant's
thread with --transport inline: the fastest), run in a pool of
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
    sweep = { r = [0.01, 0.1, 1.0] }   # optional: one case per value of a controller parameter
                                       # (several keys are zipped: equal lengths); a trade-off
                                       # front per (model, actuator, controller): OUT/front_*.png
    # several pantographs ([[plant.pantographs]]): instead of controller, a controller per
    # pantograph, each table a case (parameters from [study.params.NAME]):
    # controllers = [{ lead = "passive", trail = "lqr-actuator" }, { lead = "lqr-actuator", trail = "passive" }]

Case names are controller_model_actuator_<speed> (plus the catenary when the study has
several). --set KEY=VALUE applies to every case last. --only GLOB keeps the cases whose
name matches (references are kept too). --reuse takes a case whose results folder holds a
complete run of the very same scenario (same hash) from there instead of rerunning it.

Where the cases run: --executor local (a pool of --jobs processes here, the default),
dask://HOST:PORT (a Dask cluster: every case a task; its plant and controller run on the
worker's own loopback) or dask-local:N (N Dask worker processes here). A run on a Dask
worker is written into a scratch folder there and shipped back into RUNS/<case>/ (--ship:
summary, trace (default) or all, gzip'd), or written straight into RUNS when RUNS is a
folder every worker sees at the same path (--ship none). docs/cluster.md.

Resuming: RUNS/manifest.jsonl records every case that began and ended (scenario hash,
status, row). After a crash, a killed worker or Ctrl-C, the same command with --reuse runs
only the cases that are not done.

Outputs: OUT/table.md, OUT/table.csv, OUT/study.json, OUT/*.png (contact-force spectra
and control force per (model, speed, actuator class), std reduction against speed);
RUNS/<case>/ the usual results folder of each run (RUNS: --runs, default OUT/runs, so
that two studies with different --out never share a run). --doc FILE puts the table and the
figures between the markers <!-- study:begin --> and <!-- study:end --> of FILE.

Table: std, max, min (contact force, 20 Hz low-pass, evaluation window; N), std unf.
(unfiltered), loss (% of the window without contact), head / frame pp (largest peak-to-peak
per span in the window; mm) and std, u RMS / u peak (of the control force acting on the
pantograph over the window; for the air spring the delivered force deviation; N), u >20 Hz
(% of its variation above the analysis filter), sat (% of the window with the request at or
beyond the actuator's range), flags (HF: the reduction may come from content above the
filter; MEAN: the mean contact force is more than 3 % from the reference run's, a std at
another mean force is not like for like; a console warning says why), std red. = 100 (std_ref - std) / std_ref (and the same
for std unf., head/frame pp and std) against the reference run of
the same model, speed and catenary (positive = the contact force varies less than
passive). The reference has the same actuator when the study ran one; a passive run
does not depend on the actuator (u = 0 is the same pantograph), so any passive run of the
same model, speed and catenary serves otherwise.
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

from plant_server.config.errors import ScenarioError

# The study, one idea a file: cases.py (the file format and its expansion into cases),
# runner.py (running the cases), table.py (the table, the outputs and the doc block);
# this module is the CLI.
from plant_server.cluster.bundle import DEFAULT_LEVEL, LEVELS
from plant_server.cluster.manifest import MANIFEST_FILE
from plant_server.cluster.progress import RunsProgress
from plant_server.cluster.spec import ClusterError, add_executor_arguments, parse_executor, stopped
from plant_server.studies.cases import load_study, slug
from plant_server.studies.runner import run_study
from plant_server.studies.table import BEGIN, END, sort_rows, add_reductions, flag_warnings, markdown_table, write_outputs

__all__ = ["register", "main"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


# --------------------------------------------------------------------------- CLI
EPILOG = """\
examples:
  plant-server study scenarios/study/ci-study.toml --out results/ci-study
  plant-server study scenarios/study/thesis-study.toml --out docs/control-study --doc docs/control-study.md
  plant-server study scenarios/pd.toml scenarios/quickstart.toml --jobs 2
  plant-server study scenarios/study/thesis-study.toml --only 'lqr*_thesis-2mass_*' --list
  plant-server study scenarios/study/thesis-study.toml --reuse ...   # rerun only what is not done
  plant-server study scenarios/study/ci-study.toml --executor dask-local:2
  plant-server study scenarios/study/thesis-study.toml --executor dask://10.0.0.5:8786 --reuse

exit status: 0 every case ran; 1 some case failed (the table says which and why); 2 bad
study file, usage, or a Dask cluster that cannot be used; 130 interrupted (Ctrl-C: what
finished is in RUNS/manifest.jsonl, --reuse goes on from there).
"""


def register(sub) -> None:
    p = sub.add_parser("study", help="run a set of scenarios on all cores, write one comparison table",
                       description=__doc__, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", metavar="FILE", help="study files ([study] …) and/or scenario files")
    p.add_argument("--out", type=Path, metavar="DIR", help="table and figures (default results/study/<name>)")
    p.add_argument("--runs", type=Path, metavar="DIR",
                   help="the runs' results folders (default OUT/runs: a study owns its runs; OUT/runs/.gitignore "
                        "keeps them out of git when OUT is in the repository, as docs/control-study)")
    p.add_argument("--jobs", type=int, metavar="N",
                   help="runs at a time with --executor local (default: the study's jobs, else 2)")
    p.add_argument("--transport", choices=("tcp", "memory", "inline"), help="override transport.kind of every case")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key in every case, e.g. run.distance=260; repeatable")
    p.add_argument("--only", metavar="GLOB", help="run only the cases whose name matches (plus their references)")
    p.add_argument("--doc", type=Path, metavar="FILE", help="also put the table and figures into FILE between "
                   f"{BEGIN} and {END}")
    p.add_argument("--reuse", action="store_true", help="do not rerun a case done before: ok in "
                   f"RUNS/{MANIFEST_FILE} or a complete run of the same scenario in its results folder (rerun "
                   "only what failed or was interrupted)")
    add_executor_arguments(p, "case")
    p.add_argument("--ship", choices=LEVELS, default=DEFAULT_LEVEL,
                   help="Dask: what of each run comes back into RUNS (summary: the summary and logs; trace: "
                        "also trace.csv, what the figures need; all: also the wire recording; none: the workers "
                        f"write into RUNS themselves, a folder they all see). Default {DEFAULT_LEVEL}; the "
                        "table row always comes back")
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
    try:
        executor = parse_executor(args.executor)
    except ValueError as e:
        print(f"plant-server study: {e}", file=sys.stderr)
        return EXIT_USAGE
    if args.retries < 0:
        print("plant-server study: --retries must be >= 0", file=sys.stderr)
        return EXIT_USAGE
    base = Path("results") / "study" / slug(study.name)
    out = args.out or base
    runs = args.runs or out / "runs"  # under the study's own folder: two studies never share runs
    if args.runs is None:
        _ignored_by_git(runs)
    progress = None if args.quiet else RunsProgress(len(study.cases), label="cases")
    if progress:
        where = f"{jobs} at a time" if not executor.is_dask else executor.text
        progress.say(f"plant-server study: {len(study.cases)} cases, {where}; runs in {runs}/")
    t0 = time.perf_counter()
    try:
        rows = run_study(study, runs_dir=runs, jobs=jobs, transport=args.transport, pin=not args.no_pin,
                         reuse=args.reuse, executor=executor, retries=args.retries, ship=args.ship, progress=progress)
    except (KeyboardInterrupt, ClusterError) as e:
        if progress:
            progress.close()
        return stopped("study", e, runs / MANIFEST_FILE, "runs only the others")
    if progress:
        progress.close()
        progress.say(f"plant-server study: {progress.summary()}")
    add_reductions(rows, study.baseline or "passive")
    rows = sort_rows(rows, [c.controller for c in study.cases if c.added] + [c.controller for c in study.cases])
    command = "plant-server study " + " ".join(_quote(a) for a in getattr(args, "argv", None) or _argv(args))
    paths = write_outputs(study, rows, out, plots=not args.no_plots, command=command, doc=args.doc)
    n_bad = sum(r.get("status") != "ok" for r in rows)
    for line in flag_warnings(rows):
        print(f"plant-server study: {line}", file=sys.stderr)
    if not args.quiet:
        print(markdown_table(rows))
        print(f"\n{len(rows) - n_bad}/{len(rows)} cases ok in {time.perf_counter() - t0:.0f} s; "
              f"table: {paths['table_md']} and {paths['table_csv']}")
    return EXIT_OK if n_bad == 0 else EXIT_FAILED


def _ignored_by_git(runs: Path) -> None:
    """The runs (traces, recordings: hundreds of MB) are not for git, wherever OUT is."""
    runs.mkdir(parents=True, exist_ok=True)
    ignore = runs / ".gitignore"
    if not ignore.exists():
        ignore.write_text("# plant-server study: the runs' results folders, rebuilt by the study\n*\n")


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
    return out  # not --executor, --ship, --reuse: where the cases ran does not change the table


def _quote(a: str) -> str:
    return a if re.fullmatch(r"[A-Za-z0-9_./=:+-]+", a) else "'" + a.replace("'", "'\\''") + "'"
