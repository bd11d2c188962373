"""plant-server validate: regenerate docs/validation.md, our steady-state statistics against
the thesis's Table 3.2 speed by speed, for the representative and a calibrated parameter set,
plus predictions on the cases the fit never saw, the EN 50367 mean-force check and one figure.

Every run is a thesis scenario (scenarios/thesis/*.toml) with --set overrides, stepped
in-process with the passive controller's zero control: the rows, and so the statistics,
that `plant-server run` of the same scenario records. The document is written only here.
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from protocol.errors import ScenarioError

from .fit import simulate_many
from .models.aero import thesis_table
from .models.catenary import catenary_from_name
from .models.params import load_params
from .scenario import load_scenario
from .stat_table import TableError, load_table

__all__ = ["register", "main", "en50367_target", "scenario_case", "build", "ROOT"]

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
DEFAULT_PARAMS = DATA / "thesis-2mass-calibrated.toml"
DEFAULT_OUT = ROOT / "docs" / "validation.md"
TABLE = f"{DATA / 'thesis_tables.toml'}#table_3_2"
SCEN = ROOT / "scenarios" / "thesis"
CASES = {  # thesis table -> scenario (catenary, knee, preload)
    "3.1": "syt7-closed-50N", "3.2": "syt7-open-50N", "3.3": "syt15-closed-60N", "3.4": "syt15-open-60N"}
IMG = "img/validation_std.png"
EXIT_OK, EXIT_USAGE = 0, 2


def en50367_target(v_kmh: float) -> float:
    """EN 50367 target mean contact force (AC) [N], as in data/en50318.toml [en50367] (whose
    numbers are recorded there as a comment): 0.00047 v^2 + 90 up to 200 km/h, 0.00097 v^2 + 70 above."""
    return 0.00047 * v_kmh ** 2 + 90.0 if v_kmh <= 200.0 else 0.00097 * v_kmh ** 2 + 70.0


def register(sub) -> None:
    p = sub.add_parser("validate", help="regenerate docs/validation.md (ours vs the thesis's Table 3.2)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  plant-server validate\n  plant-server validate --params my-fit.toml "
                              "--out /tmp/validation.md\nexit status: 0 written; 2 bad --params or missing files.")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS, metavar="FILE",
                   help="calibrated parameter set (default plant_server/data/thesis-2mass-calibrated.toml)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="MD", help="document (default docs/validation.md)")
    p.add_argument("--workers", type=int, default=2, help="processes (2)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=main)


def rel(path: Path) -> str:
    path = Path(path).resolve()
    try:
        return path.relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def scenario_case(name: str, sets: list[str]) -> dict:
    """steady_stats kwargs for a thesis scenario with --set overrides (its exact n_steps)."""
    sc = load_scenario(SCEN / f"{name}.toml", sets)
    p = sc.plant
    return dict(model=p.model, catenary=p.catenary, catenary_params=p.catenary_params or None,
                direction=p.direction, preload=p.preload, speed_kmh=p.speed, actuator=p.actuator,
                overrides=p.overrides or None, dt=sc.run.dt, substeps=sc.run.substeps, t0=sc.run.t0,
                x0=sc.run.x0, n_steps=sc.n_steps, spans=None, skip_spans=sc.analysis.skip_spans,
                filter_hz=sc.analysis.filter_hz)


def fitted_values(path: Path) -> tuple[dict, dict]:
    """(fitted values, [calibration] table) of a parameter file; without [calibration]: the
    values that differ from thesis-2mass."""
    with open(path, "rb") as fh:
        info = tomllib.load(fh).get("calibration", {})
    values = dict(load_params(str(path)).values)
    names = info.get("fitted") or [k for k, v in load_params("thesis-2mass").values if values.get(k) != v]
    return {k: values[k] for k in names}, info


def build(params_path: Path, workers: int = 2) -> dict:
    """Run every series; returns the data the document is made of."""
    table = load_table(TABLE)
    speeds = list(table.speed)
    fitted, info = fitted_values(params_path)
    model = 'plant.model="' + Path(params_path).resolve().as_posix().replace('"', '\\"') + '"'
    ov = [f"plant.overrides.{k}={v!r}" for k, v in fitted.items()]
    series = {  # key -> (scenario, sets)
        "rep": ("syt7-open-50N", []), "cal": ("syt7-open-50N", [model]),
        "cal3": ("syt7-open-50N", ["plant.model=thesis-3mass", *ov]),
        "rep3": ("syt7-open-50N", ["plant.model=thesis-3mass"]),
        "cal_nosag": ("syt7-open-50N", [model, "plant.catenary_params.presag=0.0"]),
        "rep_nosag": ("syt7-open-50N", ["plant.catenary_params.presag=0.0"]),
    }
    for tab, scen in CASES.items():
        if tab != "3.2":
            series[f"cal_{tab}"] = (scen, [model])
            series[f"rep_{tab}"] = (scen, [])
    cases, keys = [], []
    for key, (scen, sets) in series.items():
        for v in speeds:
            cases.append(scenario_case(scen, [*sets, f"plant.speed={v!r}"]))
            keys.append(key)
    pool = ProcessPoolExecutor(workers) if workers > 1 else None
    try:
        flat = simulate_many(cases, pool)
    finally:
        if pool is not None:
            pool.shutdown()
    res: dict[str, list[dict]] = {k: [] for k in series}
    for k, st in zip(keys, flat):
        res[k].append(st)
    cats = {}
    for name in ("SYT 7.0/9.8", "SYT 15/15"):
        c = catenary_from_name(name)
        d = c.describe()
        cats[name] = {"span": c.span, "k_mean": c.k_mean, "k_min": d["k_min"], "k_max": d["k_max"],
                      "presag": d["presag_max"]}
    return {"table": table, "speeds": speeds, "res": res, "series": series, "fitted": fitted, "info": info,
            "params_path": params_path, "rep": dict(load_params("thesis-2mass").values),
            "cal_values": dict(load_params(str(params_path)).values), "catenaries": cats}


# ---------------------------------------------------------------------- document
def _row(cells) -> str:
    return "| " + " | ".join(cells) + " |"


def _hdr(*names) -> list[str]:
    return [_row(names), "|" + "---:|" * len(names)]


def figure(data: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v, r, t = data["speeds"], data["res"], data["table"]
    fig, ax = plt.subplots(figsize=(7.0, 4.4), dpi=110)
    ax.plot(v, t.std, "ko-", lw=2, label="thesis Table 3.2 (SYT 7.0/9.8, open, 50 N)")
    ax.plot(v, [s["std"] for s in r["rep"]], "s--", color="tab:gray", label="ours, representative set")
    ax.plot(v, [s["std"] for s in r["cal"]], "o-", color="tab:blue", label="ours, calibrated set (fit)")
    ax.plot(v, [s["std"] for s in r["cal3"]], "^:", color="tab:green", label="ours, 3-mass, calibrated values")
    ax.plot(v, [s["std"] for s in r["rep_nosag"]], "x:", color="tab:orange",
            label="ours, representative, no pre-sag")
    ax.plot(v, [s["std"] for s in r["cal_3.3"]], "d-.", color="tab:red",
            label="prediction: calibrated, SYT 15/15 closed 60 N")
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("std of the contact force [N] (20 Hz low-pass)")
    ax.set_title("Contact-force standard deviation vs speed")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def document(data: dict, cmd: str) -> str:
    t, v, r = data["table"], data["speeds"], data["res"]
    fitted, info, rep, cal = data["fitted"], data["info"], data["rep"], data["cal_values"]
    pp = rel(data["params_path"])
    d_std = [s["std"] - sd for s, sd in zip(r["cal"], t.std)]
    rms = (sum(e * e for e in d_std) / len(d_std)) ** 0.5
    stat = t.extremes_are_statistical()
    L = [
        "# Validation against the thesis (Tieri, chapter 3)", "",
        f"Generated by `{cmd}`. Do not edit by hand: change the code, the data or the parameter set "
        "and run the command again.", "",
        "Every number below comes from the thesis scenarios `scenarios/thesis/*.toml` (2-mass 3-dof "
        "pantograph, lumped catenary with k(x), pre-sag and zig-zag from the static FE model, passive) "
        "run in-process with `--set` overrides — the same rows `plant-server run` records — over an "
        "EN 50317 window: 2 spans skipped at each end, 8 spans evaluated, force low-pass filtered at 20 Hz; "
        "dt 1 ms, 1 RK4 substep.", "",
        "## What is an input, what is a fit, what is a prediction", "",
        "- **Mean contact force — an input.** The aerodynamic uplift table "
        "(`plant_server/data/thesis_tables.toml` `[aero_uplift]`) *is* the thesis's mean force minus the "
        "preload: open knee from Table 3.2, closed knee from the withheld Table 3.3. In steady state without "
        "loss of contact the mean force equals preload + uplift, so agreement of the means checks our static "
        "equilibrium and the window, nothing more.",
        "- **Representative set on Table 3.2 — a comparison, not tuned.** `thesis-2mass` has the thesis's "
        "structure with the EN 50318 reference values (the thesis's own numbers are confidential).",
        f"- **Calibrated set on Table 3.2 — a fit.** `{pp}` was fitted (`plant-server calibrate`) to this "
        "very table's std, max and min: agreement here shows that the model *can* reproduce the table, "
        "not that it predicts it.",
        "- **Predictions** (nothing of them was fitted): the calibrated set on the other catenary SYT 15/15 "
        "(closed knee, 60 N: Table 3.3's case; open knee, 60 N: Table 3.4's) and on SYT 7.0/9.8 closed knee "
        "(Table 3.1's case); the 3-mass model (thesis ch. 8) with the calibrated values. Their std/max/min "
        "are not in the public copy of the thesis (Table 3.3 is withheld to test predictions), so they are "
        "listed for a later check; only their means can be compared, and those are inputs again.",
    ]
    if stat:
        dev = max(max(abs(mx - m - 3 * sd), abs(mn - m + 3 * sd)) for _, m, sd, mx, mn in t.rows())
        L.append(f"- **Table 3.2's Max/Min are mean ± 3 std** at every speed (to {dev:.2f} N): "
                 "the thesis reports the statistical extremes, so they carry no information beyond mean and "
                 "std. We compare them with our `stat_max`/`stat_min` (mean ± 3 std); our filtered max/min "
                 "are listed separately.")
    L += ["", "## Table 3.2 — SYT 7.0/9.8, open knee, 50 N preload", "",
          "Thesis vs ours; ours' max/min are mean ± 3 std. Δstd = calibrated − thesis.", ""]
    L += _hdr("speed km/h", "thesis mean", "thesis std", "thesis max", "thesis min", "rep. mean", "rep. std",
              "rep. max", "rep. min", "cal. mean", "cal. std", "cal. max", "cal. min", "Δstd")
    for i, (sp, m, sd, mx, mn) in enumerate(t.rows()):
        a, b = r["rep"][i], r["cal"][i]
        L.append(_row([f"{sp:g}", f"{m:.2f}", f"{sd:.2f}", f"{mx:.2f}", f"{mn:.2f}", f"{a['mean']:.2f}",
                       f"{a['std']:.2f}", f"{a['stat_max']:.2f}", f"{a['stat_min']:.2f}", f"{b['mean']:.2f}",
                       f"**{b['std']:.2f}**", f"{b['stat_max']:.2f}", f"{b['stat_min']:.2f}", f"{d_std[i]:+.2f}"]))
    rep_ratio = [a["std"] / sd for a, sd in zip(r["rep"], t.std)]
    mean_err = max(abs(s["mean"] / m - 1) for k in ("rep", "cal") for s, m in zip(r[k], t.mean))
    L += ["", f"- Means (inputs): within {100 * mean_err:.2f} % for both sets — the static equilibrium holds "
          "(what is left is the frame-to-roof spring, k2 = 50 N/m, at the mean frame height, which pre-sag and "
          "uplift shift by centimetres: about 1 N).",
          f"- Representative set: std {min(rep_ratio):.2f}–{max(rep_ratio):.2f} of the thesis's: the "
          "representative pantograph follows the wire far more gently than the thesis's.",
          f"- Calibrated set (fit): RMS std error {rms:.2f} N, largest {max(abs(e) for e in d_std):.2f} N.",
          "- Our filtered max/min over the window (calibrated): "
          + ", ".join(f"{sp:g}: {s['max']:.1f}/{s['min']:.1f}" for sp, s in zip(v, r["cal"])) + " N.",
          "- Loss of contact: " + ("none in any run." if all(s["loss_pct"] == 0 for k in r for s in r[k])
                                   else "see the per-case tables."), "",
          f"![std vs speed]({IMG})", "", "## The parameter sets", "",
          f"Fitted to Table 3.2 with `{info.get('table', '?')}`; bounds as given to the fit; cost "
          f"{info.get('cost', float('nan')):.4g} (from {info.get('cost_start', float('nan')):.4g} at the "
          f"representative start) in {info.get('evaluations', '?')} parameter sets. The fit report: "
          f"`docs/{Path(pp).stem}.md`.", ""]
    L += _hdr("parameter", "representative", "calibrated", "bounds of the fit")
    bounds = info.get("bounds", {})
    for k in ("m1", "k1", "c1", "m2", "k2", "c2", "j1", "b", "ks", "ds"):
        if k in cal:
            bd = bounds.get(k)
            L.append(_row([k + (" (fitted)" if k in fitted else ""), f"{rep[k]:.6g}", f"**{cal[k]:.6g}**"
                           if k in fitted else f"{cal[k]:.6g}", f"{bd[0]:g} – {bd[1]:g}" if bd else "–"]))
    L += ["", "## Predictions (not fitted)", "",
          "The calibrated set (std, mean ± 3 std) on the thesis's other steady-state cases; 'input mean' is "
          "preload + aerodynamic uplift; the representative set's std for comparison. The thesis's std for "
          "these cases is not in its public copy.", ""]
    for tab in ("3.3", "3.4", "3.1"):
        sc = CASES[tab]
        case = scenario_case(sc, [])
        aero = dict(zip(*thesis_table(case["direction"])))
        L += [f"**Table {tab}'s case** — {case['catenary']}, {case['direction']} knee, {case['preload']:g} N "
              f"(`scenarios/thesis/{sc}.toml`)", ""]
        L += _hdr("speed km/h", "input mean", "cal. mean", "cal. std", "cal. max", "cal. min", "rep. std",
                  "loss %")
        for sp, s, s0 in zip(v, r[f"cal_{tab}"], r[f"rep_{tab}"]):
            L.append(_row([f"{sp:g}", f"{case['preload'] + aero[float(sp)]:.2f}", f"{s['mean']:.2f}",
                           f"**{s['std']:.2f}**", f"{s['stat_max']:.2f}", f"{s['stat_min']:.2f}",
                           f"{s0['std']:.2f}", f"{s['loss_pct']:.2f}"]))
        L.append("")
    mc = r["cal3"][0].get("m_c")
    L += ["## The 3-mass model (thesis ch. 8), SYT 7.0/9.8 open knee 50 N", "",
          f"`thesis-3mass` adds a modal catenary mass (m_c = {mc:.3g} kg with the calibrated values, chosen so "
          "that the lowest eigenfrequency is 0.80 Hz); nothing is fitted. The thesis's 3-mass results are not "
          "in its public copy, so this compares models: how much the modal mass changes the 2-mass answer.", ""]
    L += _hdr("speed km/h", "thesis std (2-mass)", "2-mass cal.", "3-mass cal.", "3-mass rep.", "3-mass cal. mean")
    for i, sp in enumerate(v):
        L.append(_row([f"{sp:g}", f"{t.std[i]:.2f}", f"{r['cal'][i]['std']:.2f}", f"{r['cal3'][i]['std']:.2f}",
                       f"{r['rep3'][i]['std']:.2f}", f"{r['cal3'][i]['mean']:.2f}"]))
    L += ["", "## EN 50367: target mean contact force", "",
          "Target F_m = 0.00047 v² + 90 N up to 200 km/h, 0.00097 v² + 70 N above (AC lines), and σ ≤ 0.3 F_m "
          "(`plant_server/data/en50318.toml` [en50367]). The thesis's Swedish cases run well below the target "
          "mean — a property of the preload + aerodynamics (inputs), not of our model.", ""]
    L += _hdr("speed km/h", "F_m target", "thesis mean", "cal. mean", "mean / F_m", "cal. std", "0.3 F_m",
              "σ ≤ 0.3 F_m", "SYT 15/15 closed mean", "its std")
    for i, sp in enumerate(v):
        fm, s, s3 = en50367_target(sp), r["cal"][i], r["cal_3.3"][i]
        L.append(_row([f"{sp:g}", f"{fm:.1f}", f"{t.mean[i]:.2f}", f"{s['mean']:.2f}", f"{s['mean'] / fm:.2f}",
                       f"{s['std']:.2f}", f"{0.3 * fm:.1f}", "yes" if s["std"] <= 0.3 * fm else "**no**",
                       f"{s3['mean']:.2f}", f"{s3['std']:.2f}"]))
    L += ["", "## What limits the agreement", ""]
    L += _hdr("catenary", "span m", "k mean N/m", "k min", "k max", "(k max − k min) / k mean", "pre-sag m")
    for name, c in data["catenaries"].items():
        L.append(_row([name, f"{c['span']:g}", f"{c['k_mean']:.0f}", f"{c['k_min']:.0f}", f"{c['k_max']:.0f}",
                       f"{(c['k_max'] - c['k_min']) / c['k_mean']:.2f}", f"{c['presag']:.4f}"]))
    sag_rep = [s["std"] for s in r["rep_nosag"]]
    sag_cal = [s["std"] for s in r["cal_nosag"]]
    at = [k for k in fitted if bounds.get(k) and min(abs(fitted[k] - bounds[k][0]), abs(bounds[k][1] - fitted[k]))
          <= 0.05 * (bounds[k][1] - bounds[k][0])]
    L += ["", "The force variation is the pantograph's answer to the wire's uplift F/k(x), which varies along "
          "the span with the FE stiffness and is offset by the pre-sag. Two unknowns of ours set it as much "
          "as the pantograph does:", "",
          "- **Pre-sag.** Ours is representative (0.05 % of the span, plus the FE wire's own sag); the thesis "
          "used the BANVERKET profile, not given numerically. With no pre-sag, std on Table 3.2's case: "
          "representative " + ", ".join(f"{x:.1f}" for x in sag_rep) + " N; calibrated "
          + ", ".join(f"{x:.1f}" for x in sag_cal) + " N (175–300 km/h).",
          "- **Stiffness variation.** SYT 7.0/9.8's k(x) varies by the ratio above along a span; the wire "
          "data are partly recalled/representative (plant_server/data/catenaries.toml).", "",
          "So one table cannot separate the pantograph from the catenary: the calibrated set is *one* "
          "physically possible explanation of Table 3.2, not the thesis's confidential numbers."
          + (f" It reaches the table with {', '.join(at)} at or near the edge of the physical bounds "
             "(see the parameter table): a softer, more damped head than the representative one — with the "
             "representative pre-sag, the reference-like head cannot reach the thesis's std."
             if at else ""), "",
          "## Reproduce", "", "```",
          f"plant-server calibrate {rel(Path(TABLE.partition('#')[0]))}#table_3_2 --out {pp} --report docs/"
          f"{Path(pp).stem}.md", cmd, "```", ""]
    return "\n".join(L)


def main(args) -> int:
    say = (lambda m: None) if args.quiet else (lambda m: print(f"validate: {m}", file=sys.stderr, flush=True))
    if not args.params.is_file():
        print(f"plant-server validate: --params {args.params}: no such file (make one with plant-server "
              "calibrate)", file=sys.stderr)
        return EXIT_USAGE
    missing = [n for n in CASES.values() if not (SCEN / f"{n}.toml").is_file()]
    if missing:
        print(f"plant-server validate: missing scenarios in {SCEN}: {', '.join(missing)}", file=sys.stderr)
        return EXIT_USAGE
    try:
        say(f"running the thesis cases with {rel(args.params)} and the representative set")
        data = build(args.params, workers=max(1, args.workers))
    except (ValueError, ScenarioError, TableError) as exc:
        print(f"plant-server validate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    cmd = "plant-server validate"
    if args.params.resolve() != DEFAULT_PARAMS:
        cmd += f" --params {rel(args.params)}"
    if args.out.resolve() != DEFAULT_OUT:
        cmd += f" --out {rel(args.out)}"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure(data, args.out.parent / IMG)
    args.out.write_text(document(data, cmd), encoding="utf-8")
    say(f"wrote {args.out} and {args.out.parent / IMG}")
    return EXIT_OK
