"""The report's sections on whether the fit means something (report.py writes the rest):
parameters on a bound, the leave-speeds-out check, the plausibility checks."""
from __future__ import annotations

import math

from plant_server.calibration.fit import FitResult

__all__ = ["bound_message", "bounds_section", "holdout_section", "plausibility_section", "rel_rms"]


def rel_rms(errors) -> float:
    """RMS of relative errors (fractions)."""
    errors = list(errors)
    return math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else math.nan


def bound_message(res: FitResult) -> str:
    """What is on a bound, and what to do (the command prints it; the report carries it)."""
    if not res.at_bounds:
        return ""
    what = "; ".join(f"{name} = {res.fitted[name]:.6g} on its {side} bound {b:g}" for name, side, b in res.at_bounds)
    return (f"{what}. The table pulls this parameter beyond its physical range, so the fit is not a "
            "physical explanation of the table: check the model and the catenary data first, fix the "
            "parameter at a physical value with --override NAME=VALUE or fit others; widen a bound only "
            "with a physical reason (plant_server/calibration/settings.py says why each is where it is); "
            "--allow-bounds accepts the fit as it is.")


def bounds_section(res: FitResult) -> list[str]:
    if not res.at_bounds:
        return ["## Bounds", "", f"No fitted value within {1e-3:g} of its range from a bound.", ""]
    return ["## Bounds: the fit ends on a bound", "", f"**{bound_message(res)}**", ""]


def holdout_section(h: dict | None) -> list[str]:
    if h is None:
        return ["## Leave speeds out", "", "Not run (--no-holdout).", ""]
    r: FitResult = h["result"]
    errs = h["errors"]
    out = ["## Leave speeds out", "",
           f"The same fit (parameters, bounds, start, search, budget) on the speeds "
           f"{', '.join(f'{v:g}' for v in h['fit_speeds'])} km/h only; its set then predicts the held-out "
           f"speeds {', '.join(f'{v:g}' for v in h['held'])} km/h, which it never saw. A set that only "
           "interpolates the table through its parameters does badly here.", "",
           "| parameter | fitted on all speeds | fitted on the half | note |", "|---|---:|---:|---|"]
    on_bound = {name for name, _, _ in r.at_bounds}
    for name, v in h["full_fitted"].items():
        out.append(f"| {name} | {v:.6g} | {r.fitted[name]:.6g} | {'on a bound' if name in on_bound else ''} |")
    out += ["", "| held-out speed km/h | std table | std predicted | error N | error % |", "|---:|---:|---:|---:|---:|"]
    for e in errs:
        out.append(f"| {e['speed']:g} | {e['std_table']:.2f} | **{e['std_pred']:.2f}** | {e['err']:+.2f} | "
                   f"{100 * e['rel']:+.1f} |")
    fit_rel = [(st["std"] - sd) / sd for st, sd in zip(r.stats, r.table.std)]
    out += ["", f"Held-out: RMS relative error **{100 * rel_rms(e['rel'] for e in errs):.1f} %**, largest "
            f"{100 * max(abs(e['rel']) for e in errs):.1f} %; on its own fitted speeds: RMS "
            f"{100 * rel_rms(fit_rel):.1f} %.", ""]
    return out


def plausibility_section(c: dict, res: FitResult) -> list[str]:
    lo, hi = c["band"]
    out = ["## Plausibility", "",
           f"From the fitted runs (evaluation window, every speed) and the linear model of the fitted set "
           f"on this catenary (mean stiffness {c.get('k_mean', 0):.0f} N/m, catenary damper "
           f"{c['catenary_damping']:.0f} N s/m, pre-sag {1e3 * c['presag_m']:.1f} mm).", "",
           f"- **Roll:** largest |roll| {c['roll_max_deg']:.2f}°.",
           f"- **Head stroke:** free stroke ±{1e3 * c['ds']:.0f} mm per suspension unit; smallest margin "
           f"before a stop {1e3 * c['stroke_margin']:.1f} mm "
           f"({100 * c['stroke_margin'] / c['ds']:.0f} % of the free stroke left); stops engaged "
           f"{c['stop_pct']:.2f} % of the time at most.", "",
           "| speed km/h | max \\|roll\\| ° | largest unit stroke mm | margin mm | stop % | loss % |",
           "|---:|---:|---:|---:|---:|---:|"]
    for v, st in zip(res.table.speed, res.stats):
        out.append(f"| {v:g} | {st['roll_max_deg']:.2f} | {1e3 * st['stroke_max']:.1f} | "
                   f"{1e3 * st['stroke_margin']:.1f} | {st['stop_pct']:.2f} | {st['loss_pct']:.2f} |")
    out += ["", f"**Eigenmodes** of the fitted pantograph on the catenary (linear model: mean stiffness, contact "
            f"closed, no stagger) against the span-passing band v/L = {lo:.2f}–{hi:.2f} Hz "
            f"({res.table.speed[0]:g}–{res.table.speed[-1]:g} km/h, {c['span']:g} m spans):", "",
            "| mode | f_n Hz | damping ratio | in the band | verdict |", "|---|---:|---:|---|---|"]
    for m in c["modes"]:
        out.append(f"| {m['what']} | {m['f_hz']:.2f} | {m['zeta']:.2f}{' (overdamped)' if m['real'] else ''} | "
                   f"{'yes' if m['inside'] else 'no'} | {'ok' if m['ok'] else '**FAILS**'}: {m['why']} |")
    out += ["", ("Every mode passes: only the pantograph-catenary mode may sit in the band (the thesis's own "
                 "first resonance, 3.1.2)." if c["modes_ok"] else
                 "**A pantograph mode other than the pantograph-catenary one sits in the band:** the fit uses it "
                 "as a resonator; treat the set as implausible."), ""]
    return out
