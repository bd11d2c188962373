"""The lumped catenary against the finite-element one on what lies above the span harmonics.

The truth here is the FE plant (wires, slack droppers, waves; EN 50318 ranges met in
test_fe_dynamic_en50318.py), not the lumped model's own code: at 140 km/h (0.37 of the
contact wire's wave speed, where the lumped model is meant to hold) the force content above
the third span harmonic is the dropper passing. The lumped model puts it there through its
catenary damper acting on the full slope of the scalloped wire profile; a damper on a slope
averaged over a dropper bay left under a third of it (2.9 N against the FE's 9.4 N, both with a 20 Hz
low-pass) and was taken
out again.
"""
import math

import numpy as np
import pytest

from plant_server.plants.fe import make_fe_plant
from plant_server.plants.lumped import make_plant
from plant_server.validation.runs import run_passive

pytestmark = pytest.mark.slow

CATENARY, SPEED, SPANS, SKIP = "SYT 7.0/9.8", 140.0, 10, 3


def _content(run: dict, span: float) -> tuple[float, float]:
    """RMS [N] of the force below and above 3.5 span-passing harmonics (20 Hz at most), over
    the spans left after SKIP at each end."""
    t, x, f = run["t"], run["x"], run["force"]
    dt = t[1] - t[0]
    keep = (x >= SKIP * span) & (x < x[-1] - SKIP * span)
    s = f[keep] - f[keep].mean()
    power = np.abs(np.fft.rfft(s)) ** 2
    power *= s.var() / power.sum()
    freq = np.fft.rfftfreq(s.size, dt)
    edge = 3.5 * SPEED / 3.6 / span
    return (math.sqrt(power[freq < edge].sum()),
            math.sqrt(power[(freq >= edge) & (freq < 20.0)].sum()))


def test_the_lumped_model_has_the_fe_plants_dropper_passing_content():
    fe = make_fe_plant(model="thesis-2mass", catenary="fe:" + CATENARY, catenary_params={"spans": SPANS},
                       speed_kmh=SPEED, actuator="none")
    span = fe.model.mesh.span
    fe_low, fe_high = _content(run_passive(fe, span * SPANS), span)
    lumped = make_plant(model="thesis-2mass", catenary=CATENARY, speed_kmh=SPEED, actuator="none", substeps=4)
    low, high = _content(run_passive(lumped, span * SPANS), span)
    assert fe_high > fe_low  # the FE force is mostly dropper passing at this speed (10.0 against 6.4 N)
    assert high == pytest.approx(fe_high, rel=0.25)  # measured 8.8 against 10.0 N
    assert low == pytest.approx(fe_low, rel=0.35)  # the span harmonics: 7.9 against 6.4 N
