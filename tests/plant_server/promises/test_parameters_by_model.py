"""Issue 23 item 4: every scenario parameter is checked against what the chosen models use, the
same way on every model, before anything is built or started (exit 2): a key a model does not
use names its full key path and the model it belongs to. A named catenary chosen with --set
replaces the file's catenary and its parameters. A controller is checked against the plant's
actuator before the run (its own, standbys, shadows, swap targets), and a controller process
connecting to a plant it cannot control says so at connect."""
import subprocess

import pytest

from tests.kit import ROOT
from tests.plant_server.run_kit import controller, py, serve
from plant_server.config.scenario import load_scenario

pytestmark = pytest.mark.processes

QUICKSTART, PD = ROOT / "scenarios" / "quickstart.toml", ROOT / "scenarios" / "pd.toml"


def _run(scenario, tmp_path, *sets):
    return subprocess.run(py("plant_server", "run", str(scenario), "--quiet", "--no-plots", "--transport", "inline",
                             "--out", str(tmp_path / "out"), "--set", "run.duration=0.2",
                             *[a for s in sets for a in ("--set", s)]), capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("scenario", [QUICKSTART, PD])
def test_a_named_catenary_chosen_with_set_replaces_the_files_analytic_one(tmp_path, scenario):
    r = _run(scenario, tmp_path, 'plant.catenary="SYT 7.0/9.8"')
    assert r.returncode == 0, r.stderr
    assert ("replaces " + str(scenario) + "'s catenary 'analytic', and its plant.catenary_params (k0, alpha, span) "
            "with it") in r.stderr, r.stderr
    sc = load_scenario(scenario, ['plant.catenary="SYT 7.0/9.8"', "plant.catenary_params.zigzag=0.2"])
    assert sc.plant.catenary_params == {"zigzag": 0.2}  # a key given with --set stays, for the new catenary
    assert load_scenario(scenario, ["plant.catenary_params.zigzag=0.2"]).notes == ()  # the same catenary: no note


@pytest.mark.parametrize("model", ["en50318-2mass", "thesis-3mass"])
def test_an_analytic_key_on_a_named_catenary_is_refused_the_same_way_on_every_model(tmp_path, model):
    f = tmp_path / "syt.toml"
    f.write_text(QUICKSTART.read_text().replace('catenary = "analytic"', 'catenary = "SYT 15/15"')
                 .replace('model = "en50318-2mass"', f'model = "{model}"').replace("span = 65.0\n", ""))
    r = _run(f, tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    for key in ("k0", "alpha"):
        assert (f"plant.catenary_params.{key}: not a parameter of catenary 'SYT 15/15' (a parameter of the analytic "
                "catenary); its parameters: contact_mass") in r.stderr, r.stderr
    assert "2 problems" in r.stderr and not (tmp_path / "out").exists()


@pytest.mark.parametrize("sets, needle", [
    (["plant.overrides.kk1=1"], "plant.overrides.kk1: not a parameter of pantograph 'en50318-2mass' "
                                "(did you mean 'k1'?)"),
    (["plant.catenary_params.spam=1"], "plant.catenary_params.spam: not a parameter of the analytic catenary "
                                       "(did you mean 'span'?)"),
    (["plant.actuator_params.rate=3"], "plant.actuator_params.rate: not a parameter of actuator 'frame'; its "
                                       "parameters: bandwidth_hz"),
    (['plant.actuator="none"', "plant.actuator_params.bandwidth_hz=5"],
     "plant.actuator_params.bandwidth_hz: not a parameter of actuator 'none'; it has none"),
    (['plant.catenary="fe:SYT 15/15"', "plant.catenary_params.k0=1"],
     "plant.catenary_params.k0: not a parameter of the FE catenary 'fe:SYT 15/15' (a parameter of the analytic "
     "catenary)"),
    (['plant.catenary="SYT 15/15"', "plant.model=thesis-3mass", "plant.catenary_params.dropper_spacing=6.5"],
     "plant.catenary_params.dropper_spacing: pantograph 'thesis-3mass' tunes its modal catenary mass to the lowest "
     "mode of catenary 'SYT 15/15', whose FE modal analysis does not take 'dropper_spacing'"),
])
def test_a_key_the_chosen_model_does_not_use_names_its_path_and_model(sets, needle):
    from plant_server.plants.parameters import plant_parameter_problems
    problems = plant_parameter_problems(load_scenario(QUICKSTART, sets).plant)
    assert any(p.startswith(needle) for p in problems), problems


@pytest.mark.parametrize("actuator", ["frame", "head"])
def test_the_ideal_actuators_take_their_bandwidth(actuator):
    """models/bandwidth.py's keys are the ideal actuators' parameters (the check and the plant agree)."""
    from plant_server.plants.parameters import plant_parameter_problems
    sets = [f'plant.actuator="{actuator}"', "plant.actuator_params.bandwidth_hz=5",
            "plant.actuator_params.bandwidth_order=1"]
    assert plant_parameter_problems(load_scenario(QUICKSTART, sets).plant) == []


def test_every_shipped_scenario_uses_only_keys_its_models_take():
    from plant_server.plants.parameters import plant_parameter_problems
    for f in sorted((ROOT / "scenarios").rglob("*.toml")):
        if "[study]" in f.read_text():
            continue
        assert plant_parameter_problems(load_scenario(f).plant) == [], f


@pytest.mark.parametrize("sets, key", [
    (["controller.name=pid-ideal"], "controller.name"),
    (['swap=[{at = 0.1, to = "pid-ideal"}]'], "swap[0].to"),
    (['standby=[{controller = "pid-ideal", shadow = true}]'], "standby[0].controller"),
])
def test_a_controller_that_cannot_control_the_plant_is_refused_before_the_run(tmp_path, sets, key):
    r = _run(PD, tmp_path, *sets, 'plant.actuator="none"', "controller.params={}")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert (f'{key}: pid-ideal has no actuator to act through (plant.actuator = "none"): set plant.actuator = '
            '"head"') in r.stderr, r.stderr
    assert "(controllers for this plant: inertia, lqr, lqr-actuator, lqr-tv, passive, pd)" in r.stderr
    assert not (tmp_path / "out").exists()
    assert _run(PD, tmp_path, *sets, 'plant.actuator="head"', "controller.params={}").returncode == 0


def test_a_controller_process_that_cannot_control_the_plant_says_so_at_connect(tmp_path):
    plant, ep = serve(tmp_path / "out", "--set", "run.connect_timeout=60", "--set", 'plant.actuator="none"')
    try:
        c = controller("pid-ideal", ep, "--standby")
        assert c.wait(timeout=60) == 2, c.stderr.read()
        err = c.stderr.read()
        assert "Traceback" not in err and "cannot control this plant: pid-ideal has no actuator to act through" in err
    finally:
        plant.kill()
        plant.wait()
