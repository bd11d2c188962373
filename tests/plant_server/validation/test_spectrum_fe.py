"""Issue 22, item 5, settled with the wave model: where the contact force's variance lies on
the thesis's two catenaries. The calibrated 2-mass set runs on the lumped catenary and on the
FE catenary of the same line (wires with mass, droppers, waves: the truth for the spectrum, not
the lumped model's own code), the same scenario, window, filter and bands (analysis/bands.py)
through the same steady_stats -- what `plant-server validate` tabulates in docs/validation.md
("Lumped against the FE catenary").

- SYT 7.0/9.8 (Table 3.2's case) at 250 and 275 km/h: both put the first span harmonic first
  (measured: FE 39 / 56 %, lumped 68 / 66 %). Not at 300 km/h: 0.79 of the contact wire's wave
  speed, where the FE plant loses contact and the dropper band leads.
- SYT 15/15 (Table 3.4's case) at 250-300 km/h: the FE catenary does not put span_1 first
  (3 / 11 / 15 %: span_3, dropper, dropper lead), so the lumped model's "span_1 not first" there
  is the physics, not a defect to fit away. The lumped dropper band holds the FE's share within
  10 points of the variance (measured 27 / 32 / 31 % against 18 / 29 / 35 %) and its span_1 share
  lies between the FE's and the FE's + 20 points (12 / 21 / 32 % against 3 / 11 / 15 %: the
  over-statement the thesis reports for its own lumped model). Without the catenary damper
  the lumped dropper band falls to 5 % and span_1 to 0 % at 250 km/h: both checks fail then.
"""
import pytest

from plant_server.data import CALIBRATED_2MASS_FILE
from plant_server.validation.thesis import scenario_case
from tests.plant_server.validation.thesis_runs_kit import GROUP, steady

pytestmark = [pytest.mark.slow, GROUP]  # validate's runs (thesis_runs_kit.py)

MODEL = f'plant.model="{CALIBRATED_2MASS_FILE.as_posix()}"'
DROPPER_POINTS = 0.10  # |lumped - FE| share of the dropper band
SPAN_1_OVER = 0.20  # how far the lumped span_1 share may exceed the FE's


def _bands(scenario: str, speed: float, *sets: str) -> dict:
    case = scenario_case(scenario, [MODEL, *sets, f"plant.speed={speed!r}"])
    return steady({**case, "bands": True})["bands"]


def _largest(bands: dict) -> str:
    return max((k for k in bands if k != "rest"), key=bands.get)


@pytest.mark.parametrize("speed", [250.0, 275.0])
def test_both_catenaries_put_span_1_first_on_syt_7(speed):
    fe = _bands("syt7-open-50N", speed, 'plant.catenary="fe:SYT 7.0/9.8"')
    lumped = _bands("syt7-open-50N", speed)
    assert _largest(fe) == "span_1", fe
    assert _largest(lumped) == "span_1", lumped


@pytest.mark.parametrize("speed", [250.0, 275.0, 300.0])
def test_on_syt_15_span_1_is_not_first_on_the_fe_catenary_and_the_lumped_mix_follows(speed):
    fe = _bands("syt15-open-60N", speed, 'plant.catenary="fe:SYT 15/15"')
    lumped = _bands("syt15-open-60N", speed)
    assert _largest(fe) != "span_1" and fe["span_1"] < 0.2, fe
    assert abs(lumped["dropper"] - fe["dropper"]) <= DROPPER_POINTS, (lumped, fe)
    assert fe["span_1"] <= lumped["span_1"] <= fe["span_1"] + SPAN_1_OVER, (lumped, fe)
