"""`plant-server run` of a scenario with [controllers.GROUP]: launch starts one controller per
group (processes over tcp and zenoh, threads over memory, the plant's thread over inline), with
its standbys and a swap of one group, and every transport gives the same trace. The plant is the
grouped example plant (examples/two_mass_springs.py) put where launch builds the scenario's
plant: no pantograph plant has groups before the FE plant with several pantographs."""
from __future__ import annotations

import json

import pytest

from two_mass_springs import TwoMassSprings

import plant_server.launch as launch
from plant_server.config.errors import ScenarioError
from plant_server.config.scenario import scenario_from_dict
from tests.kit import EXAMPLE, ROOT

pytestmark = pytest.mark.processes

PD = f"{EXAMPLE}:PDController"


def scenario(**extra):
    raw = {"run": {"duration": 0.6, "connect_timeout": 60.0}, "plant": {"speed": 100.0}, "output": {"plots": False},
           "controllers": {"lead": {"name": PD, "params": {"kp": 200.0}}, "trail": {"name": PD, "params": {"kp": 60.0}}},
           "standby": [{"group": "trail", "controller": PD, "name": "soft", "params": {"kp": 20.0}}],
           "swap": [{"group": "trail", "to": "soft", "step": 300}], **extra}
    return scenario_from_dict(raw)


@pytest.fixture
def grouped_plant(monkeypatch):
    monkeypatch.setattr(launch, "build_plant", lambda sc: TwoMassSprings())


def test_run_starts_one_controller_per_group_on_every_transport(tmp_path, grouped_plant):
    traces = {}
    for kind in ("memory", "inline", "tcp", "zenoh"):
        r = launch.run_scenario(scenario(), out_dir=tmp_path / kind, transport=kind, plots=False)
        assert r.ok, (kind, r.error)
        segs = [(s["group"], s["name"], s["from_step"]) for s in r.summary["controllers"]]
        assert segs == [("lead", PD, 0), ("trail", PD, 0), ("trail", "soft", 300)], kind
        assert json.loads((tmp_path / kind / "run.json").read_text())["plant"]["groups"] == ["lead", "trail"]
        traces[kind] = (tmp_path / kind / "trace.csv").read_text()
    rows = traces["memory"].splitlines()
    assert rows[300].endswith(f"lead={PD};trail={PD}") and rows[301].endswith(f"lead={PD};trail=soft")
    assert traces["inline"] == traces["tcp"] == traces["zenoh"] == traces["memory"]
    logs = sorted(p.name for p in (tmp_path / "tcp").glob("controller-*.log"))  # one per process, no clash
    assert len(logs) == 3 and "controller-trail.soft.log" in logs, logs


def test_the_scenarios_groups_must_be_the_plants(tmp_path, grouped_plant):
    sc = scenario(controllers={"lead": {"name": PD}, "middle": {"name": PD}},
                  standby=[{"group": "middle", "controller": PD, "name": "soft"}],
                  swap=[{"group": "middle", "to": "soft", "step": 300}])
    with pytest.raises(ScenarioError) as e:
        launch.run_scenario(sc, out_dir=tmp_path / "x", transport="memory", plots=False)
    text = str(e.value)
    assert "controllers.middle: the plant has no pantograph 'middle' (its groups: lead, trail)" in text
    assert "pantograph 'trail' has no controller; add a [controllers.trail] table" in text


def test_controllers_by_group_need_a_plant_with_groups(tmp_path):
    sc = scenario(run={"duration": 0.5}, plant={"speed": 100.0})
    with pytest.raises(ScenarioError) as e:
        launch.run_scenario(sc, out_dir=tmp_path / "x", transport="memory", plots=False)
    assert "needs a plant with several pantographs" in str(e.value)


def test_the_double_fe_scenario_with_a_controller_per_pantograph_is_the_same_everywhere(tmp_path):
    """scenarios/double/syt15-300-200m.toml (two pantographs, 200 m apart, on one FE SYT 15/15),
    its [controller] replaced by [controllers.lead] and [controllers.trail], the trailing one's
    swapped from a standby: two controller processes over TCP and over Zenoh give the in-process
    (memory) run's trace, and the summary has both pantographs with their groups' segments."""
    from plant_server.config.toml_file import read_toml
    raw = read_toml(ROOT / "scenarios" / "double" / "syt15-300-200m.toml")
    raw.pop("controller")
    raw["run"]["distance"] = 40.0
    raw["output"] = {"plots": False}
    raw["controllers"] = {"lead": {"name": "pd"}, "trail": {"name": "passive"}}
    raw["standby"] = [{"group": "trail", "controller": "pd"}]
    raw["swap"] = [{"group": "trail", "to": "pd", "step": 200}]
    sc = scenario_from_dict(raw, name="double")
    traces = {}
    for kind in ("memory", "tcp", "zenoh"):
        r = launch.run_scenario(sc, out_dir=tmp_path / kind, transport=kind, plots=False)
        assert r.ok, (kind, r.error)
        traces[kind] = (tmp_path / kind / "trace.csv").read_text()
    assert traces["tcp"] == traces["memory"] == traces["zenoh"]
    assert [(s["group"], s["name"], s["from_step"]) for s in r.summary["controllers"]] == [
        ("lead", "pd", 0), ("trail", "passive", 0), ("trail", "pd", 200)]
    assert set(r.summary["pantographs"]) == {"lead", "trail"}
    assert traces["tcp"].splitlines()[201].endswith("lead=pd;trail=pd")
