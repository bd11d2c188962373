"""Issue 26 item 4: one parameter set, every plant. The calibrated set's [catenary] rules reach
the FE catenary where they mean something there (the pre-sag design force: its design state
changes, and so the trace), are declared not applied where they do not (the lumped dashpot:
the FE catenary carries the waves it stands for), and are refused where they would rewrite a
reference model (fe:en50318's pre-sag)."""
from pathlib import Path

import numpy as np
import pytest

from plant_server.models.pantograph.params import load_params
from plant_server.plants.fe import make_fe_plant
from plant_server.plants.lumped import make_plant

CALIBRATED = str(Path(__file__).resolve().parents[3] / "plant_server" / "data" / "thesis-2mass-calibrated.toml")


def _forces(plant, steps=400):
    plant.reset()
    return np.array([plant.step([0.0])[2] for _ in range(steps)])


def test_the_calibrated_set_changes_the_fe_trace_and_says_what_it_applied():
    rules = dict(load_params(CALIBRATED).catenary_rules)
    kw = dict(catenary="fe:SYT 15/15", speed_kmh=250.0, actuator="none", catenary_params={"spans": 4})
    rep = make_fe_plant(model="thesis-2mass", **kw)
    cal = make_fe_plant(model=CALIBRATED, **kw)
    said = cal.describe()["catenary"]["parameter_set_rules"]
    assert said["applied"] == {"presag_design_force": pytest.approx(rules["presag_design_force"])}
    assert "waves the FE catenary carries itself" in said["not_applied"]["damping_factor"]
    assert rep.describe()["catenary"]["parameter_set_rules"] == {}
    assert cal.model.p["presag_m"] != rep.model.p["presag_m"]       # the design state follows the rule
    assert np.max(np.abs(_forces(cal) - _forces(rep))) > 0.1           # and so does the trace (N)


def test_the_scenarios_catenary_params_win_over_the_sets_rules():
    cal = make_fe_plant(model=CALIBRATED, catenary="fe:SYT 15/15", speed_kmh=250.0, actuator="none",
                        catenary_params={"spans": 4, "presag_design_force": 100.0})
    said = cal.describe()["catenary"]["parameter_set_rules"]
    assert said["applied"] == {} and "scenario" in said["not_applied"]["presag_design_force"]


def test_the_same_set_runs_on_the_lumped_plant_with_its_rules():
    kw = dict(catenary="SYT 15/15", speed_kmh=250.0, actuator="none")
    assert np.max(np.abs(_forces(make_plant(model=CALIBRATED, **kw)) -
                         _forces(make_plant(model="thesis-2mass", **kw)))) > 0.1


def test_a_rule_that_would_rewrite_en50318_is_refused():
    with pytest.raises(ValueError, match="EN 50318 reference model's own"):
        make_fe_plant(model=CALIBRATED, catenary="fe:en50318", speed_kmh=250.0, actuator="none")
