"""`plant-server report` streams the trace (issue 24, finding 11): what it holds grows with the
columns' arrays (8 bytes a value), not with the file's text. It needed ~1-2 KB per step before,
so 10^7 steps were killed for memory after the run.

Measured as the slope of the report process's peak memory between two traces of the same shape
(a small and a large one) in one test run, so what the interpreter and numpy take at start does
not count and no figure from another machine is assumed."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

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


def _trace(folder, n: int):
    folder.mkdir()
    with open(folder / "trace.csv", "w") as f:
        f.write(COLUMNS + "\n")
        for k in range(n):
            t = k * 0.001
            fc = 120.0 + 30.0 * math.sin(8.17 * t) + 5.0 * math.sin(106.8 * t)
            f.write(f"{k},{t!r},{22.2 * t!r},22.2,{fc!r},1.0,{0.01 * math.sin(t)!r},0.0,"
                    f"{0.005 * math.sin(t)!r},0.0,120.0,0.0,passive\n")
    return folder


def _peak_kb(folder) -> dict:
    r = subprocess.run([sys.executable, "-c", PEAK, str(folder)], capture_output=True, text=True,
                       cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_report_memory_grows_with_the_arrays_not_the_text(tmp_path):
    small, large = 40_000, 200_000
    a, b = _peak_kb(_trace(tmp_path / "small", small)), _peak_kb(_trace(tmp_path / "large", large))
    assert (a["rows"], b["rows"]) == (small, large)
    per_row = (b["kb"] - a["kb"]) * 1024 / (large - small)
    # The arrays are 96 bytes a row and the analysis makes a few temporaries of one column each;
    # holding the text (as before: ~1 KB a row for this trace, more for wider ones) cannot pass.
    assert per_row < 6 * 8 * VALUES, f"report holds {per_row:.0f} bytes per step"
