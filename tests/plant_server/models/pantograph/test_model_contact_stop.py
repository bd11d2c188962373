"""Unilateral contact and the head-stroke stop, checked against the equations of motion
of the EN 50318 pantograph written here from its parameter values:

  head:  m1 az_head  = F_static - F_c - k1 r - c1 r' + F_stop (+ u at the head)
  frame: m2 az_frame = -k2 z_frame - c2 vz_frame + k1 r + c1 r' - F_stop (+ u at the frame)

with r = z_head - z_frame (deviations from the static equilibrium, where the suspension
carries the static uplift F_static = 120 N)."""

import math

import numpy as np
import pytest

from plant_server.models.pantograph.chain import stop_force
from plant_server.plants.lumped import make_plant

M1, K1, C1, M2, K2, C2, F_STATIC = 7.2, 4200.0, 10.0, 15.0, 50.0, 90.0, 120.0


def run(plant, steps, u=lambda k: 0.0):
    names = [n for n, _ in plant.measurements]
    rows = [plant.reset()] + [plant.step([u(k)]) for k in range(steps)]
    return {n: np.array(c) for n, c in zip(names, zip(*rows))}


def runs_of(mask):
    """(start, length) of the runs of True."""
    edges = np.diff(np.r_[0, mask.astype(int), 0])
    starts, ends = np.where(edges == 1)[0], np.where(edges == -1)[0]
    return list(zip(starts, ends - starts))


def test_contact_loss_is_a_real_state():
    # soft preload, deep pre-sag, near the frame resonance: the head leaves the wire
    plant = make_plant(model="en50318-2mass", catenary_params={"alpha": 0.3, "presag": 0.05},
                       preload=40.0, speed_kmh=320.0)
    y = run(plant, 10000)
    fc, contact = y["contact_force"], y["in_contact"]
    assert np.all(fc >= 0.0)
    assert np.array_equal(contact == 1.0, fc > 0.0)
    lost = runs_of(contact == 0.0)
    assert len(lost) >= 3 and max(n for _, n in lost) >= 10  # several losses, one of >= 10 ms
    start, length = max(lost, key=lambda run: run[1])
    assert np.all(fc[start : start + length] == 0.0)
    assert np.any(contact[start + length :] == 1.0)  # contact regained
    assert 0.01 < 1.0 - contact.mean() < 0.5
    # in free flight the head obeys its suspension alone: m1 a = F_static - k1 r - c1 r'
    # (the preload here is 40 N)
    free = contact == 0.0
    r = y["z_head"] - y["z_frame"]
    rr = y["vz_head"] - y["vz_frame"]
    assert M1 * y["az_head"][free] == pytest.approx(40.0 - K1 * r[free] - C1 * rr[free], rel=1e-9, abs=1e-9)


def test_stop_engages_only_beyond_its_free_stroke():
    ks, ds = 1.0e5, 0.015
    plant = make_plant(model="en50318-2mass", overrides={"ks": ks, "ds": ds}, actuator="head", speed_kmh=100.0)
    u = lambda k: 800.0 * math.sin(2 * math.pi * k * 1e-3)  # 1 Hz push/pull on the head
    y = run(plant, 4000, u)
    r = y["z_head"] - y["z_frame"]
    inside = np.abs(r) <= ds
    assert np.all(y["stop_force"][inside] == 0.0)
    above, below = r > ds, r < -ds
    assert above.sum() > 50 and below.sum() > 50 and inside.sum() > 50  # both ends and the free stroke
    assert y["stop_force"][above] == pytest.approx(-ks * (r[above] - ds), rel=1e-9)
    assert y["stop_force"][below] == pytest.approx(-ks * (r[below] + ds), rel=1e-9)
    # and it acts between head and frame as the equations of motion say
    rr = y["vz_head"] - y["vz_frame"]
    uu = y["control_force"]
    head = F_STATIC - y["contact_force"] - K1 * r - C1 * rr + y["stop_force"] + uu
    frame = -K2 * y["z_frame"] - C2 * y["vz_frame"] + K1 * r + C1 * rr - y["stop_force"]
    assert M1 * y["az_head"] == pytest.approx(head, rel=1e-9, abs=1e-7)
    assert M2 * y["az_frame"] == pytest.approx(frame, rel=1e-9, abs=1e-7)


def test_stop_force_function():
    assert stop_force(0.039, 1e5, 0.04) == 0.0
    assert stop_force(-0.04, 1e5, 0.04) == 0.0
    assert stop_force(0.05, 1e5, 0.04) == pytest.approx(-1000.0)
    assert stop_force(-0.05, 1e5, 0.04) == pytest.approx(1000.0)


def test_accelerations_are_what_an_accelerometer_reads():
    # az at step k against the central difference of vz around it: O(dt^2). The control
    # is constant here: az_k is taken with the control held over the step that ended at k.
    # No stagger: its kinks at the supports would kink the acceleration.
    plant = make_plant(model="thesis-2mass", speed_kmh=250.0, preload=60.0, catenary_params={"zigzag": 0.0},
                       actuator_params={"bandwidth_hz": float("inf")})  # the force constant, unfiltered
    y = run(plant, 3000, u=lambda k: 50.0)
    for body in ("frame", "head"):
        v, a = y[f"vz_{body}"], y[f"az_{body}"]
        central = (v[2:] - v[:-2]) / (2 * plant.dt)
        # (central difference error ~ (omega dt)^2 / 6 ~ 2e-4 relative; az taken at the start of
        # the step instead would be off by dt * jerk ~ 3e-2 relative)
        assert np.max(np.abs(central - a[1:-1])) < 1e-3 * np.max(np.abs(a))
