"""Trade-off fronts of a study (plant-server study): a controller's main weight or gain swept
([[study.case]] sweep = {r = [...]}, cases.py), each point's std reduction and head
peak-to-peak reduction against its control effort (u RMS), a line per (controller, speed),
and the default run of the same controller and speed marked on it.

The rule that picks a point on a front (FRONT_RULE, applied by :func:`front_choice`):
among the points inside the actuator's range (u peak <= PEAK_SHARE of the larger limit, the
request at a limit in at most SAT_MAX_PCT % of the window) with at most HF_MAX_PCT % of the
control force's variation above the analysis filter, the knee: walking from the least effort
up, the last point before the std reduction gained per doubling of u RMS drops below
KNEE_GAIN_PER_DOUBLING percentage points (more effort buys less than that). A controller's
default is the median of its picks at the study's speeds (docs/control-study.md).

Built like results/plots.py: matplotlib Figure + Agg canvas, no pyplot, nothing shown.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

from plant_server.results.plots import figure, save_png
from plant_server.studies.cases import slug

__all__ = ["front_points", "front_choice", "front_best", "plot_fronts", "fronts_table", "FRONT_RULE",
           "PEAK_SHARE", "HF_MAX_PCT", "SAT_MAX_PCT", "KNEE_GAIN_PER_DOUBLING"]

PEAK_SHARE = 0.7        # of the actuator's limit (the range the designs keep their prediction in)
HF_MAX_PCT = 20.0       # % of the control force's variation above the analysis filter
SAT_MAX_PCT = 2.0       # % of the window with the request at a limit
KNEE_GAIN_PER_DOUBLING = 1.0  # percentage points of std reduction per doubling of u RMS
FRONT_RULE = (f"inside the actuator's range (u peak <= {PEAK_SHARE:g} x its larger limit, at a limit in <= "
              f"{SAT_MAX_PCT:g} % of the window) and with <= {HF_MAX_PCT:g} % of "
              "the control force's variation above 20 Hz, the knee of the front: from the least effort up, the "
              f"last point before a doubling of u RMS buys less than {KNEE_GAIN_PER_DOUBLING:g} point of std reduction")
FLOOR_PCT = -40.0  # the fronts' y axis stops here: what lies below is no trade-off
IDEAL_LIMIT = 2000.0  # N, the ideal actuators' limit (plants/base.py CONTROL_LIMIT)
AIR_SPRING_PUSH = 100.0  # N, the air spring's larger side at 60 N preload (-10 ... +100 N)


def _limit(actuator: str) -> float:
    return AIR_SPRING_PUSH if actuator == "air-spring" else IDEAL_LIMIT


def front_points(rows: Sequence[Mapping]) -> dict[tuple, list[Mapping]]:
    """{(model, catenary, actuator, controller, swept, speed): [sweep rows by u RMS]} of the ok
    sweep rows; `swept` names the parameters swept ("ki, kp"): two sweeps of one controller are
    two fronts."""
    out: dict[tuple, list[Mapping]] = {}
    for r in rows:
        if r.get("sweep") and r.get("status") == "ok" and r.get("std_reduction_pct") is not None \
                and r.get("control_rms") is not None:
            swept = ", ".join(sorted(r["sweep"]))
            out.setdefault((r["model"], r["catenary"], r["actuator"], r["controller"], swept, r["speed"]),
                           []).append(r)
    for pts in out.values():
        pts.sort(key=lambda r: r["control_rms"])
    return out


def _admissible(r: Mapping, limit: float) -> bool:
    peak, hf, sat = r.get("control_peak"), r.get("control_hf_pct"), r.get("saturated_pct")
    return (peak is None or peak <= PEAK_SHARE * limit) and (hf is None or hf <= HF_MAX_PCT) \
        and (sat is None or sat <= SAT_MAX_PCT)


def front_best(points: Sequence[Mapping], limit: float) -> Mapping | None:
    """The point of largest std reduction among the admissible ones (inside the range, little
    force above the filter): the most a controller reaches on this front within the actuator."""
    ok = [r for r in points if _admissible(r, limit)]
    return max(ok, key=lambda r: r["std_reduction_pct"]) if ok else None


def front_choice(points: Sequence[Mapping], limit: float) -> Mapping | None:
    """The point FRONT_RULE picks on one front (rows sorted by u RMS), None if none is admissible."""
    ok = [r for r in points if _admissible(r, limit) and r["control_rms"] > 0]
    if not ok:
        return None
    best = ok[0]
    for a, b in zip(ok, ok[1:]):
        doublings = math.log2(b["control_rms"] / a["control_rms"]) if b["control_rms"] > a["control_rms"] else 0.0
        gain = b["std_reduction_pct"] - a["std_reduction_pct"]
        if doublings <= 0.0 or gain / doublings < KNEE_GAIN_PER_DOUBLING:
            break
        best = b
    return best


def _defaults(rows: Sequence[Mapping]) -> dict[tuple, Mapping]:
    return {(r["model"], r["catenary"], r["actuator"], r["controller"], r["speed"]): r for r in rows
            if not r.get("sweep") and not r.get("variant") and r.get("status") == "ok"
            and r.get("control_rms") is not None and r.get("std_reduction_pct") is not None}


def fronts_table(rows: Sequence[Mapping]) -> str:
    """Markdown: per front, the swept values, the point the rule picks and the default run."""
    fronts, defaults = front_points(rows), _defaults(rows)
    if not fronts:
        return ""
    lines = ["| model | actuator | controller | speed [km/h] | swept | rule's pick | its std red. [%] | "
             "its head pp red. [%] | its u RMS [N] | best inside the range | its std red. [%] | "
             "default's std red. [%] | default's head pp red. [%] | default's u RMS [N] |",
             "|---|---|---|---:|---|---|---:|---:|---:|---|---:|---:|---:|---:|"]
    f = (lambda v, spec: "" if v is None else format(v, spec))  # noqa: E731
    for key, pts in sorted(fronts.items(), key=lambda kv: tuple(map(str, kv[0]))):
        model, cat, act, ctl, swept, speed = key
        pick, best = front_choice(pts, _limit(act)), front_best(pts, _limit(act))
        d = defaults.get((model, cat, act, ctl, speed), {})
        lines.append(f"| {model} | {act} | {ctl} | {speed:g} | {swept} {len(pts)} pts | "
                     f"{pick['sweep_text'] if pick else 'none admissible'} | "
                     f"{f(pick and pick['std_reduction_pct'], '+.1f')} | "
                     f"{f(pick and pick.get('head_pp_reduction_pct'), '+.1f')} | {f(pick and pick['control_rms'], '.1f')} | "
                     f"{best['sweep_text'] if best else 'none admissible'} | "
                     f"{f(best and best['std_reduction_pct'], '+.1f')} | "
                     f"{f(d.get('std_reduction_pct'), '+.1f')} | {f(d.get('head_pp_reduction_pct'), '+.1f')} | "
                     f"{f(d.get('control_rms'), '.1f')} |")
    return "\n".join(lines)


def plot_fronts(rows: Sequence[Mapping], out: Path) -> list[tuple[str, str]]:
    """A figure per (model, catenary, actuator, controller) with a sweep: std reduction and head
    pp reduction against u RMS, a line per speed; the default run and the rule's pick marked."""
    fronts, defaults = front_points(rows), _defaults(rows)
    groups: dict[tuple, list[tuple]] = {}
    for key in fronts:
        groups.setdefault(key[:5], []).append(key)
    several = {g[:4] for g in groups if sum(1 for h in groups if h[:4] == g[:4]) > 1}
    figures = []
    for (model, cat, act, ctl, swept), keys in sorted(groups.items()):
        fig, axes = figure(1, 2, height=4.8)
        for ax, col, what in ((axes[0, 0], "std_reduction_pct", "contact-force std reduction [%]"),
                              (axes[0, 1], "head_pp_reduction_pct", "head peak-to-peak reduction [%]")):
            shown = [p[col] for k in keys for p in fronts[k] if p.get(col) is not None]
            lo = max(min(shown + [0.0]), FLOOR_PCT) - 5.0  # an unstable point far below is drawn at the edge
            hi = max(shown + [0.0]) + 5.0
            for i, key in enumerate(sorted(keys, key=lambda k: float(k[5]))):
                pts, color = fronts[key], f"C{i}"
                xy = [(p["control_rms"], p[col]) for p in pts if p.get(col) is not None]
                ax.plot([x for x, _ in xy], [max(y, lo) for _, y in xy], "o-", color=color, ms=4,
                        label=f"{key[5]:g} km/h ({swept} swept)")
                off = [(x, y) for x, y in xy if y < lo]
                if off:
                    ax.plot([x for x, _ in off], [lo] * len(off), "v", color=color, ms=9)
                d = defaults.get((model, cat, act, ctl, key[5]))
                if d is not None and d.get(col) is not None:
                    ax.plot([d["control_rms"]], [max(d[col], lo)], "*", color=color, ms=14, mec="k")
                pick = front_choice(pts, _limit(act))
                if pick is not None and pick.get(col) is not None:
                    ax.plot([pick["control_rms"]], [max(pick[col], lo)], "s", mfc="none", mec=color, ms=12, mew=1.6)
            ax.plot([], [], "*", color="0.5", mec="k", ms=12, label="the default run")
            ax.plot([], [], "s", mfc="none", mec="0.3", ms=10, label="the rule's pick")
            if any(p.get(col) is not None and p[col] < lo for k in keys for p in fronts[k]):
                ax.plot([], [], "v", color="0.3", label=f"below {lo:.0f} % (unstable or lost the wire)")
            ax.set_ylim(lo, hi)
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_xscale("log")
            ax.set_xlabel("control effort: u RMS over the evaluation window [N]")
            ax.set_ylabel(what)
            ax.set_title(f"{ctl}, {model}, {act}, {cat}: {what.split(' [')[0]}", fontsize=9)
            ax.legend(fontsize=7)
        tail = f"_{slug(swept)}" if (model, cat, act, ctl) in several else ""
        path = out / f"front_{slug(ctl)}_{slug(model)}_{slug(act)}_{slug(cat)}{tail}.png"
        figures.append((f"Trade-off front of {ctl} ({model}, {act} on {cat}, {swept} swept): reductions against control effort, "
                        "a line per speed; star: the default run, square: the rule's pick", save_png(fig, path)))
    return figures
