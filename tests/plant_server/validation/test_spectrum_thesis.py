"""Issue 22, item 5: the calibrated 2-mass set gets its rise of std with speed from the
dynamics the thesis names (3.1.2): the pantograph-catenary mode not over-damped and the first
span harmonic the largest band of Table 3.2's case at 250-300 km/h."""
import pytest

from plant_server.data import CALIBRATED_2MASS_FILE
from plant_server.models.pantograph.linearize import state_matrix
from plant_server.models.pantograph.modal import lowest_mode
from plant_server.plants.lumped import make_plant
from plant_server.validation.thesis import scenario_case
from tests.plant_server.validation.thesis_runs_kit import GROUP, steady


@pytest.mark.parametrize("catenary, preload", [("SYT 7.0/9.8", 50.0), ("SYT 15/15", 60.0)])
def test_the_low_mode_is_not_over_damped(catenary, preload):
    p = make_plant(model=str(CALIBRATED_2MASS_FILE), catenary=catenary, preload=preload, speed_kmh=250.0,
                   actuator="none", direction="open")
    f, zeta = lowest_mode(state_matrix(p.chain)[0])
    assert zeta < 0.5 and 0.8 < f < 1.6, (f, zeta)


@pytest.mark.slow
@GROUP  # validate's runs (thesis_runs_kit.py)
@pytest.mark.parametrize("speed", [250.0, 300.0])
def test_first_span_harmonic_is_the_largest_band_on_table_3_2(speed):
    case = scenario_case("syt7-open-50N", [f'plant.model="{CALIBRATED_2MASS_FILE.as_posix()}"',
                                           f"plant.speed={speed!r}"])
    bands = steady({**case, "bands": True})["bands"]
    assert max(bands, key=bands.get) == "span_1", bands
