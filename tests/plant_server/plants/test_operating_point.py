"""The operating point the plants describe (linear_model.operating_point.state) against an
independent computation: the lumped 2-mass statics solved by hand, and the FE plant's own
static state at the same positions."""
import numpy as np
import pytest
from scipy.optimize import brentq

from plant_server.models.catenary import stagger
from plant_server.plants.fe import make_fe_plant
from plant_server.plants.lumped import make_plant


def test_lumped_two_mass_point_is_the_mean_static_equilibrium_along_the_wire():
    p = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="air-spring")
    c, cat = p.chain, p.catenary
    k1, k2 = c.stiffness
    F0, kc = c.f_static, c.k_contact
    # the frame on the roof spring k1, the head on k2, the head's roll k_roll, the contact in series:
    # F = F0 - k1 z_f,  z_h = z_f (1 + k1/k2),  roll = -F y / k_roll,
    # F = k_s(x) (z_h + y roll - w(x) + F0 / k_s(k_mean)) -- the frame's height z_f from a root-find
    def frame(x):
        k, w, y = cat.at(x)
        ks = k * kc / (k + kc)
        def gap(zf):
            f = F0 - k1 * zf
            return ks * (zf * (1 + k1 / k2) - y * y * f / c.k_roll - w + F0 / c.k_series_mean) - f
        return brentq(gap, -1.0, 1.0, xtol=1e-15)
    xs = np.linspace(0.0, 2 * cat.span, 2001)  # two spans: the stagger alternates
    zf = np.array([frame(x) for x in xs])
    mean_zf = np.trapezoid(zf, xs) / xs[-1]
    roll = np.array([-(F0 - k1 * z) * cat.at(x)[2] / c.k_roll for z, x in zip(zf, xs)])
    for key in ("linear_model", "linear_with_actuator"):
        state = p.describe()[key]["operating_point"]["state"]
        assert set(state) == {"z_frame", "z_head", "roll"}
        assert state["z_frame"] == pytest.approx(mean_zf, abs=2e-5)
        assert state["z_head"] == pytest.approx(mean_zf * (1 + k1 / k2), abs=2e-5)
        assert state["roll"] == pytest.approx(np.trapezoid(roll, xs) / xs[-1], abs=1e-7)
    assert abs(mean_zf) > 5e-3  # far from the linear model's origin: the pre-sag's 12 mm


def test_fe_point_is_the_mean_of_the_plants_own_static_states_over_the_central_span():
    kw = dict(model="thesis-2mass", catenary="fe:SYT 15/15", speed_kmh=250.0, actuator="frame",
              catenary_params={"spans": 4})
    p = make_fe_plant(**kw)
    state = p.describe()["linear_model"]["operating_point"]["state"]
    span, zigzag = p.model.mesh.span, float(p.model.p["zigzag"])
    names = [n for n, _ in p.measurements]
    xs = span + (np.arange(16) + 0.5) * 2 * span / 16  # the two spans about the middle: the roll's period
    ys = np.array([make_fe_plant(**kw, x0=float(x)).reset() for x in xs])
    # at rest the contact point on the strip (z_head + y roll) presses into the wire, whose height the
    # plant measures, by what the contact spring carries beyond F0 (its 0 compresses it by F0 / k_c)
    col = {n: ys[:, names.index(n)] for n in ("z_head", "roll", "stagger", "wire_height", "contact_force")}
    excess = (col["contact_force"] - p.chain.f_static) / p.chain.k_contact
    assert np.allclose(col["z_head"] + col["stagger"] * col["roll"] - col["wire_height"], excess, rtol=0, atol=1e-9)
    assert state["z_head"] == pytest.approx(ys[:, names.index("z_head")].mean(), abs=3e-4)
    assert state["z_frame"] == pytest.approx(ys[:, names.index("z_frame")].mean(), abs=3e-4)
    assert 0.02 < state["z_head"] < 0.06  # 38 mm above the FE coordinates' 0 (a wire of height 0)
    assert abs(stagger(xs[0], span, zigzag)[0]) > 0  # the points meet the stagger
