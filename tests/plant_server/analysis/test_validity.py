"""The lumped plant's validity limit (analysis/validity.py): a lumped run faster than 0.6 of its
catenary's contact-wire wave speed says so in summary.json and on the console, and names the FE
catenary; an FE run and a catenary without wires never do."""
import json
import math
from pathlib import Path

import pytest

from plant_server.analysis.validity import LUMPED_WAVE_FRACTION, lumped_validity
from plant_server.plants.lumped import make_plant


def _model(catenary, speed):
    return make_plant(model="thesis-2mass", catenary=catenary, speed_kmh=speed, actuator="none").describe()


def test_the_wave_speed_is_the_contact_wires():
    cat = _model("SYT 7.0/9.8", 250.0)["catenary"]
    assert cat["wave_speed"] == pytest.approx(math.sqrt(9800.0 / 0.89), rel=1e-12)  # 104.9 m/s, 378 km/h


@pytest.mark.parametrize("catenary, speed, warns", [
    ("SYT 7.0/9.8", 300.0, True),     # 0.79 of 378 km/h: the case
    ("SYT 7.0/9.8", 225.0, False),    # 0.595
    ("SYT 7.0/9.8", 230.0, True),     # 0.608
    ("SYT 15/15", 250.0, False),      # 0.59 of 424 km/h
    ("SYT 15/15", 275.0, True),
])
def test_a_lumped_run_warns_above_the_limit(catenary, speed, warns):
    v = lumped_validity(_model(catenary, speed), speed)
    assert (v is not None) == warns
    if warns:
        assert v["ratio"] > LUMPED_WAVE_FRACTION and v["limit"] == LUMPED_WAVE_FRACTION
        assert f'fe:{catenary}' in v["warning"]


def test_no_warning_without_wires_or_on_the_fe_catenary():
    assert lumped_validity(_model("analytic", 400.0), 400.0) is None
    assert lumped_validity({"catenary": {"kind": "fe", "name": "fe:SYT 7.0/9.8", "wave_speed": 104.9}}, 350.0) is None


def test_the_warning_reaches_the_console_and_summary_json(tmp_path, run_cli):
    """The issue's case: a thesis scenario at 300 km/h on the lumped SYT 7.0/9.8 (shortened)."""
    scenario = Path(__file__).resolve().parents[3] / "scenarios" / "thesis" / "syt7-open-50N.toml"
    r = run_cli("plant_server", "run", str(scenario), "--set", "plant.speed=300", "--set", "run.distance=250",
                "--transport", "memory", "--out", "out", "--no-plots")
    assert r.returncode == 0, r.stderr
    assert "warning: 300 km/h is 0.79 of SYT 7.0/9.8's contact-wire wave speed (378 km/h)" in r.stderr
    assert "fe:SYT 7.0/9.8" in r.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["validity"]["ratio"] == pytest.approx(300.0 / (math.sqrt(9800.0 / 0.89) * 3.6), rel=1e-6)
