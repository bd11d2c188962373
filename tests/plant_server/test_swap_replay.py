"""Live swap, shadow controllers, wire recording, replay: real processes over TCP."""
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.kit import ROOT, wait_for_rows

pytestmark = pytest.mark.processes

CI = ROOT / "scenarios" / "ci"


def py(*args, **kw):
    return [sys.executable, "-m", *args]


def start_serve(scenario: Path, out: Path, *sets: str):
    p = subprocess.Popen(py("plant_server", "serve", str(scenario), "--endpoint", "tcp://127.0.0.1:0",
                            "--out", str(out), "--no-plots", "--quiet", *sets),
                         stderr=subprocess.PIPE, text=True)
    line = p.stderr.readline()
    assert "listening on" in line, line + p.stderr.read()
    return p, line.split("listening on ")[1].split()[0]


def controller(name: str, endpoint: str, *extra: str):
    return subprocess.Popen(py("controller_client", name, "--endpoint", endpoint, "--quiet", *extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_event(out: Path, needle: str, timeout: float = 60.0) -> None:
    """Sequence the processes on what the plant has seen, not on sleeps."""
    deadline = time.monotonic() + timeout
    path = out / "events.jsonl"
    while time.monotonic() < deadline:
        if path.exists() and needle in path.read_text():
            return
        time.sleep(0.02)
    raise AssertionError(f"no {needle!r} in {path} within {timeout} s")


def summary(d: Path) -> dict:
    return json.loads((d / "summary.json").read_text())


def without_swaps(tmp_path: Path) -> Path:
    """ci/swap.toml minus its [[standby]] and [[swap]]: the same run, swapped by hand."""
    text = (CI / "swap.toml").read_text()
    text = re.sub(r"\[\[standby\]\][^\[]*", "", text)
    text = re.sub(r"\[\[swap\]\][^\[]*", "", text)
    text = text[:text.index("[expect]")]
    path = tmp_path / "swap-by-hand.toml"
    path.write_text(text)
    return path


def test_cli_swap_mid_run_equals_the_scheduled_swap_bit_for_bit(tmp_path):
    serve, ep = start_serve(without_swaps(tmp_path), tmp_path / "live")
    standby = controller("pd", ep, "--standby", "--set", "kp=2000.0", "--set", "kd=100.0")
    wait_for_event(tmp_path / "live", '"name": "pd", "active": false')  # pd admitted, standby
    swap = subprocess.Popen(py("plant_server", "swap", "--endpoint", ep, "--to", "pd", "--at-step", "1500"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_event(tmp_path / "live", '"swap_requested"')
    active = controller("passive", ep)
    out, err = swap.communicate(timeout=60)
    assert swap.returncode == 0, err
    assert "swapped to 'pd' at step 1500" in out
    assert serve.wait(60) == 0, serve.stderr.read()
    assert active.wait(10) == 0 and standby.wait(10) == 0
    live = summary(tmp_path / "live")
    assert live["controllers"] == [{"name": "passive", "from_step": 0, "to_step": 1499},
                                   {"name": "pd", "from_step": 1500, "to_step": 2999}]
    rows = (tmp_path / "live" / "trace.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(3000))  # every step exactly once
    assert rows[1499].endswith(",passive") and rows[1500].endswith(",pd")
    events = [json.loads(x) for x in (tmp_path / "live" / "events.jsonl").read_text().splitlines()]
    swap_ev = [e for e in events if e["event"] == "swap"][0]
    assert swap_ev["requested_step"] == 1500 and swap_ev["effective_step"] == 1500
    assert "admin" in swap_ev["requested_by"]
    # The same swap scheduled in the scenario file: the same trace, bit for bit.
    sched = subprocess.run(py("plant_server", "run", str(CI / "swap.toml"), "--out", str(tmp_path / "sched"),
                              "--no-plots", "--quiet"), capture_output=True, text=True, timeout=120)
    assert sched.returncode == 0, sched.stderr
    assert summary(tmp_path / "sched")["trace_sha256"] == live["trace_sha256"]
    assert summary(tmp_path / "sched")["contact_force"] == live["contact_force"]


def test_takeover_becomes_active_at_the_next_step(tmp_path):
    serve, ep = start_serve(CI / "passive.toml", tmp_path / "take", "--set", "run.duration=30",
                            "--set", "output.flush_every=0.05")
    first = controller("passive", ep)
    wait_for_rows(tmp_path / "take" / "trace.csv", 500, timeout=30)
    taker = controller("pd", ep, "--takeover")
    assert serve.wait(120) == 0, serve.stderr.read()
    first.wait(10), taker.wait(10)
    tl = summary(tmp_path / "take")["controllers"]
    assert [c["name"] for c in tl] == ["passive", "pd"] and tl[1]["from_step"] == tl[0]["to_step"] + 1 > 500
    ev = [json.loads(x) for x in (tmp_path / "take" / "events.jsonl").read_text().splitlines()
          if '"swap"' in x][0]
    assert ev["requested_by"] == "takeover by 'pd'"


def test_swap_to_an_unknown_controller_is_refused(tmp_path):
    serve, ep = start_serve(CI / "passive.toml", tmp_path / "x", "--set", "run.duration=60")
    active = controller("passive", ep)
    wait_for_event(tmp_path / "x", '"name": "passive", "active": true')
    r = subprocess.run(py("plant_server", "swap", "--endpoint", ep, "--to", "nobody"),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "no controller named 'nobody' is connected (connected: passive)" in r.stderr
    serve.kill(), active.kill()


def test_a_shadow_is_recorded_and_changes_nothing(tmp_path):
    base = subprocess.run(py("plant_server", "run", str(CI / "pd.toml"), "--out", str(tmp_path / "plain"),
                             "--no-plots", "--quiet"), capture_output=True, text=True, timeout=120)
    assert base.returncode == 0, base.stderr
    sc = tmp_path / "shadowed.toml"
    sc.write_text((CI / "pd.toml").read_text().replace(
        "[analysis]", '[[standby]]\ncontroller = "passive"\nname = "shadow-passive"\nshadow = true\n\n[analysis]'))
    shadowed = subprocess.run(py("plant_server", "run", str(sc), "--out", str(tmp_path / "shadow"),
                                 "--no-plots", "--quiet"), capture_output=True, text=True, timeout=120)
    assert shadowed.returncode == 0, shadowed.stderr
    assert summary(tmp_path / "shadow")["trace_sha256"] == summary(tmp_path / "plain")["trace_sha256"]
    rows = (tmp_path / "shadow" / "shadow.csv").read_text().splitlines()
    assert rows[0] == "k,controller,u_force" and len(rows) == 3001
    assert rows[1] == "0,shadow-passive,0.0"
    from plant_server.results.wire_recording import read_recording
    rec = read_recording(tmp_path / "shadow" / "recording.msgpack")
    assert len(rec.controls("shadow-passive")) == 3000 and len(rec.controls("pd")) == 3000


@pytest.fixture(scope="module")
def recorded_pd(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "pd"
    r = subprocess.run(py("plant_server", "run", str(CI / "pd.toml"), "--out", str(out), "--no-plots", "--quiet",
                          "--set", "run.duration=1.0"), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return out / "recording.msgpack"


def test_replay_against_the_same_controller_has_no_divergence(recorded_pd):
    r = subprocess.run(py("plant_server", "replay", "--recording", str(recorded_pd), "--against", "controller", "pd"),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1000 steps compared, max |diff| 0" in r.stdout and "no divergence" in r.stdout


def test_replay_against_a_changed_gain_reports_the_first_divergent_step(recorded_pd):
    r = subprocess.run(py("plant_server", "replay", "--recording", str(recorded_pd), "--against", "controller", "pd",
                          "--set", "kd=101.0"), capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stdout + r.stderr
    m = re.search(r"first divergence at step (\d+), signal 'force'", r.stdout)
    assert m and int(m.group(1)) <= 2, r.stdout


def test_replay_against_the_plant_has_no_divergence(recorded_pd):
    r = subprocess.run(py("plant_server", "replay", "--recording", str(recorded_pd), "--against", "plant"),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "no divergence" in r.stdout, r.stdout + r.stderr


def temporary_runs_in(folder) -> dict:
    """The environment for a `replay` without --out: its temporary run goes into the test's own
    folder (the tests leave nothing in the machine's temporary folder, whatever replay keeps)."""
    return dict(os.environ, TMPDIR=str(folder))


def test_a_failing_expectation_exits_1_with_a_readable_table(tmp_path):
    sc = tmp_path / "wrong.toml"
    sc.write_text((CI / "passive.toml").read_text().replace("value = 119.913", "value = 130.0"))
    r = subprocess.run(py("plant_server", "replay", str(sc)), capture_output=True, text=True, timeout=120,
                       env=temporary_runs_in(tmp_path))
    assert r.returncode == 1
    line = [x for x in r.stdout.splitlines() if "contact_force.mean" in x][0]
    assert line.split()[:3] == ["FAIL", "contact_force.mean", "130"] and "rel 0.01" in line
    assert "4/5 expectations hold" in r.stdout


def test_a_broken_scenario_exits_2(tmp_path):
    sc = tmp_path / "broken.toml"
    sc.write_text('[run]\nduration = 1.0\n[plant]\nspeed = 250.0\n[expect]\n"x" = 3\n')
    r = subprocess.run(py("plant_server", "replay", str(sc)), capture_output=True, text=True, timeout=60,
                       env=temporary_runs_in(tmp_path))
    assert r.returncode == 2 and "expect.x: expected a table" in r.stderr


@pytest.mark.parametrize("name", ["passive", "pd", "swap"])
def test_ci_scenarios_hold(name, tmp_path):
    r = subprocess.run(py("plant_server", "replay", str(CI / f"{name}.toml")), capture_output=True, text=True,
                       timeout=180, env=temporary_runs_in(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
