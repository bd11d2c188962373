"""Seconds to read a trace.csv back (plant_server.results.trace.read_trace): the cost of
`plant-server report` and of every study row, which read whole traces.

    python bench/trace_read.py [--rows 50000] [--columns 10] [--repeat 3]

Numbers, not assertions: tests/plant_server/results/test_trace.py checks the values.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plant_server.results.trace import read_trace  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, default=50_000)
    ap.add_argument("--columns", type=int, default=10, help="including k and t")
    ap.add_argument("--repeat", type=int, default=3, help="reads; the best is reported")
    a = ap.parse_args()
    k = np.arange(a.rows)
    data = np.column_stack([k, k * 1e-3, np.random.default_rng(1).standard_normal((a.rows, a.columns - 2))])
    header = ["k", "t [s]"] + [f"c{i} [N]" for i in range(a.columns - 2)]
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "trace.csv"
        np.savetxt(p, data, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
        size = p.stat().st_size
        best = float("inf")
        for _ in range(a.repeat):
            t = time.perf_counter()
            read_trace(p)
            best = min(best, time.perf_counter() - t)
    print(f"read_trace: {a.rows} rows x {a.columns} columns ({size / 1e6:.1f} MB) in {best:.3f} s "
          f"(best of {a.repeat})")


if __name__ == "__main__":
    main()
