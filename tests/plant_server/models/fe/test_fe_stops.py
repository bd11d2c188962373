"""The head's stroke stops on the FE catenary plant (models/fe/step.py): a rolling head has one
stop of ks/2 per suspension unit, as the lumped plant (models/pantograph/dynamics.py), a head
without roll keeps its one stop on the head's stroke, bit for bit as before the units came.

Truths from outside the code: the closed-form static equilibrium of the head on its two units
(solved here with numpy for every combination of stop sides), the lumped plant's static
equilibrium, and the single stop of commit 729105f (before the per-unit stops), written out here."""

from __future__ import annotations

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
    st.static(x0, y, fe.forces(fe.t0, u))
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
        plant.stepper.static(130.0, 0.3, plant.forces(0.0, 120.0))
        return plant.chain, plant.stepper
    chain, stopped = static_head({})
    _, free = static_head({"ks": 0.0})
    assert abs(stopped.q[1] - stopped.q[0]) < chain.ds and stopped.f_stop > 10.0
    assert abs(stopped.q[chain.i_roll]) < abs(free.q[chain.i_roll]) - 1e-3


def one_stop_on_the_stroke(stepper) -> None:
    """Give `stepper` the head-centre stop as commit 729105f wrote it (before the per-unit
    stops): one spring ks on the head's stroke d.q beyond +-ds, its side a plain number. The
    generalised code must reduce to exactly these operations for a head without roll."""
    ks, ds, d = stepper.chain.ks, stepper.chain.ds, stepper.d
    dd = np.outer(d, d)

    def stop_terms(sigma):
        (side,) = sigma
        return (ks * dd if side else 0.0), (side * ks * ds) * d

    def stop_sides(q):
        rel = float(d @ q)
        return (1 if rel > ds else (-1 if rel < -ds else 0),)

    def stop_force(q, sigma):
        (side,) = sigma
        return -ks * (float(d @ q) - side * ds) if side else 0.0

    stepper.stop_terms, stepper.stop_sides, stepper.stop_force = stop_terms, stop_sides, stop_force


def run_without_roll(model: str, one_stop: bool = False) -> np.ndarray:
    """A head without roll driven onto both sides of its stop (frame force +-400 N every 0.2 s)."""
    p = make_fe_plant(model=model, catenary="fe:en50318", catenary_params={**SHORT, "presag": 0.03},
                      speed_kmh=300.0, overrides={"ks": 1e5, "ds": 0.01})
    assert p.chain.i_roll < 0 and len(p.stepper.stops) == 1
    if one_stop:
        one_stop_on_the_stroke(p.stepper)
    rows = [p.reset()]
    for k in range(800):
        rows.append(p.step([400.0 if (k // 200) % 2 else -400.0]))
    return np.array(rows), [n for n, _ in p.measurements].index("stop_force")


@pytest.mark.parametrize("model", ["en50318-2mass", "dsa380-3mass"])
def test_a_head_without_roll_is_unchanged_bit_for_bit(model):
    """Both code paths in one run, on this machine's numpy: the per-unit stops and the single
    stop they replaced give the same bits (a digest recorded elsewhere would pin a platform)."""
    units, i_stop = run_without_roll(model)
    single, _ = run_without_roll(model, one_stop=True)
    assert np.abs(units[:, i_stop]).max() > 100.0  # the stop did act, on both sides
    assert units[:, i_stop].min() < -100.0 < 100.0 < units[:, i_stop].max()
    assert np.array_equal(units, single)
