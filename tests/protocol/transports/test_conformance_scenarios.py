"""The conformance suite, whole scenarios: the quickstart, a scheduled swap, a shadow and a
restarted controller give the same results over memory, TCP, Zenoh and inline (the
controller called in the plant's thread)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.kit import wait_for_rows
from plant_server.launch import run_scenario
from plant_server.config.scenario import load_scenario
from tests.protocol.transports.transport_kit import KIT, ROOT, endpoint, spawn

pytestmark = pytest.mark.processes

QUICK = ROOT / "scenarios" / "quickstart.toml"
CI = ROOT / "scenarios" / "ci"


def scenario_run(kind: str, path: Path, out: Path, *sets: str):
    res = run_scenario(load_scenario(path, list(sets)), out_dir=out, transport=kind, plots=False)
    assert res.ok, res.error
    return res.summary


@pytest.fixture(scope="module")
def memory_runs(tmp_path_factory):
    """The memory transport's results, computed once: the reference for the others."""
    cache: dict = {}

    def get(name, path, *sets):
        """(summary, results folder) of the memory run."""
        if name not in cache:
            out = tmp_path_factory.mktemp(name) / "memory"
            cache[name] = scenario_run("memory", path, out, *sets), out
        return cache[name]
    return get


def test_quickstart_trace_is_bit_identical_on_every_transport(run_kind, tmp_path, memory_runs):
    s = scenario_run(run_kind, QUICK, tmp_path / run_kind, "run.duration=1.5")
    assert s["steps"] == 1500 and s["complete"] and s["transport"] == run_kind
    assert s["trace_sha256"] == memory_runs("quick", QUICK, "run.duration=1.5")[0]["trace_sha256"]


def test_a_scheduled_swap_is_identical_on_every_transport(run_kind, tmp_path, memory_runs):
    sets = ("run.duration=2.0",)
    s = scenario_run(run_kind, CI / "swap.toml", tmp_path / run_kind, *sets)
    assert s["controllers"] == [{"name": "passive", "from_step": 0, "to_step": 1499},
                                {"name": "pd", "from_step": 1500, "to_step": 1999}]
    assert s["trace_sha256"] == memory_runs("swap", CI / "swap.toml", *sets)[0]["trace_sha256"]


def test_a_shadow_is_recorded_identically_on_every_transport(run_kind, tmp_path, memory_runs):
    path = tmp_path / "shadowed.toml"
    path.write_text((CI / "pd.toml").read_text().replace(
        "[analysis]", '[[standby]]\ncontroller = "passive"\nname = "shadow-passive"\nshadow = true\n\n[analysis]'))
    s = scenario_run(run_kind, path, tmp_path / run_kind, "run.duration=1.0")
    ref, ref_dir = memory_runs("shadow", path, "run.duration=1.0")
    assert s["trace_sha256"] == ref["trace_sha256"]
    shadow = (tmp_path / run_kind / "shadow.csv").read_text()
    rows = shadow.splitlines()
    assert rows[0] == "k,controller,u_force" and len(rows) == 1001 and rows[1] == "0,shadow-passive,0.0"
    assert shadow == (ref_dir / "shadow.csv").read_text()


def test_a_restarted_controller_rejoins_a_holding_plant(process_kind, tmp_path):
    """Killed mid-run and started again under the same name: the plant held and goes on."""
    out = tmp_path / "hold"
    serve = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(QUICK), "--endpoint",
                              endpoint(process_kind), "--out", str(out), "--no-plots", "--quiet",
                              "--set", "run.duration=20.0", "--set", "run.on_controller_loss=hold",
                              "--set", "run.hold_timeout=30.0", "--set", "output.flush_every=0.05"],
                             stderr=subprocess.PIPE, text=True, cwd=ROOT)
    procs = []
    try:
        line = serve.stderr.readline()
        assert "listening on" in line, line + serve.stderr.read()
        address = line.split("listening on ")[1].split()[0]
        procs.append(spawn(f"{KIT}:SlowGain", address, "ctl"))
        wait_for_rows(out / "trace.csv", 300, timeout=60)
        procs[0].send_signal(signal.SIGKILL)
        procs[0].wait(10)
        procs.append(spawn("passive", address, "ctl"))
        assert serve.wait(120) == 0, serve.stderr.read()
        assert procs[1].wait(30) == 0, procs[1].stderr.read()
    finally:
        for p in [serve, *procs]:
            if p.poll() is None:
                p.kill()
            p.wait(10)
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] and s["steps"] == 20000
    tl = s["controllers"]
    # 300 rows were in the trace (steps 0..299) when the first was killed: the second takes over at 300 or later
    assert [c["name"] for c in tl] == ["ctl", "ctl"] and tl[1]["from_step"] == tl[0]["to_step"] + 1 >= 300
