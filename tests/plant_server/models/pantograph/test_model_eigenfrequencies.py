"""Eigenfrequencies of the undamped pantograph on a constant catenary spring: from a
simulated free response (FFT peaks) against scipy.linalg.eig of mass and stiffness
matrices written here by hand from the parameter values (not from the model code), and
against the closed form of the 2x2 problem."""

import math

import numpy as np
import pytest
import scipy.linalg

from plant_server.plants.lumped import make_plant

K_CONTACT = 50000.0
K0 = 2000.0
K_SER = K0 * K_CONTACT / (K0 + K_CONTACT)  # catenary spring in series with the contact spring
FLAT = {"alpha": 0.0, "zigzag": 0.0}  # constant stiffness, no stagger


def hand_frequencies(M, K):
    lam = scipy.linalg.eig(np.array(K, float), np.array(M, float), right=False)
    return np.sort(np.sqrt(lam.real)) / (2 * math.pi)


def peak_frequencies(signals, dt, n_peaks):
    """The n_peaks strongest spectral peaks (Hann window, 8x zero padding, parabolic
    interpolation of the log magnitude), summed over normalised signals."""
    n = len(signals[0])
    nfft = 8 * n
    total = 0.0
    for sig in signals:
        spec = np.abs(np.fft.rfft((sig - sig.mean()) * np.hanning(n), nfft))
        total = total + spec / spec.max()
    idx = np.where((total[1:-1] > total[:-2]) & (total[1:-1] >= total[2:]))[0] + 1
    idx = idx[np.argsort(total[idx])[-n_peaks:]]
    freqs = []
    for i in idx:
        a, b, c = np.log(total[i - 1 : i + 2])
        freqs.append((i + 0.5 * (a - c) / (a - 2 * b + c)) / (nfft * dt))
    return np.sort(freqs)


def free_response(plant, kicks, seconds=40.0):
    """Kick the state away from equilibrium (dict name -> offset), run with u = 0."""
    plant.reset()
    names = list(plant.chain.state_names)
    state = list(plant.state)
    for name, offset in kicks.items():
        state[names.index(name)] += offset
    plant.state = state
    meas = [n for n, _ in plant.measurements]
    rows = [plant.step([0.0]) for _ in range(int(seconds / plant.dt))]
    cols = {n: np.array(c) for n, c in zip(meas, zip(*rows))}
    assert np.all(cols["in_contact"] == 1.0) and np.all(cols["stop_force"] == 0.0)
    return cols


def test_en50318_two_mass():
    m1, k1, m2, k2 = 7.2, 4200.0, 15.0, 50.0  # pantographs.toml [en50318-2mass]
    M = [[m2, 0], [0, m1]]
    K = [[k2 + k1, -k1], [-k1, k1 + K_SER]]
    expected = hand_frequencies(M, K)
    # hand-derived closed form of the 2x2 problem
    a, d, bc = (k1 + k2) / m2, (k1 + K_SER) / m1, k1 * k1 / (m1 * m2)
    root = math.sqrt(((a - d) / 2) ** 2 + bc)
    closed = np.sqrt([(a + d) / 2 - root, (a + d) / 2 + root]) / (2 * math.pi)
    assert expected == pytest.approx(closed, rel=1e-12)

    plant = make_plant(model="en50318-2mass", catenary_params=FLAT, speed_kmh=200.0,
                       overrides={"c1": 0.0, "c2": 0.0})
    y = free_response(plant, {"z_head": 3e-3, "z_frame": -2e-3})
    found = peak_frequencies([y["z_head"], y["z_frame"]], plant.dt, 2)
    assert found == pytest.approx(expected, rel=5e-3)
    assert found == pytest.approx(closed, rel=5e-3)


def test_thesis_two_mass_with_roll():
    m1, k1, m2, k2, j1, b = 7.2, 4200.0, 15.0, 50.0, 1.0, 0.6  # [thesis-2mass]
    M = np.diag([m2, m1, j1])
    K = [[k2 + k1, -k1, 0], [-k1, k1 + K_SER, 0], [0, 0, k1 * b * b]]  # roll: two units k1/2 at +-b
    expected = hand_frequencies(M, K)
    plant = make_plant(model="thesis-2mass", catenary_params=FLAT, speed_kmh=200.0,
                       overrides={"c1": 0.0, "c2": 0.0})
    y = free_response(plant, {"z_head": 3e-3, "roll": 0.01})
    found = peak_frequencies([y["z_head"], y["z_frame"], y["roll"]], plant.dt, 3)
    assert found == pytest.approx(expected, rel=5e-3)


def test_dsa380_three_mass():
    m_head, m_up, m_low = 7.12, 6.0, 5.8  # [dsa380-3mass], k head-upper, upper-lower, lower-roof
    k_hu, k_ul, k_lr = 9430.0, 14100.0, 0.1
    M = np.diag([m_low, m_up, m_head])
    K = [[k_lr + k_ul, -k_ul, 0], [-k_ul, k_ul + k_hu, -k_hu], [0, -k_hu, k_hu + K_SER]]
    expected = hand_frequencies(M, K)
    plant = make_plant(model="dsa380-3mass", catenary_params=FLAT, speed_kmh=200.0, overrides={"c3": 0.0})
    y = free_response(plant, {"z_head": 3e-3, "z_upper": -2e-3, "z_lower": 1e-3}, seconds=30.0)
    found = peak_frequencies([y["z_head"], y["z_upper"], y["z_lower"]], plant.dt, 3)
    assert found == pytest.approx(expected, rel=5e-3)


def test_thesis_three_mass_lowest_is_0p80_hz_in_a_free_response():
    plant = make_plant(model="thesis-3mass", catenary_params=FLAT, speed_kmh=200.0, preload=60.0,
                       overrides={"c1": 0.0, "c2": 0.0, "contact_damping": 0.0, "c_c": 0.0})
    m_c = plant.describe()["modal_catenary"]["m_c"]
    m1, k1, m2, k2, j1, b = 7.2, 4200.0, 15.0, 50.0, 1.0, 0.3
    # frame, head, roll, modal mass: head - m_c through the contact spring in series with the
    # wire's local stiffness k_w (the analytic catenary's default 5 k0), m_c - ground through
    # the rest of k0, k_g = k0 k_w / (k_w - k0), so that k_g in series with k_w is k0
    k_w = 5.0 * K0
    k_link = K_CONTACT * k_w / (K_CONTACT + k_w)
    k_g = K0 * k_w / (k_w - K0)
    M = np.diag([m2, m1, j1, m_c])
    K = [[k2 + k1, -k1, 0, 0], [-k1, k1 + k_link, 0, -k_link], [0, 0, k1 * b * b, 0],
         [0, -k_link, 0, k_link + k_g]]
    expected = hand_frequencies(M, K)
    assert expected[0] == pytest.approx(0.80, rel=1e-9)
    # all three together (the contact spring alone carries only F0 / k_c = 2 mm static penetration)
    y = free_response(plant, {"z_head": 2e-3, "z_frame": 3e-3, "z_cat": 2e-3, "roll": 0.01})
    found = peak_frequencies([y["z_frame"], y["z_cat"], y["roll"]], plant.dt, 2)
    assert found[0] == pytest.approx(0.80, rel=5e-3)
