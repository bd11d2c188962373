"""The grouped FE plant (plants/fe_group.py) as a Plant: the protocol's checks, its own limits and
bandwidth per pantograph, and the shipped double scenario in the lockstep loop with ONE passive
controller answering both pantographs' channels, over TCP (a real controller process) and in
process, the same trace."""

from __future__ import annotations

from pathlib import Path

import pytest

from plant_server.config.scenario import load_scenario
from plant_server.launch import run_scenario
from plant_server.plants.base import plant_problems
from plant_server.plants.fe import make_fe_plant

ROOT = Path(__file__).resolve().parents[3]
DOUBLE = ROOT / "scenarios" / "double" / "syt15-300-200m.toml"
EN = dict(model="en50318-2mass", catenary="fe:en50318", catenary_params={"spans": 5}, speed_kmh=250.0)


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


def test_a_grouped_plant_passes_the_plant_checks_and_names_its_channels():
    plant = make_fe_plant(**EN, x0=50.0, pantographs=[{"name": "lead"}, {"name": "trail", "position": 40.0}])
    assert plant_problems(plant) == []
    names = [m[0] for m in plant.measurements]
    for g in plant.groups:
        own = [names[i].split(".", 1)[1] for i in g.measurements]
        assert own == [m[0] for m in g.model["measurements"]] and own[-1] == "uplift_support"
        assert all(names[i].startswith(g.name + ".") for i in g.measurements)
    assert sorted(i for g in plant.groups for i in g.measurements) == list(range(len(names)))


def test_each_pantograph_has_its_own_actuator_limits_and_bandwidth():
    plant = make_fe_plant(**EN, x0=50.0, actuator="frame", actuator_params={"bandwidth_hz": 5.0},
                          pantographs=[{"name": "lead"}, {"name": "trail", "position": 40.0, "actuator": "none"}])
    assert plant.controls[0][2:] == (-2000.0, 2000.0) and plant.controls[1][2:] == (0.0, 0.0)
    lead, trail = plant.groups
    i_lead = lead.measurements[[m[0] for m in lead.model["measurements"]].index("control_force")]
    i_trail = trail.measurements[[m[0] for m in trail.model["measurements"]].index("control_force")]
    plant.reset()
    y = plant.step([100.0, 100.0])
    assert 0.0 < y[i_lead] < 100.0     # the 5 Hz low-pass delivers part of the step in the first ms
    assert y[i_trail] == 0.0           # no actuator: the control is not connected
    with pytest.raises(ValueError, match="expected 2 control values"):
        plant.step([0.0])


@pytest.mark.processes
def test_the_double_scenario_with_one_passive_controller_over_tcp_and_in_process(tmp_path):
    sc = load_scenario(DOUBLE, ["run.distance=8.0", "analysis.skip_spans=0", "output.plots=false"])
    tcp = run_scenario(sc, out_dir=tmp_path / "tcp", transport="tcp", plots=False)
    assert tcp.ok, tcp.error
    inline = run_scenario(sc, out_dir=tmp_path / "inline", transport="inline", plots=False)
    assert inline.ok, inline.error
    assert tcp.summary["trace_sha256"] == inline.summary["trace_sha256"]
    header = (tmp_path / "tcp" / "trace.csv").read_text().splitlines()[0]
    for column in ("lead.contact_force", "trail.contact_force", "trail.uplift_support", "lead.force", "trail.force"):
        assert column in header, header
    assert list(tcp.summary["pantographs"]) == ["lead", "trail"]  # the results read both pantographs


@pytest.mark.parametrize("name", ["lqr", "pid-ideal", "lqr-actuator"])
def test_model_based_controllers_design_from_a_groups_model_unchanged(name):
    """Each group's WELCOME as a controller of that pantograph alone would see it: its own names,
    its own model; the controller designs itself and answers with one finite force."""
    from controller_client.controllers import make_controller
    from protocol.messages import ControlSignal, Signal, Welcome

    plant = make_fe_plant(**EN, x0=50.0, pantographs=[{"name": "lead"}, {"name": "trail", "position": 40.0,
                                                                         "preload": 100.0}])
    y = plant.reset()
    for g in plant.groups:
        w = Welcome("s", plant.dt, plant.t0, 10, tuple(Signal(*m) for m in g.model["measurements"]),
                    tuple(ControlSignal(*c) for c in g.model["controls"]), g.model, "h", True)
        ctl = make_controller(name)
        ctl.reset(w)
        u = ctl(0, [y[i] for i in g.measurements])
        assert len(u) == 1 and abs(float(u[0])) < 1e4


def test_the_stiffest_mode_check_looks_at_every_pantograph():
    from plant_server.config.checks import fastest_mode
    plant = make_fe_plant(**EN, x0=50.0, pantographs=[{"name": "lead"}, {"name": "trail", "position": 40.0,
                                                                         "overrides": {"k1": 4.0e5}}])
    alone = [make_fe_plant(**EN, x0=x, overrides=o) for x, o in ((50.0, None), (10.0, {"k1": 4.0e5}))]
    assert fastest_mode(plant) == max(fastest_mode(p) for p in alone) == fastest_mode(alone[1])
