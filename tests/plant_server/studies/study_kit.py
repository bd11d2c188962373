"""The CI-sized study (scenarios/study/ci-study.toml) run once for the tests of
tests/plant_server/: the study tests read its table and files (tests/plant_server/studies/),
the Dask tests compare their tables with it (tests/plant_server/cluster/). The fixture that
runs it is `ci_study_run` (tests/plant_server/conftest.py, package scope: tests/workers.py puts
its users on one xdist worker)."""
from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
CI_STUDY = ROOT / "scenarios" / "study" / "ci-study.toml"

BROKEN = """
[run]
duration = 1.0
[plant]
model = "thesis-2mass"
catenary = "SYT 15/15"
speed = 250.0
[controller]
name = "no-such-controller"
"""

INVALID = """
[run]
duration = 1.0
[plant]
model = "thesis-2mass"
speed = 250.0
bogus_key = 1.0
"""

# the cases the CI run adds to ci-study.toml's (a broken and an invalid one: reported, not fatal)
EXTRA_CASES = ("broken", "invalid")


def run_study(files, tmp, *extra) -> subprocess.CompletedProcess:
    out, runs = tmp / "out", tmp / "runs"
    return subprocess.run([sys.executable, "-m", "plant_server", "study", *map(str, files), "--out", str(out),
                           "--runs", str(runs), "--jobs", "2", *extra],
                          capture_output=True, text=True, timeout=900, cwd=tmp, env=dict(os.environ))


def ci_study(tmp: Path) -> dict:
    """ci-study.toml plus a broken and an invalid case, two at a time, its table written into a
    document between markers: the process, the rows by scenario, the table's header, folders."""
    (tmp / "broken.toml").write_text(BROKEN)
    (tmp / "invalid.toml").write_text(INVALID)
    doc = tmp / "doc.md"
    doc.write_text("# My study\n\nprose before\n\n<!-- study:begin -->\nold\n<!-- study:end -->\n\nprose after\n")
    out, runs = tmp / "out", tmp / "runs"
    t0 = time.monotonic()
    proc = run_study([CI_STUDY, tmp / "broken.toml", tmp / "invalid.toml"], tmp, "--doc", str(doc))
    wall = time.monotonic() - t0
    rows = list(csv.DictReader((out / "table.csv").open())) if (out / "table.csv").exists() else []
    header = (out / "table.csv").open().readline() if rows else ""
    return {"proc": proc, "rows": {r["scenario"]: r for r in rows}, "header": header,
            "out": out, "runs": runs, "doc": doc, "wall": wall}


def table(out: Path) -> list[dict]:
    """table.csv without the wall times (the one column that depends on the machine's load)."""
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader((out / "table.csv").open())]


def ci_table(run: dict) -> list[dict]:
    """The CI run's table as `plant-server study ci-study.toml` alone writes it (without the two
    added cases), for a comparison with another executor's."""
    return [r for r in table(run["out"]) if r["scenario"] not in EXTRA_CASES]
