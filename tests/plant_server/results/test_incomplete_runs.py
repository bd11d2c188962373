"""Issue 23 item 5, the results side: a run that ended early (Ctrl-C, SIGTERM, a controller that
crashed) names its controllers in summary.json (`controllers` agrees with `segments` and with the
trace's controller column), and its plots are made or the console names `plant-server report DIR`."""
import signal
import subprocess

import pytest

from tests.kit import wait_for_rows
from tests.plant_server.run_kit import CI, py, summary

pytestmark = pytest.mark.processes  # real runs: the trace writer is a process of its own


PASSIVE = CI / "passive.toml"


def stopped_run(tmp_path, sig):
    out = tmp_path / "run"
    p = subprocess.Popen(py("plant_server", "run", str(PASSIVE), "--out", str(out), "--quiet", "--no-pin",
                            "--set", "run.duration=120", "--set", "output.flush_every=0.05"),
                         stderr=subprocess.PIPE, text=True)
    wait_for_rows(out / "trace.csv", 1500, timeout=90)
    p.send_signal(sig)
    err = p.communicate(timeout=180)[1]
    assert p.returncode == 128 + sig, err
    assert "Traceback" not in err, err
    return out, summary(out), err


def assert_controllers_named(out, s, name):
    last = s["last_complete_step"]
    assert s["complete"] is False and last is not None and last >= 1500
    assert s["controllers"] == [{"name": name, "from_step": 0, "to_step": last}]
    assert [g["name"] for g in s["segments"]] == [name]
    rows = (out / "trace.csv").read_text().splitlines()[1:]
    assert {r.rsplit(",", 1)[1] for r in rows} == {name} and len(rows) == last + 1


def test_after_ctrl_c_the_summary_names_its_controller_and_the_plots_are_made(tmp_path):
    out, s, err = stopped_run(tmp_path, signal.SIGINT)
    assert_controllers_named(out, s, "passive")
    assert "making the plots" in err and f"{out}/plots/" in err
    assert sorted(s["plots"]) == sorted(f"plots/{p.name}" for p in (out / "plots").iterdir())
    assert all((out / p).stat().st_size > 5_000 for p in s["plots"])


def test_after_sigterm_only_the_statistics_and_the_report_command(tmp_path):
    out, s, err = stopped_run(tmp_path, signal.SIGTERM)
    assert_controllers_named(out, s, "passive")
    assert not (out / "plots").exists() and not s.get("plots")
    assert f"plant-server report {out}" in err
    r = subprocess.run(py("plant_server", "report", str(out)), capture_output=True, text=True, timeout=180)
    assert r.returncode == 0 and len(list((out / "plots").iterdir())) >= 3, r.stderr
    assert summary(out)["controllers"] == s["controllers"]  # the report keeps what the run wrote


def test_a_crashed_controller_is_named_and_its_run_plotted(tmp_path):
    (tmp_path / "boom.py").write_text(
        "class Boom:\n"
        "    def reset(self, welcome):\n        self.n = len(welcome.controls)\n"
        "    def __call__(self, k, y):\n"
        "        if k == 1600:\n            raise RuntimeError('boom')\n"
        "        return [0.0] * self.n\n")
    out = tmp_path / "run"
    r = subprocess.run(py("plant_server", "run", str(PASSIVE), "--out", str(out), "--quiet", "--no-pin",
                          "--set", "controller.name=boom.py:Boom"), capture_output=True, text=True, timeout=180,
                       cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    s = summary(out)
    assert s["last_complete_step"] == 1599
    assert_controllers_named(out, s, "boom.py:Boom")
    assert s["plots"] and f"{out}/plots/" in r.stderr
