"""Memory of `plant-server report` (build_report without plots) per step of a trace: the
peak RSS of a fresh process for a small and a large trace of the quickstart's columns, and
the slope between them (what each step costs, start-up excluded).

    python bench/report_memory.py [--small 50000] [--large 250000]

Numbers, not assertions: tests/plant_server/results/test_report_memory.py bounds the slope.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.plant_server.results.memory_kit import report_peak_kb, write_trace  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--small", type=int, default=50_000)
    ap.add_argument("--large", type=int, default=250_000)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        small = report_peak_kb(write_trace(Path(tmp) / "small", a.small))
        large = report_peak_kb(write_trace(Path(tmp) / "large", a.large))
    per_step = (large["kb"] - small["kb"]) * 1024 / (a.large - a.small)
    print(f"report peak RSS above start-up: {small['kb'] / 1024:.0f} MB for {a.small:,} steps, "
          f"{large['kb'] / 1024:.0f} MB for {a.large:,} steps: {per_step:,.0f} bytes per step "
          f"({per_step * 1e7 / 2**30:.1f} GiB for 10^7 steps)")


if __name__ == "__main__":
    main()
