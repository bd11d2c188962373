"""The FE plant in the lockstep loop: a controller of the control study (LQR, designed from
the WELCOME linear model) against the FE catenary over TCP (a real controller process),
and the same run in process gives the same trace bit for bit."""

from __future__ import annotations

from pathlib import Path

import pytest

from plant_server.launch import run_scenario
from plant_server.config.scenario import load_scenario

pytestmark = pytest.mark.processes

ROOT = Path(__file__).resolve().parents[3]
SHORT = ["plant.catenary_params.spans=3", "run.distance=45.0", "controller.name=\"lqr\"",
         "analysis.skip_spans=0", "output.plots=false",
         # the controller imports python-control while it designs, before its first answer: up to
         # ~10 s on a loaded 2-core machine, beyond the scenario's 5 s deadline
         "run.step_deadline=60.0"]


def test_lqr_against_the_fe_plant_over_tcp_and_in_process_give_the_same_trace(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "en50318_300.toml", SHORT)
    tcp = run_scenario(sc, out_dir=tmp_path / "tcp", transport="tcp", plots=False)
    assert tcp.ok, tcp.error
    mem = run_scenario(sc, out_dir=tmp_path / "mem", transport="memory", plots=False)
    assert mem.ok, mem.error
    assert tcp.summary["trace_sha256"] == mem.summary["trace_sha256"]
    assert tcp.summary["steps"] == sc.n_steps
    cf = tcp.summary["contact_force"]
    assert 60.0 < cf["mean"] < 180.0 and cf["loss_pct"] == 0.0
    header = (tmp_path / "tcp" / "trace.csv").read_text().splitlines()[0]
    assert "uplift_support" in header and "control_force" in header


def test_the_fe_plant_paced_at_real_time_reports_its_schedule(tmp_path, capsys):
    """`plant-server run --realtime 1` on the FE catenary: summary.json's `realtime` block is
    there and sane, the run takes at least its simulated time (the schedule's lower bound, not a
    speed limit) and pacing changes nothing in the trace. How late the steps start on an idle
    core is a measurement: docs/benchmarks.md ("The FE plant in real time")."""
    from plant_server.cli import main

    args = ["--transport", "inline", "--set", "plant.catenary_params.spans=3", "--set", "run.distance=25.0",
            "--set", "analysis.skip_spans=0", "--no-plots"]
    scenario = str(ROOT / "scenarios" / "en50318_300.toml")
    assert main(["run", scenario, "--realtime", "1", "--out", str(tmp_path / "paced"), *args]) == 0
    assert "real time x1: steps started late by p50" in capsys.readouterr().out
    assert main(["run", scenario, "--out", str(tmp_path / "free"), *args]) == 0
    import json

    s = json.loads((tmp_path / "paced" / "summary.json").read_text())
    free = json.loads((tmp_path / "free" / "summary.json").read_text())
    rt, steps = s["realtime"], s["steps"]
    assert steps == free["steps"] > 250 and free["realtime"] is None
    assert rt["factor"] == 1.0 and set(rt["lateness_us"]) == {"p50", "p99", "max"}
    lat = rt["lateness_us"]
    assert 0.0 <= lat["p50"] <= lat["p99"] <= lat["max"]
    assert isinstance(rt["overruns"], int) and 0 <= rt["overruns"] <= steps
    assert s["wall_s"] >= (steps - 1) * 1e-3  # step k starts at k ms at the earliest
    assert s["step_time_us"]["p50"] > 0.0
    assert s["trace_sha256"] == free["trace_sha256"]
