"""The memo that lets the doc test and the spectrum tests share validate's runs
(thesis_runs_kit.py): a run is made once per process, a case is known by all its keywords,
and what a test gets is its own copy."""
from plant_server.calibration.steady import simulate_many, steady_stats
from tests.plant_server.validation import thesis_runs_kit as kit

SHORT = dict(model="thesis-2mass", catenary="SYT 7.0/9.8", direction="open", preload=50.0, actuator="none",
             spans=2, skip_spans=1, filter_hz=20.0, dt=1e-3, substeps=1)


def test_each_run_is_made_once_and_handed_out_as_a_copy(monkeypatch):
    monkeypatch.setattr(kit, "_RUNS", {})
    made = []

    def counting(cases, pool, fn=steady_stats):
        made.extend(c["speed_kmh"] for c in cases)
        return simulate_many(cases, pool, fn)

    a, b = dict(SHORT, speed_kmh=200.0), dict(SHORT, speed_kmh=250.0)
    run = kit.remembering(counting)
    first = run([a, b, a], None)
    assert made == [200.0, 250.0] and first[0] == first[2] == steady_stats(a)
    assert run([dict(b), dict(b, bands=True)], None)[0] == first[1] and made == [200.0, 250.0, 250.0]
    mine = kit.steady(a)
    assert mine == first[0] and made == [200.0, 250.0, 250.0]  # no run: remembered
    mine["std"] = -1.0
    assert kit.steady(a)["std"] == first[0]["std"]
    assert kit.case_key(dict(a, bands=True)) != kit.case_key(a)
