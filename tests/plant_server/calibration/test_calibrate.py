"""plant-server calibrate: a synthetic-truth recovery, the written parameter file, bad tables.

The truth test makes a statistics table from a KNOWN parameter set (simulated), starts the
fit from perturbed values and must recover the known ones: a broken objective, Jacobian,
normalisation or optimiser fails it. Four speeds, not three: with only 200/250/300 km/h a
second set (k1 = 2035, c2 = 67.6) matches the std to 0.2 N - the table must pin the answer.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from plant_server import cli
from plant_server.calibration.report import write_param_file, write_report
from plant_server.calibration.fit import FitParam, FitSettings, fit
from plant_server.launch import build_plant
from plant_server.models.pantograph.params import load_params
from plant_server.config.scenario import load_scenario
from plant_server.calibration.stat_table import TableError, load_table
from plant_server.calibration.steady import steady_stats
from plant_server.validation import thesis
from plant_server.validation.thesis import en50367_target
from tests.plant_server.validation.thesis_runs_kit import GROUP, remembering

ROOT = Path(__file__).resolve().parents[3]
THESIS_TABLES = ROOT / "plant_server" / "data" / "thesis_tables.toml"
CASE = dict(catenary="SYT 7.0/9.8", direction="open", preload=50.0)
SPEEDS = (200.0, 250.0, 275.0, 300.0)
TRUTH = {"k1": 2500.0, "c2": 40.0}
QUICK = dict(spans=4, skip_spans=1, dt=1e-3, substeps=1)  # short runs: the test is about the fit


def _table_text(stats, speeds=SPEEDS, **case) -> str:
    c = {**CASE, **case}
    arr = lambda key: "[" + ", ".join(repr(s[key]) for s in stats) + "]"  # noqa: E731
    return (f'[synthetic]\ncatenary = "{c["catenary"]}"\ndirection = "{c["direction"]}"\n'
            f'preload = {c["preload"]!r}\nspeed = {list(speeds)!r}\nmean = {arr("mean")}\nstd = {arr("std")}\n'
            f'max = {arr("stat_max")}\nmin = {arr("stat_min")}\n')


@pytest.fixture(scope="module")
def truth_table(tmp_path_factory):
    stats = [steady_stats(dict(model="thesis-2mass", **CASE, speed_kmh=v, actuator="none", overrides=TRUTH,
                               filter_hz=20.0, **QUICK)) for v in SPEEDS]
    path = tmp_path_factory.mktemp("truth") / "truth.toml"
    path.write_text(_table_text(stats))
    return path


def _settings(**kw) -> FitSettings:
    # start perturbed by +28 % and +75 %; 4 Sobol points, then least squares from the best
    params = (FitParam("k1", 1500.0, 4000.0, 3200.0), FitParam("c2", 10.0, 100.0, 70.0))
    base = dict(model="thesis-2mass", params=params, max_evals=40, starts=4, local_starts=1, workers=2, **QUICK)
    return FitSettings(**{**base, **kw})


@pytest.mark.processes
def test_fit_recovers_known_parameters(truth_table, tmp_path):
    table = load_table(truth_table)
    assert table.extremes_are_statistical()
    res = fit(table, _settings())
    # the tolerance: 1 % of the value (the truth gives zero residuals; a broken fit ends far off)
    assert res.fitted["k1"] == pytest.approx(TRUTH["k1"], rel=0.01)
    assert res.fitted["c2"] == pytest.approx(TRUTH["c2"], rel=0.01)
    assert res.cost < 1e-3 * res.cost_start
    assert res.evaluations <= 40 and res.stat_extremes

    # the written FILE is a parameter set that gives exactly the fitted statistics
    out = tmp_path / "fitted.toml"
    write_param_file(res, out, "plant-server calibrate ...")
    write_report(res, out.with_suffix(".md"), out, "plant-server calibrate ...")
    p = load_params(str(out))
    assert dict(p.values)["k1"] == res.fitted["k1"] and dict(p.values)["c2"] == res.fitted["c2"]
    assert dict(p.values)["m1"] == 7.2 and p.head_roll and p.aero_kind == "thesis-table"
    for v, st in zip(SPEEDS, res.stats):
        again = steady_stats(dict(model=str(out), **CASE, speed_kmh=v, actuator="none", filter_hz=20.0, **QUICK))
        assert again["std"] == st["std"] and again["mean"] == st["mean"]
    report = out.with_suffix(".md").read_text()
    assert "| k1 |" in report and "std table" in report
    # and it works as plant.model in a scenario, on the other catenary too
    sc = load_scenario(ROOT / "scenarios" / "thesis" / "syt15-closed-60N.toml", [f'plant.model="{out}"'])
    plant = build_plant(sc)
    assert plant.params.name == "fitted" and plant.chain.preload == 60.0


@pytest.mark.processes
def test_fit_is_deterministic(truth_table):
    table = load_table(truth_table)
    s = _settings(max_evals=7, starts=4, local_starts=1, spans=2)
    a, b = fit(table, s), fit(table, s)
    assert a.fitted == b.fitted and a.cost == b.cost and a.history == b.history


@pytest.mark.processes
def test_cli_writes_file_and_report(truth_table, tmp_path, capsys):
    out = tmp_path / "cli" / "fit.toml"
    rc = cli.main(["calibrate", str(truth_table), "--out", str(out), "--fit", "k1=1000:6000:3000",
                   "--max-evals", "5", "--starts", "2", "--local-starts", "1", "--spans", "2",
                   "--skip-spans", "1", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    data = tomllib.loads(out.read_text())
    assert data["calibration"]["fitted"] == ["k1"] and data["calibration"]["evaluations"] <= 5
    assert load_params(str(out)).name == "fit"
    assert "## Table vs fitted, per speed" in out.with_suffix(".md").read_text()


def test_thesis_table_extremes_are_mean_plus_minus_three_std():
    t = load_table(f"{THESIS_TABLES}#table_3_2")
    assert t.extremes_are_statistical() and t.speed == (175.0, 200.0, 225.0, 250.0, 275.0, 300.0)


def test_config_section_in_table_file(truth_table, tmp_path):
    from plant_server.commands.calibrate import settings_from
    path = tmp_path / "with_config.toml"
    path.write_text(truth_table.read_text() + '\n[calibrate]\nfit = { c1 = [0, 50] }\nmax_evals = 9\n')
    args = cli.build_parser().parse_args(["calibrate", str(path), "--out", str(tmp_path / "x.toml"),
                                          "--max-evals", "11"])
    s = settings_from(args, load_table(path))
    assert [(p.name, p.lo, p.hi, p.start) for p in s.params] == [("c1", 0.0, 50.0, 10.0)]
    assert s.max_evals == 11  # the command line wins


def test_default_parameters_are_the_physical_ones():
    from plant_server.calibration.fit import default_fit_params
    table = load_table(f"{THESIS_TABLES}#table_3_2")
    got = {p.name: (p.lo, p.hi, p.start) for p in default_fit_params("thesis-2mass", table=table)}
    # the catenary's transferable rules; starts = the data's values
    assert got == {"catenary.damping_factor": (0.25, 1.7, 1.0), "catenary.presag_design_force": (0.0, 150.0, 100.0)}
    # no catenary rule to fit on the analytic catenary: the frame damper
    assert {p.name for p in default_fit_params("thesis-2mass")} == {"c2"}


GOOD = ('catenary = "SYT 7.0/9.8"\ndirection = "open"\npreload = 50.0\nspeed = [200, 250]\n'
        'mean = [77.6, 96.5]\nstd = [15.0, 20.8]\nmax = [122.6, 158.9]\nmin = [32.6, 34.1]\n')


@pytest.mark.parametrize("text, key", [
    (GOOD.replace("std = [15.0, 20.8]\n", ""), "std: missing"),
    (GOOD.replace("std = [15.0, 20.8]", "std = [15.0]"), "arrays of different lengths"),
    (GOOD.replace('"SYT 7.0/9.8"', '"SYT 9/9"'), "catenary: unknown catenary 'SYT 9/9'"),
    (GOOD.replace('"open"', '"sideways"'), "direction: 'sideways'"),
    (GOOD.replace("preload = 50.0", 'preload = "fifty"'), "preload: expected a positive number"),
    (GOOD.replace("mean = [77.6, 96.5]", 'mean = [77.6, "x"]'), "mean: expected finite numbers"),
    (GOOD.replace("speed = [200, 250]", "speed = [250, 200]"), "speed: speeds must be positive and increase"),
    (GOOD + "stdev = [1, 2]\n", "stdev: unknown key"),
    ("[a]\n" + GOOD + "[b]\n" + GOOD, "holds 2 statistics tables (a, b)"),
    ("not toml = = ", "not valid TOML"),
])
def test_bad_table_exits_2_naming_the_key(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    rc = cli.main(["calibrate", str(path), "--out", str(tmp_path / "x.toml")])
    err = capsys.readouterr().err
    assert rc == 2
    assert key in err
    assert not (tmp_path / "x.toml").exists()


def test_bad_table_names_the_table_path(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text("[table_x]\n" + GOOD.replace("min = [32.6, 34.1]\n", ""))
    with pytest.raises(TableError, match=r"table_x\.min: missing"):
        load_table(path)
    with pytest.raises(TableError, match="no such table"):
        load_table(f"{path}#nope")
    with pytest.raises(TableError, match="file not found"):
        load_table(tmp_path / "absent.toml")


@pytest.mark.parametrize("flags, msg", [
    (["--fit", "kk=1:2"], "not a parameter of 'thesis-2mass'"),
    (["--fit", "k1=5:2"], "lo < hi"),
    (["--fit", "k1=1000"], "expected k1=LO:HI"),
    (["--fit", "m1=-1:5"], "out of range"),
    (["--fit", "preload=40:60"], "preload is the table's"),
    (["--weight", "mean=1"], "weights.mean"),
])
def test_bad_options_exit_2(tmp_path, capsys, flags, msg):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    rc = cli.main(["calibrate", str(path), "--out", str(tmp_path / "x.toml"), *flags])
    assert rc == 2
    assert msg in capsys.readouterr().err


def test_en50367_target_is_continuous_at_200():
    assert en50367_target(200.0) == pytest.approx(108.8)
    assert en50367_target(200.0 + 1e-9) == pytest.approx(108.8, abs=1e-3)
    assert en50367_target(300.0) == pytest.approx(157.3)
    assert math.isclose(en50367_target(0.0), 90.0)


@pytest.mark.slow
@pytest.mark.processes  # validate's process pool
@GROUP
def test_validation_doc_is_generated_and_current(tmp_path, monkeypatch):
    """docs/validation.md is what `plant-server validate` writes (never hand-edited). Its runs
    are remembered for the spectrum tests, which ask for some of them (thesis_runs_kit.py)."""
    monkeypatch.setattr(thesis, "simulate_many", remembering(thesis.simulate_many))
    out = tmp_path / "validation.md"
    assert cli.main(["validate", "--out", str(out), "--quiet"]) == 0
    committed = (ROOT / "docs" / "validation.md").read_text()
    fresh = out.read_text().replace(f" --out {out.resolve().as_posix()}", "")
    assert fresh == committed
    assert (tmp_path / "img" / "validation_std.png").stat().st_size > 10_000
