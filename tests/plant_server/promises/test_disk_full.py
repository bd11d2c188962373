"""Item 4, disk full: a results file that cannot grow (RLIMIT_FSIZE: EFBIG, as a full disk gives
ENOSPC) is a clear error; what could be written is kept, the trace has no torn last row, and
summary.json says the run is not complete."""
import resource
import subprocess

import pytest

from tests.plant_server.run_kit import CI, py, summary

pytestmark = pytest.mark.processes

LIMIT = 600_000  # bytes: two of the trace's three 1 s chunks fit, the third does not; summary.json does


def _limit():
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


def test_a_file_size_limit_is_a_clear_error_and_leaves_whole_rows(tmp_path):
    out = tmp_path / "full"
    r = subprocess.run(py("plant_server", "run", str(CI / "passive.toml"), "--out", str(out), "--no-plots",
                          "--quiet", "--no-pin"), capture_output=True, text=True, timeout=180, preexec_fn=_limit)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert "File too large" in r.stderr and "trace.csv" in r.stderr, r.stderr
    text = (out / "trace.csv").read_text()
    assert text.endswith("\n") and len(text) <= LIMIT
    rows = text.splitlines()
    width = len(rows[0].split(","))
    assert len(rows) > 100 and all(len(row.split(",")) == width for row in rows)
    steps = [int(row.split(",", 1)[0]) for row in rows[1:]]
    assert steps == list(range(len(steps)))
    s = summary(out)
    assert s["complete"] is False and "trace.csv" in s["error"]
    assert s["last_complete_step"] == steps[-1]
