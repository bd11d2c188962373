"""Seconds for the finite-element static catenary (plant_server.models.fe.static): the
uncached solve, the disk-cache load and the memory-cache hit, per catenary.

    python bench/fe_static.py [--catenary "SYT 15/15"] [--repeat 3]

Numbers, not assertions: tests/plant_server/models/fe/test_fe_static.py checks the values
and that the cache gives them back bit for bit.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plant_server.models.fe import static as fe_static  # noqa: E402


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--catenary", action="append", help="repeatable (default: SYT 15/15 and SYT 7.0/9.8)")
    ap.add_argument("--repeat", type=int, default=3, help="the best is reported")
    a = ap.parse_args()
    names = a.catenary or ["SYT 15/15", "SYT 7.0/9.8"]
    print(f"{'catenary':14s} {'uncached s':>11s} {'disk s':>8s} {'memory s':>9s}  (best of {a.repeat})")
    for name in names:
        cold, disk, warm = [], [], []
        for _ in range(a.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                os.environ["PANTOCOSIM_CACHE"] = tmp
                fe_static.clear_memory_cache()
                cold.append(timed(lambda: fe_static.static_catenary(name)))
                fe_static.clear_memory_cache()
                disk.append(timed(lambda: fe_static.static_catenary(name)))
                warm.append(timed(lambda: fe_static.static_catenary(name)))
        print(f"{name:14s} {min(cold):11.3f} {min(disk):8.3f} {min(warm):9.4f}")


if __name__ == "__main__":
    main()
