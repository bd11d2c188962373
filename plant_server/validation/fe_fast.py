"""The fast FE plant against the direct integration it replaced (docs/fe-validation.md, "The
fast plant"): the EN 50318 case run both ways in one process, traces compared over the
evaluation window.

    reference: elements of REFERENCE_ELEMENT m (the mesh before #26) and the numpy/LAPACK step
               (models/fe/kernel.py's twin: pbtrs, the Python small system)
    fast:      the default mesh and the compiled step (_fekernel.c, _fesmall.c)

Both are the same Newmark integration of the same catenary; what differs is the mesh and the
rounding. The contact forces are compared after the 20 Hz low-pass the statistics use, on the
window the statistics use (x = 240..360 m), sample by sample (the same time grid).
"""

from __future__ import annotations

import numpy as np

from plant_server.analysis.contact import lowpass
from plant_server.validation.runs import en50318_case

REFERENCE_ELEMENT = 0.25  # m, the mesh of the plant before the fast one
QUANTITIES = ("mean", "std", "stat_max", "stat_min", "max", "min", "uplift_at_support_mm")
WINDOW = (240.0, 360.0)  # m: spans 5 and 6 of 10, the EN 50318 table's window

__all__ = ["compare_case", "fast_rows", "REFERENCE_ELEMENT", "QUANTITIES"]


def compare_case(fast: dict, ref: dict) -> dict:
    """Differences between two en50318_case results (keep_trace=True) on one time grid."""
    tf, tr = fast["trace"], ref["trace"]
    if tf["t"].shape != tr["t"].shape or np.max(np.abs(tf["t"] - tr["t"])) > 1e-12:
        raise ValueError("the two runs are not on one time grid")
    ff, fr = lowpass(tf["t"], tf["force"], 20.0), lowpass(tr["t"], tr["force"], 20.0)
    m = (tr["x"] >= WINDOW[0] - 1e-9) & (tr["x"] <= WINDOW[1] + 1e-9)
    d = ff[m] - fr[m]
    rel = {q: (fast[q] - ref[q]) / abs(ref[q]) for q in QUANTITIES}
    return {"max_abs_N": float(np.max(np.abs(d))), "rms_N": float(np.sqrt(np.mean(d * d))),
            "rms_over_std": float(np.sqrt(np.mean(d * d)) / ref["std"]), "rel": rel,
            "worst_rel": max(abs(v) for v in rel.values()), "samples": int(m.sum())}


def fast_rows(fast_cases: dict) -> list[dict]:
    """One row per speed of fast_cases (speed -> en50318_case(.., keep_trace=True) with the
    defaults): the reference run beside it and their differences."""
    rows = []
    for speed, fast in fast_cases.items():
        ref = en50318_case(speed, {"element_size": REFERENCE_ELEMENT}, keep_trace=True, compiled=False)
        cmp = compare_case(fast, ref)
        rows.append({"speed": speed, "fast": {q: fast[q] for q in QUANTITIES}, "ref": {q: ref[q] for q in QUANTITIES},
                     "fast_us": fast["cpu_s"] / fast["steps"] * 1e6, "ref_us": ref["cpu_s"] / ref["steps"] * 1e6,
                     "fast_dofs": fast["dofs"], "ref_dofs": ref["dofs"], **cmp})
        print(f"  fast vs direct at {speed:g} km/h: rms {cmp['rms_N']:.3f} N, worst quantity "
              f"{100 * cmp['worst_rel']:.2f} %", flush=True)
    return rows


LABELS = {"mean": "mean [N]", "std": "std [N]", "stat_max": "stat_max [N]", "stat_min": "stat_min [N]",
          "max": "actual max [N]", "min": "actual min [N]", "uplift_at_support_mm": "uplift at the support [mm]"}


def render_fast(data: dict) -> str:
    """The section "The fast plant" of docs/fe-validation.md."""
    rows = data.get("fast") or []
    if not rows:
        return ""
    h = data["params"]["element_size"]
    r0 = rows[0]
    lines = ["## The fast plant: method and error against the direct integration", "",
             "The aim: the EN 50318 case at 4x real time or more (at most 250 us per 1 ms step) with every "
             "EN 50318 quantity within 2 % of the plant's values before and inside its range. What does it "
             "(`python bench/fe_plant.py`, [benchmarks.md](benchmarks.md#the-finite-element-plant)):",
             "",
             f"- **The coarsest converged mesh**: elements of {h:g} m instead of {REFERENCE_ELEMENT:g} m "
             f"({r0['fast_dofs']} dofs instead of {r0['ref_dofs']} on the 10 spans). Every pass of the step over the "
             "catenary (the band product, the two substitutions, the update) is linear in the dofs. At 20 Hz the "
             f"contact wire's shortest wave (6.1 m) still spans {6.1 / h:.0f} cubic elements; the Convergence section "
             "shows the statistics do not move.",
             "- **The small system in C** (`models/fe/_fesmall.c`): the pantograph's Newmark load, the contact / "
             "slack-dropper / stop system with its active-set iteration, and the pantograph's update, in one call. "
             "In Python these are some thirty numpy calls on arrays of 2-100 numbers per step, which cost as much as "
             "the catenary's solve. The Python iteration (`step.py` `_solve_small`) stays, as the reference and "
             "for `PANTOCOSIM_PURE_PYTHON=1`; `test_fe_kernel.py` runs both in one process, through slack droppers "
             "and a rolling head's stops, and finds the same active sets at every step.",
             "- **The contact point's weights without numpy**: the element by bisection on a list, the Hermite "
             "weights in floats (they are asked twice per step).",
             "",
             "Tried and left out: summing each substitution row off its dependency chain (only the last "
             "multiply-subtract waiting for the row before): no difference measurable here, the passes at this size "
             "are bound by throughput and memory, not by the chain. A modal or reduced basis was not needed, and "
             "would have had to carry the droppers' slackening and the moving contact as forces.",
             "",
             f"Against the direct integration it replaced (elements of {REFERENCE_ELEMENT:g} m, the numpy/LAPACK "
             "step: pbtrs and the Python small system), the same case run both ways in one process "
             "(`validation/fe_fast.py`); traces: the contact force after the statistics' 20 Hz low-pass, "
             f"sample by sample on the evaluation window x = 240-360 m:",
             "",
             "| quantity | " + " | ".join(f"{r['speed']:g} km/h direct | fast | difference" for r in rows) + " |",
             "|---|" + "---:|---:|---:|" * len(rows)]
    for q in QUANTITIES:
        cells = []
        for r in rows:
            cells += [f"{r['ref'][q]:.2f}", f"{r['fast'][q]:.2f}", f"{100 * r['rel'][q]:+.2f} %"]
        lines.append(f"| {LABELS[q]} | " + " | ".join(cells) + " |")
    for label, key, fmt in (("trace: rms difference [N]", "rms_N", "{:.3f}"),
                            ("trace: largest difference [N]", "max_abs_N", "{:.3f}"),
                            ("trace: rms difference / std", "rms_over_std", "{:.2%}")):
        cells = []
        for r in rows:
            cells += ["", "", fmt.format(r[key])]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    cells = []
    for r in rows:
        cells += [f"{r['ref_us']:.0f}", f"{r['fast_us']:.0f}", f"{r['ref_us'] / r['fast_us']:.1f}x"]
    lines.append("| CPU per step [us] (this loaded machine) | " + " | ".join(cells) + " |")
    worst = max(r["worst_rel"] for r in rows)
    blocks = [c.get("en50318") or {} for c in data["cases"].values()]
    n_in, n_of = sum(b.get("inside", 0) for b in blocks), sum(b.get("of", 0) for b in blocks)
    lines += ["", f"Every quantity within {100 * worst:.2f} % of the direct integration's (the bound: 2 %); the "
              f"EN 50318 table above is the fast plant's, {n_in} of {n_of} inside the ranges. The compiled step against "
              "its numpy twin on the same mesh: to rounding (`python bench/fe_plant.py`: the quantities within "
              "1e-11 relative).", "", ""]
    return "\n".join(lines)
