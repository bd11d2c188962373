"""The head's stroke stops on the FE catenary plant (models/fe/step.py): a rolling head has one
stop of ks/2 per suspension unit, as the lumped plant (models/pantograph/dynamics.py), a head
without roll keeps its one stop on the head's stroke, bit for bit as before the units came.

Truths from outside the code: the closed-form static equilibrium of the head on its two units
(solved here with numpy for every combination of stop sides), the lumped plant's static
equilibrium, and traces recorded at commit 729105f (before the per-unit stops)."""

from __future__ import annotations

import hashlib
import itertools

import numpy as np
import pytest

from plant_server.models.catenary import stagger
from plant_server.models.pantograph.dynamics import evaluate
from plant_server.models.pantograph.equilibrium import static_equilibrium
from plant_server.plants.fe import make_fe_plant
from plant_server.plants.lumped import make_plant

SHORT = {"spans": 5}
# The roof spring k2 off: then both plants carry exactly F_c = F0 + u statically (their frame
# references differ by the mean static uplift, which a roof spring would turn into ~1.4 N).
NO_ROOF_SPRING = {"k2": 0.0}


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


def head_on_two_units(F: float, u: float, y: float, k1: float, b: float, ks: float, ds: float) -> dict:
    """Static head on two units (k1/2 each, at +-b, a stop of ks/2 beyond +-ds on each), frame
    force u (so F - F0 = u), contact force F at stagger y: unit strokes r+ = rel + b roll and
    r- = rel - b roll from
        vertical: -k1/2 (r+ + r-) + f+ + f- = u,   roll: b (-k1/2 r+ + f+) - b (-k1/2 r- + f-) = F y,
    f = -ks/2 (r - s ds) on side s. The one consistent combination of sides is the answer."""
    a, s_half = 0.5 * k1, 0.5 * ks
    for sp, sm in itertools.product((-1, 0, 1), repeat=2):
        kp, km = a + (s_half if sp else 0.0), a + (s_half if sm else 0.0)
        A = np.array([[-kp, -km], [-kp, km]])
        rhs = np.array([u - s_half * ds * (sp + sm), F * y / b - s_half * ds * (sp - sm)])
        rp, rm = np.linalg.solve(A, rhs)
        side = [1 if r > ds else (-1 if r < -ds else 0) for r in (rp, rm)]
        if side == [sp, sm]:
            fp = -s_half * (rp - sp * ds) if sp else 0.0
            fm = -s_half * (rm - sm * ds) if sm else 0.0
            return {"sides": (sp, sm), "stop_force": fp + fm, "roll": (rp - rm) / (2 * b), "rel": 0.5 * (rp + rm)}
    raise AssertionError("no consistent set of stop sides")


@pytest.mark.parametrize("x0, u, sides", [
    (130.0, 60.0, (0, 0)),     # at a support (stagger 0.3 m): both units free
    (130.0, 120.0, (-1, 0)),   # the head pushed off-centre onto one unit's stop
    (130.0, 200.0, (-1, 0)),
    (130.0, 400.0, (-1, -1)),  # both units on their stops
    (162.5, 200.0, (-1, -1)),  # mid-span, no stagger: both together
])
def test_fe_and_lumped_plants_agree_on_the_stop_forces_of_a_rolling_head(x0, u, sides):
    kw = dict(model="thesis-2mass", speed_kmh=0.0, x0=x0, overrides=NO_ROOF_SPRING)
    fe = make_fe_plant(catenary="fe:SYT 15/15", catenary_params=SHORT, **kw)
    lumped = make_plant(catenary="SYT 15/15", **kw)
    chain = fe.chain
    st = fe.stepper
    y = stagger(x0, fe.model.mesh.span, fe.model.p["zigzag"])[0]
    st.static(x0, y, fe._forces(fe.t0, u))
    s = static_equilibrium(lumped.t0, lumped.chain, lumped.catenary, lumped.speed, u)
    _, f_c, f_stop, *_ = evaluate(lumped.t0, s, u, lumped.chain, lumped.catenary, lumped.speed)
    F0 = chain.f_static
    assert st.F == pytest.approx(F0 + u, rel=1e-9) and f_c == pytest.approx(F0 + u, rel=1e-9)
    truth = head_on_two_units(F0 + u, u, y, chain.stiffness[-1], chain.b, chain.ks, chain.ds)
    assert truth["sides"] == sides and st.sigma == sides
    for got in (st.f_stop, f_stop):
        assert got == pytest.approx(truth["stop_force"], rel=1e-9, abs=1e-9)
    for roll, rel in ((st.q[chain.i_roll], st.q[1] - st.q[0]), (s[chain.i_roll], s[1] - s[0])):
        assert roll == pytest.approx(truth["roll"], rel=1e-9, abs=1e-12)
        assert rel == pytest.approx(truth["rel"], rel=1e-9, abs=1e-12)


def test_one_units_stop_bounds_the_roll_that_a_centre_stop_would_leave_free():
    """At the support with 120 N at the frame the head's centre stroke (-24 mm) is inside the
    free stroke (40 mm): a stop on the centre would not act; the loaded unit's stop does, and
    holds the roll below that of the same head without stops."""
    def static_head(overrides):
        plant = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", catenary_params=SHORT,
                              speed_kmh=0.0, x0=130.0, overrides={**NO_ROOF_SPRING, **overrides})
        plant.stepper.static(130.0, 0.3, plant._forces(0.0, 120.0))
        return plant.chain, plant.stepper
    chain, stopped = static_head({})
    _, free = static_head({"ks": 0.0})
    assert abs(stopped.q[1] - stopped.q[0]) < chain.ds and stopped.f_stop > 10.0
    assert abs(stopped.q[chain.i_roll]) < abs(free.q[chain.i_roll]) - 1e-3


# sha256 of the float64 measurement rows of run_without_roll(model, overrides) as commit 729105f
# (the head-centre stop) computed them on this machine kind.
BEFORE_UNITS = {
    "en50318-2mass": "6ff4539ffa1aaa94b48a74f3c9af665f7e1094a68dad4f3c686f745da8ab5dd8",
    "dsa380-3mass": "7a7c34a8dea9990c616a817dd010f8151fe9572c7025fad284cec69f6be0956c",
}


def run_without_roll(model: str) -> tuple[str, float]:
    """A head without roll driven onto both sides of its stop (frame force +-400 N every 0.2 s)."""
    p = make_fe_plant(model=model, catenary="fe:en50318", catenary_params={**SHORT, "presag": 0.03},
                      speed_kmh=300.0, overrides={"ks": 1e5, "ds": 0.01})
    rows = [p.reset()]
    for k in range(800):
        rows.append(p.step([400.0 if (k // 200) % 2 else -400.0]))
    a = np.array(rows)
    i_stop = [n for n, _ in p.measurements].index("stop_force")
    return hashlib.sha256(a.tobytes()).hexdigest(), float(np.abs(a[:, i_stop]).max())


@pytest.mark.parametrize("model", sorted(BEFORE_UNITS))
def test_a_head_without_roll_is_unchanged_bit_for_bit(model):
    digest, stop_max = run_without_roll(model)
    assert stop_max > 100.0  # the stop did act
    assert digest == BEFORE_UNITS[model]
