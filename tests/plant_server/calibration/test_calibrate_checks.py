"""plant-server calibrate: catenary rules as fit parameters, a fit on a bound, the
leave-speeds-out check and the plausibility checks (tiny budgets: these tests are about the
plumbing and the report; the shipped fit itself is checked by the slow test at the end).
"""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest

from plant_server import cli
from plant_server.calibration.checks import eigenmodes, split_speeds
from plant_server.calibration.fit import run_cases
from plant_server.calibration.settings import FitSettings
from plant_server.calibration.stat_table import load_table
from plant_server.calibration.steady import steady_stats
from plant_server.models.catenary import wire_impedance
from plant_server.models.fe.static import load_catenary_params
from plant_server.models.pantograph.params import load_params
from plant_server.plants.lumped import make_plant

ROOT = Path(__file__).resolve().parents[3]
TABLE = f"{ROOT / 'plant_server' / 'data' / 'thesis_tables.toml'}#table_3_2"
SHIPPED = ROOT / "plant_server" / "data" / "thesis-2mass-calibrated.toml"
QUICK = ["--spans", "2", "--skip-spans", "1", "--quiet"]
CASE = dict(catenary="SYT 7.0/9.8", direction="open", preload=50.0, actuator="none", filter_hz=20.0)


def _impedance(name: str) -> float:
    p = load_catenary_params(name)
    return wire_impedance(p["contact_tension"], p["contact_mass"])


def test_catenary_fit_values_reach_the_runs():
    table = load_table(TABLE)
    s = FitSettings(overrides={"catenary.presag_design_force": 80.0})
    (case,) = run_cases(table, s, {"catenary.damping_factor": 0.5, "c2": 60.0}, speeds=[250.0])
    assert case["catenary_params"] == {"presag_design_force": 80.0, "damping_factor": 0.5}
    assert case["overrides"] == {"c2": 60.0}
    plant = make_plant(**{k: v for k, v in case.items() if k not in ("spans", "skip_spans", "filter_hz")})
    assert plant.catenary.damping == pytest.approx(0.5 * _impedance("SYT 7.0/9.8"), rel=1e-12)
    assert plant.catenary.presag_design_force == 80.0


def test_fitted_catenary_rules_go_into_the_file_and_reproduce_the_fit(tmp_path):
    out = tmp_path / "fit.toml"
    rc = cli.main(["calibrate", TABLE, "--out", str(out), "--fit", "catenary.damping_factor=0.25:1.7:0.8",
                   "--fit", "c2=20:150", "--max-evals", "2", "--starts", "1", "--local-starts", "0",
                   "--no-holdout", "--workers", "1", *QUICK])
    assert rc == 0
    data = tomllib.loads(out.read_text())
    cal = data["calibration"]
    assert cal["fitted"] == ["catenary.damping_factor", "c2"]
    assert set(data["catenary"]) == {"damping_factor"}  # the rule fitted; the catenary's own pre-sag rule stays
    factor = data["catenary"]["damping_factor"]
    assert 0.25 <= factor <= 1.7 and "catenary.damping_factor" in cal["bounds"]
    # plant.model = FILE alone gives the fitted runs (the [catenary] rules are applied), on both catenaries
    for v, std in zip(cal["speed"][:2], cal["std"][:2]):
        again = steady_stats(dict(model=str(out), **CASE, speed_kmh=v, spans=2, skip_spans=1))
        assert again["std"] == std
    p = make_plant(model=str(out), catenary="SYT 15/15", speed_kmh=250.0, actuator="none")
    assert p.catenary.damping == pytest.approx(factor * _impedance("SYT 15/15"), rel=1e-12)
    # a scenario's catenary_params still win
    p = make_plant(model=str(out), catenary="SYT 15/15", catenary_params={"damping": 10.0}, speed_kmh=250.0,
                   actuator="none")
    assert p.catenary.damping == 10.0


@pytest.mark.parametrize("flags, msg", [
    (["--fit", "catenary.tension=1:2"], "not a catenary rule"),
    (["--fit", "catenary.damping=0:300", "--fit", "catenary.damping_factor=0.5:1"], "say one thing two ways"),
    (["--fit", "catenary.damping_factor=-1:1"], "damping_factor must be a number >= 0"),
    (["--holdout", "180"], "180 km/h is not a speed of the table"),
    (["--holdout", "175,200,225,250,275,300"], "one to hold out"),
])
def test_bad_catenary_options_exit_2(tmp_path, capsys, flags, msg):
    rc = cli.main(["calibrate", TABLE, "--out", str(tmp_path / "x.toml"), *flags, "--quiet"])
    assert rc == 2
    assert msg in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()


def test_a_fit_on_a_bound_exits_3_unless_allowed(tmp_path, capsys):
    # one set, the start, placed on the lower bound: the fit ends there
    flags = ["--fit", "c2=40:150:40", "--max-evals", "1", "--starts", "0", "--local-starts", "0", "--no-holdout",
             "--workers", "1", *QUICK]
    out = tmp_path / "a.toml"
    assert cli.main(["calibrate", TABLE, "--out", str(out), *flags]) == 3
    err = capsys.readouterr().err
    assert "c2 = 40 on its lower bound 40" in err and "--allow-bounds" in err and "--override" in err
    assert out.exists() and "on a bound" in out.with_suffix(".md").read_text()  # written anyway
    assert tomllib.loads(out.read_text())["calibration"]["at_bounds"] == ["c2"]
    out = tmp_path / "b.toml"
    assert cli.main(["calibrate", TABLE, "--out", str(out), *flags, "--allow-bounds"]) == 0
    assert "--allow-bounds" in out.read_text().splitlines()[2]  # the regeneration command says so
    assert "## Bounds: the fit ends on a bound" in out.with_suffix(".md").read_text()


def test_report_has_leave_out_and_plausibility(tmp_path):
    out = tmp_path / "fit.toml"
    rc = cli.main(["calibrate", TABLE, "--out", str(out), "--fit", "catenary.presag_design_force=0:150",
                   "--max-evals", "2", "--starts", "1", "--local-starts", "0", "--holdout", "175,250,300",
                   "--workers", "1", *QUICK])
    assert rc == 0
    report = out.with_suffix(".md").read_text()
    assert "## Leave speeds out" in report and "## Plausibility" in report
    rows = re.findall(r"^\| (200|225|275) \| ([\d.]+) \| \*\*([\d.]+)\*\* \| ([+-][\d.]+) \| ([+-][\d.]+) \|$", report,
                      re.M)
    assert [r[0] for r in rows] == ["200", "225", "275"]
    for _, table_std, pred, err, rel in rows:  # the error columns are the difference, in N and in %
        assert float(err) == pytest.approx(float(pred) - float(table_std), abs=0.011)
        assert float(rel) == pytest.approx(100 * (float(pred) / float(table_std) - 1), abs=0.1)
    assert "Held-out: RMS relative error" in report
    assert "largest |roll|" in report and "margin before a stop" in report and "stops engaged" in report
    assert "| pantograph-catenary |" in report and "| head roll |" in report and "span-passing band" in report
    hold = tomllib.loads(out.read_text())["calibration"]["holdout"]
    assert hold["fit_speeds"] == [175.0, 250.0, 300.0] and hold["held"] == [200.0, 225.0, 275.0]
    assert len(hold["std_predicted"]) == 3 and len(hold["std_fitted"]) == 3


def test_split_speeds_default_is_every_other():
    t = load_table(TABLE)
    assert split_speeds(t) == ((175.0, 225.0, 275.0), (200.0, 250.0, 300.0))


def test_run_records_roll_and_stroke():
    st = steady_stats(dict(model="thesis-2mass", **CASE, speed_kmh=300.0, spans=2, skip_spans=1))
    assert 0.0 < st["roll_max_deg"] < 10.0
    assert st["stroke_margin"] == pytest.approx(0.04 - st["stroke_max"])
    assert st["stop_pct"] == 0.0 and st["stroke_margin"] > 0.0


def test_eigenmodes_against_analytic_values():
    """Without stagger the roll decouples: f = sqrt(k1 b^2 / j1) / 2 pi, zeta = c1 b^2 / (2 sqrt(k1 b^2 j1));
    with a 1-body chain on a spring the single mode is sqrt(k/m) / 2 pi."""
    p = load_params("thesis-2mass")
    v = dict(p.values)
    plant = make_plant(model="thesis-2mass", catenary="SYT 7.0/9.8", speed_kmh=250.0, actuator="none",
                       direction="open", preload=50.0)
    modes = {m["what"]: m for m in eigenmodes(plant.chain)}
    k_roll, c_roll = v["k1"] * v["b"] ** 2, v["c1"] * v["b"] ** 2
    assert modes["head roll"]["f_hz"] == pytest.approx(math.sqrt(k_roll / v["j1"]) / (2 * math.pi), rel=1e-9)
    assert modes["head roll"]["zeta"] == pytest.approx(c_roll / (2 * math.sqrt(k_roll * v["j1"])), rel=1e-9)
    assert set(modes) == {"pantograph-catenary", "head on its suspension", "head roll"}
    low = modes["pantograph-catenary"]
    assert 0.8 < low["f_hz"] < 1.6 and 0.0 < low["zeta"] < 1.0  # ~1 Hz: frame + head on the catenary


@pytest.mark.slow
def test_shipped_calibrated_set_reproduces_its_report():
    """The shipped set gives the std its file and report record (tight: the runs are deterministic),
    and the claims made for it hold: Table 3.2 within 5 % RMS, nothing on a bound, held-out within 8 %."""
    data = tomllib.loads(SHIPPED.read_text())
    cal = data["calibration"]
    report = (ROOT / "docs" / "thesis-2mass-calibrated.md").read_text()
    table = load_table(TABLE)
    for v, std in zip(cal["speed"], cal["std"]):
        st = steady_stats(dict(model=str(SHIPPED), **CASE, speed_kmh=v, spans=cal["spans"],
                               skip_spans=cal["skip_spans"], dt=cal["dt"], substeps=cal["substeps"]))
        assert st["std"] == pytest.approx(std, rel=1e-9, abs=1e-9)
        assert f"| **{std:.2f}** |" in report
    rel = [s / t - 1 for s, t in zip(cal["std"], table.std)]
    assert math.sqrt(sum(e * e for e in rel) / len(rel)) <= 0.05
    assert cal["at_bounds"] == [] and cal["holdout"]["at_bounds"] == []
    hold = cal["holdout"]
    assert all(abs(p / t - 1) <= 0.08 for p, t in zip(hold["std_predicted"], hold["std_table"]))
