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
