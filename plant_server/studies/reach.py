"""Where a study's contact-force variance lies, and how much of each band each controller
took out: the physics behind the fronts (issue 22: why the LQ designs stop short of the
thesis's ~20 %).

    python -m plant_server.studies.reach docs/control-study [--edges 0,3,5,8,12,20] [--only 'lqr*']

reads the study's table.csv and every ok run's trace.csv and summary.json (OUT/runs/<case>/),
low-passes the contact force at the run's analysis filter, and splits its variance over the
evaluation window into frequency bands (periodogram of the mean-removed window: the bands add
up to the variance exactly). Per row: the variance per band [N^2], and for a controller the
share of each of the reference (passive) run's bands it removed. A force at the frame reaches
the contact only below the head's own mode (4.8 Hz on the thesis 2-mass model): the share of
the passive variance above it bounds what a frame controller can do.
"""
from __future__ import annotations

import argparse
import csv
import fnmatch
import json
import sys
from pathlib import Path

import numpy as np

from plant_server.analysis.contact import lowpass
from plant_server.analysis.window import evaluation_window
from plant_server.results.trace import read_trace

__all__ = ["band_variances", "reach_table", "main"]

EDGES = (0.0, 3.0, 5.0, 8.0, 12.0, 20.0)  # Hz: span harmonics 1-3, up to the head's mode, dropper passings


def band_variances(t, force, mask, edges=EDGES, filter_hz: float | None = 20.0) -> list[float]:
    """Variance [N^2] of the filtered force over `mask` in each band (edges[i], edges[i+1]]."""
    f = lowpass(t, np.asarray(force, float), filter_hz)[np.asarray(mask, bool)]
    f = f - f.mean()
    n = f.size
    spec = np.abs(np.fft.rfft(f)) ** 2 / n ** 2
    spec[1:] *= 2.0
    if n % 2 == 0:
        spec[-1] /= 2.0  # the Nyquist bin is not doubled
    freq = np.fft.rfftfreq(n, float(np.median(np.diff(t))))
    return [float(spec[(freq > lo) & (freq <= hi)].sum()) for lo, hi in zip(edges, edges[1:])]


def _run_bands(run: Path, edges) -> list[float]:
    summary = json.loads((run / "summary.json").read_text())
    meta = json.loads((run / "run.json").read_text())
    trace = read_trace(run / "trace.csv", ["t", "x", "contact_force"])
    span = float(meta["plant"]["span"])
    skip = int(summary["window"].get("skip_spans", 2))
    mask, _ = evaluation_window(trace["x"], span, skip)
    return band_variances(trace["t"], trace["contact_force"], mask, edges,
                          summary["contact_force"].get("filter_hz"))


def reach_table(out: Path, edges=EDGES, only: str | None = None) -> str:
    """Markdown: per ok row of OUT/table.csv (and its reference), the variance per band and the
    share of the reference's band removed."""
    rows = {r["scenario"]: r for r in csv.DictReader((out / "table.csv").open())}
    runs = out / "runs"
    cache: dict[str, list[float]] = {}

    def bands(name: str) -> list[float]:
        if name not in cache:
            cache[name] = _run_bands(runs / name, edges)
        return cache[name]

    names = [b for b in (f"{lo:g}-{hi:g} Hz" for lo, hi in zip(edges, edges[1:]))]
    lines = ["| case | controller | speed [km/h] | std red. [%] | " + " | ".join(f"{b} [N²]" for b in names)
             + " | " + " | ".join(f"{b} removed [%]" for b in names) + " |",
             "|---|---|---:|---:|" + "---:|" * (2 * len(names))]
    for name, r in rows.items():
        if r.get("status") != "ok" or (only and not fnmatch.fnmatch(r["controller"], only)
                                       and r["controller"] != "passive"):
            continue
        if not (runs / name / "trace.csv").exists():
            continue
        b = bands(name)
        ref = r.get("reference")
        removed = [""] * len(b)
        if ref and ref != name and ref in rows and (runs / ref / "trace.csv").exists():
            b0 = bands(ref)
            removed = [f"{100.0 * (p - q) / p:+.0f}" if p > 0 else "" for p, q in zip(b0, b)]
        total = sum(b)
        red = r.get("std_reduction_pct")
        red = f"{float(red):+.1f}" if red not in (None, "") else ""
        lines.append(f"| {name} | {r['controller']} | {float(r['speed_kmh']):g} | {red} | "
                     + " | ".join(f"{v:.1f} ({100 * v / total:.0f} %)" for v in b) + " | "
                     + " | ".join(removed) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m plant_server.studies.reach",
                                 description="The contact-force variance per frequency band of a study's runs, "
                                             "and the share of the passive run's bands each controller removed.")
    ap.add_argument("out", type=Path, help="the study's output folder (table.csv, runs/)")
    ap.add_argument("--edges", default=",".join(f"{e:g}" for e in EDGES),
                    help="band edges in Hz, increasing, comma-separated (default %(default)s)")
    ap.add_argument("--only", help="controllers to show (a glob, e.g. 'lqr*'); passive rows always")
    a = ap.parse_args(argv)
    try:
        edges = tuple(float(e) for e in a.edges.split(","))
    except ValueError:
        ap.error(f"--edges: numbers separated by commas, got {a.edges!r}")
    if len(edges) < 2 or any(b <= e for e, b in zip(edges, edges[1:])):
        ap.error(f"--edges must increase, got {a.edges!r}")
    if not (a.out / "table.csv").exists():
        print(f"error: {a.out / 'table.csv'} not found: give the folder `plant-server study --out` wrote",
              file=sys.stderr)
        return 2
    print(reach_table(a.out, edges, a.only))
    return 0


if __name__ == "__main__":
    sys.exit(main())
