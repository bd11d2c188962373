"""The scenario files: every one loads; the thesis cases are long enough for the EN 50317
window; one thesis case runs end to end (memory transport) and meets the static-equilibrium
truth; the speed-profile case gives its steady periods."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from plant_server.launch import run_scenario
from plant_server.models.aero import make_aero
from plant_server.models.catenary import catenary_from_name
from plant_server.config.scenario import load_scenario
from plant_server.calibration.steady import steady_stats
from plant_server.results.trace import read_trace
from plant_server.validation.thesis import scenario_case

ROOT = Path(__file__).resolve().parents[3]


def _is_study(path: Path) -> bool:
    """A study file ([study] + base sections, run by `plant-server study`) is not a scenario."""
    return "study" in tomllib.loads(path.read_text())


ALL = sorted(p for p in (ROOT / "scenarios").rglob("*.toml") if not _is_study(p))
THESIS = ROOT / "scenarios" / "thesis"
STEADY = sorted(p for p in THESIS.glob("*.toml") if p.stem != "speed-profile")
EXPECTED = {"syt7-open-50N": ("SYT 7.0/9.8", "open", 50.0), "syt7-closed-50N": ("SYT 7.0/9.8", "closed", 50.0),
            "syt15-closed-60N": ("SYT 15/15", "closed", 60.0), "syt15-open-60N": ("SYT 15/15", "open", 60.0)}


def test_there_are_scenarios():
    assert len(ALL) >= 7
    assert {p.stem for p in STEADY} == set(EXPECTED)
    assert (THESIS / "speed-profile.toml").is_file()


@pytest.mark.parametrize("path", ALL, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_scenario_loads(path):
    sc = load_scenario(path)
    assert sc.n_steps > 0


@pytest.mark.parametrize("path", STEADY, ids=lambda p: p.stem)
def test_thesis_case_is_the_thesis_case_and_long_enough(path):
    sc = load_scenario(path)
    catenary, direction, preload = EXPECTED[path.stem]
    p = sc.plant
    assert (p.model, p.catenary, p.direction, p.preload) == ("thesis-2mass", catenary, direction, preload)
    assert p.actuator in ("none", "frame") and sc.controller.name == "passive"
    assert sc.run.distance is not None, "a distance, so that --set plant.speed=... sweeps keep the window"
    span = catenary_from_name(catenary).span
    skip = sc.analysis.skip_spans
    assert skip == 2 and sc.analysis.filter_hz == 20.0
    for v in (175.0, 250.0, 300.0):  # rows k = 0..n-1 cover x = 0 .. (n-1) v dt
        swept = load_scenario(path, [f"plant.speed={v}"])
        covered = (swept.n_steps - 1) * swept.run.dt * v / 3.6
        assert math.floor(covered / span) - 2 * skip >= 6


@pytest.mark.processes
def test_one_thesis_case_end_to_end_meets_static_equilibrium(tmp_path):
    """SYT 7.0/9.8, open knee, 50 N at 250 km/h through run_scenario (memory transport): the mean
    contact force is what the pantograph's static balance says, preload + aerodynamic uplift
    + what the roof spring k2 adds for the frame's mean height (the pre-sagged wire holds the
    frame lower on average), without loss of contact; and the in-process runner behind
    docs/validation.md gives the same statistics."""
    path = THESIS / "syt7-open-50N.toml"
    sc = load_scenario(path)
    res = run_scenario(sc, out_dir=tmp_path / "run", transport="memory", plots=False)
    assert res.ok, res.error
    cf = res.summary["contact_force"]
    truth = sc.plant.preload + make_aero("thesis-table", "open")(sc.plant.speed / 3.6)
    assert truth == pytest.approx(96.48)
    # over whole spans the accelerations average out: mean F_c = F0 - k2 mean(z_frame) - c2 mean(vz_frame)
    tr = read_trace(tmp_path / "run" / "trace.csv", ["x", "contact_force", "z_frame", "vz_frame"])
    w = res.summary["window"]
    sel = (tr["x"] >= w["x_start"]) & (tr["x"] < w["x_end"])
    k2, c2 = 50.0, 90.0  # [thesis-2mass]
    balance = truth - k2 * tr["z_frame"][sel].mean() - c2 * tr["vz_frame"][sel].mean()
    assert tr["contact_force"][sel].mean() == pytest.approx(balance, rel=2e-3)
    assert cf["mean"] == pytest.approx(balance, rel=2e-3)  # the 20 Hz filter keeps the mean
    assert abs(cf["mean"] - truth) < 0.03 * truth  # and the roof spring's share is small
    assert cf["loss_pct"] == 0.0
    assert res.summary["window"]["spans"] == 8 and not res.summary["window"]["reduced"]
    mine = steady_stats(scenario_case("syt7-open-50N", []))
    for key in ("mean", "std", "max", "min", "loss_pct"):
        assert mine[key] == pytest.approx(cf[key], rel=1e-12, abs=1e-12), key


@pytest.mark.processes
def test_speed_profile_reports_its_steady_periods(tmp_path):
    """The speed-profile case, shortened to two steady speeds with a ramp between: summary.json
    lists one period per steady speed with its statistics."""
    sets = ["plant.speed_profile=[[0.0, 175.0], [7.0, 175.0], [10.0, 200.0], [17.0, 200.0]]", "run.duration=17.0"]
    sc = load_scenario(THESIS / "speed-profile.toml", sets)
    res = run_scenario(sc, out_dir=tmp_path / "run", transport="memory", plots=False)
    assert res.ok, res.error
    periods = res.summary["periods"]
    assert [round(p["speed_kmh"]) for p in periods] == [175, 200]
    for p, v in zip(periods, (175.0, 200.0)):
        assert p["duration_s"] >= 5.0
        truth = sc.plant.preload + make_aero("thesis-table", "open")(v / 3.6)
        assert p["mean"] == pytest.approx(truth, rel=0.03)
        assert p["std"] > 0 and p["loss_pct"] == 0.0


def test_full_speed_profile_has_six_periods():
    sc = load_scenario(THESIS / "speed-profile.toml")
    pts = sc.plant.speed_profile
    steady = [(a, b) for a, b in zip(pts, pts[1:]) if a[1] == b[1]]
    assert [a[1] for a, _ in steady] == [175.0, 200.0, 225.0, 250.0, 275.0, 300.0]
    assert all(b[0] - a[0] >= 15.0 for a, b in steady)
    ramps = [(b[1] - a[1]) / 3.6 / (b[0] - a[0]) for a, b in zip(pts, pts[1:]) if a[1] != b[1]]
    assert all(0.05 < acc <= 0.6 for acc in ramps)  # ramps are not mistaken for steady periods
