"""What `plant-server run`, `serve` and `report` print about a run: its summary line, the
contact force's statistics, the per-controller segments and shadows, where the plots are."""
from __future__ import annotations

import shlex
import sys
from pathlib import Path


def statistics_lines(s: dict) -> list[str]:
    """The contact force's statistics, the uplift at the support (FE plant) and, for the EN 50318
    reference case, each quantity against its range; for a grouped run, those of each pantograph
    under its name."""
    if pantographs := s.get("pantographs"):
        lines = []
        for group, block in pantographs.items():
            own = statistics_lines(block)
            lines += [f"pantograph {group}:"] + [f"  {line}" for line in own] if own else []
        return lines
    cf = s.get("contact_force") or {}
    lines = []
    if cf:
        lines.append("contact force: mean {mean:.1f} N  std {std:.1f} N  max {max:.1f} N  min {min:.1f} N  "
                     "stat_max {stat_max:.1f} N  stat_min {stat_min:.1f} N  loss {loss_pct:.2f} %".format(
                         **{k: (v if v is not None else float('nan'))
                            for k, v in cf.items() if isinstance(v, (int, float, type(None)))}))
    up = (s.get("catenary") or {}).get("uplift_at_support_mm")
    if up is not None:
        lines.append(f"uplift of the contact wire at the support: max {up:.1f} mm "
                     f"(support at x = {s['catenary'].get('support_x_m') or 0.0:g} m)")
    if s.get("en50318"):
        from plant_server.analysis.en50318 import check_lines
        lines += check_lines(s["en50318"])
    return lines


def print_statistics(s: dict) -> None:
    """The statistics, the validity warning (stderr) and the segments of a summary."""
    for line in statistics_lines(s):
        print(line)
    if validity := s.get("validity"):
        print(f"warning: {validity['warning']}", file=sys.stderr)
    print_segments(s)


def print_summary(res, label: str) -> None:
    """A finished run: steps, time, rate, real-time lateness, statistics, periods, files."""
    s = res.summary
    rate = f"{s['steps_per_s']:,.0f} steps/s" if s.get("steps_per_s") else "-"
    wall = f"{s['wall_s']:.2f} s" if s.get("wall_s") is not None else "-"
    print(f"{label}: {s.get('steps')} steps over {s.get('transport')} in {wall} ({rate})")
    if rt := s.get("realtime"):
        lat = rt["lateness_us"]
        print(f"real time x{rt['factor']:g}: steps started late by p50 {num(lat['p50'])} µs, p99 {num(lat['p99'])} µs, "
              f"max {num(lat['max'])} µs; {rt['overruns']} overrun(s)")
    print_statistics(s)
    for p in s.get("periods") or []:  # a speed-profile run: statistics per steady-speed period
        print(f"  steady {p.get('speed_kmh', 0):5.0f} km/h, t {p.get('t_start', 0):6.1f}–{p.get('t_end', 0):6.1f} s: "
              f"mean {p.get('mean') or float('nan'):.1f} N  std {p.get('std') or float('nan'):.1f} N")
    from plant_server.results.format import RESULT_FILES
    files = [f for f in RESULT_FILES if (Path(res.out_dir) / f).exists()] + (["plots/"] if s.get("plots") else [])
    print(f"results: {res.out_dir}/  ({', '.join(files)})")


def num(v, fmt: str = ".1f") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) else "-"


def print_segments(s: dict) -> None:
    """Per controller segment (when the run swapped) and per shadow: their statistics."""
    segments = s.get("segments") or []
    if len(segments) > 1:
        print("per controller (contact force over the part of the evaluation window each covers):")
        for g in segments:
            w, cf = g.get("window") or {}, g.get("contact_force") or {}
            spans = f", {w['spans']:.2f} spans" if isinstance(w.get("spans"), float) else ""
            who = f"{g['group']}: {g['name']}" if g.get("group") else g["name"]  # a grouped run: whose pantograph
            print(f"  {who:<14} steps {g['from_step']}–{g['to_step']} (window: {w.get('n', 0)} steps{spans}): "
                  f"mean {num(cf.get('mean'))} N  std {num(cf.get('std'))} N  max {num(cf.get('max'))} N  "
                  f"min {num(cf.get('min'))} N" + ("  [< 1 span]" if g.get("notes") and w.get("n") else ""))
    for sh in s.get("shadows") or []:
        for c, block in (sh.get("requested_control") or {}).items():
            a, b = block["shadow"], block["active"]
            print(f"  shadow {sh['name']} (not applied) requested {c}: mean {num(a['mean'])} std {num(a['std'])} "
                  f"{block['unit']}; the active controller's: mean {num(b['mean'])} std {num(b['std'])} "
                  f"{block['unit']}; rms difference {num(block['difference_rms'])} {block['unit']}")


def say_plots(res) -> None:
    """An incomplete run: where its plots are, or the command that makes them."""
    if not res.plots_wanted or res.summary.get("last_complete_step") is None:
        return
    if res.summary.get("plots"):
        print(f"plant-server: plots of what ran in {res.out_dir}/plots/", file=sys.stderr)
    else:
        print(f"plant-server: no plots were made; `plant-server report {shlex.quote(str(res.out_dir))}` makes "
              "them (and the statistics again)", file=sys.stderr)
