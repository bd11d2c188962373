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
