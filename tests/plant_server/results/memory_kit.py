"""A synthetic trace of the quickstart's columns and the peak memory of `plant-server report`
(build_report without plots) on it, in a fresh process: shared by the memory test and
bench/report_memory.py."""
from __future__ import annotations

import json
import math
import subprocess
import sys

from tests.kit import ROOT

COLUMNS = ("k,t [s],x [m],v [m/s],contact_force [N],in_contact [1],z_head [m],roll [rad],z_frame [m],"
           "control_force [N],uplift_support [N],u_force [N],controller")
VALUES = 12  # numbers per row: 96 bytes held; the controller's name a few more

PEAK = r"""
import json, resource, sys
import plant_server.analysis.summary, plant_server.results.report  # imported before the baseline
from plant_server.results.report import build_report
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
summary = build_report(sys.argv[1], plots=False)
print(json.dumps({"rows": summary["rows"], "kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before}))
"""


def write_trace(folder, n: int):
    folder.mkdir()
    with open(folder / "trace.csv", "w") as f:
        f.write(COLUMNS + "\n")
        for k in range(n):
            t = k * 0.001
            fc = 120.0 + 30.0 * math.sin(8.17 * t) + 5.0 * math.sin(106.8 * t)
            f.write(f"{k},{t!r},{22.2 * t!r},22.2,{fc!r},1.0,{0.01 * math.sin(t)!r},0.0,"
                    f"{0.005 * math.sin(t)!r},0.0,120.0,0.0,passive\n")
    return folder


def report_peak_kb(folder) -> dict:
    r = subprocess.run([sys.executable, "-c", PEAK, str(folder)], capture_output=True, text=True,
                       cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])
