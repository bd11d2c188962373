"""Issue #27 item 5's table: a study of grouped runs (two pantographs on one catenary) has
each pantograph's numbers (contact loss, std, min force, head displacement and their
reductions against the same pantograph of the passive run with the same pantographs) in its
rows, its table.md and table.csv, and its group figure a set of panels per pantograph. The
runs are results folders written by the recorder (tests/plant_server/grouped_kit.py)."""
import copy
import csv
import io

import pytest

from plant_server.results.report import build_report
from plant_server.studies.cases import controllers_label, pantograph_layout
from plant_server.studies.runner import row_metrics
from plant_server.studies.table import COLUMNS, add_reductions, csv_text, markdown_table
from tests.plant_server.figure_kit import checked_figures
from tests.plant_server.grouped_kit import GROUPS, window, write_grouped_run

pytestmark = pytest.mark.processes  # the recorder's trace writer is a process

LAYOUT = "lead@0 trail@100"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = write_grouped_run(tmp_path_factory.mktemp("study") / "active")
    return out, build_report(out, plots=False)


def _row(name, controller, metrics, results=None, layout=LAYOUT):
    return {"scenario": name, "controller": controller, "speed": 180.0, "model": "thesis-2mass",
            "actuator": "air-spring", "catenary": "fe:SYT 15/15", "status": "ok", "layout": layout,
            "variant": "", "results": results, **copy.deepcopy(metrics)}


def test_a_grouped_row_holds_each_pantographs_numbers_from_its_block(run):
    out, summary = run
    m = row_metrics(out, summary)
    assert m["groups"] == list(GROUPS) and m.get("std") is None
    for g in GROUPS:
        block = summary["pantographs"][g]
        assert m[f"{g}.std"] == block["contact_force"]["std"] and m[f"{g}.min"] == block["contact_force"]["min"]
        assert m[f"{g}.loss_pct"] == block["contact_force"]["loss_pct"]
        assert m[f"{g}.head_pp_mm"] == pytest.approx(1e3 * block["head"]["pp_max"], rel=1e-15)
        assert m[f"{g}.uplift_mm"] == block["catenary"]["uplift_at_support_mm"]
    seg = summary["pantographs"]["trail"]["segments"]
    assert m["segments"] == (f"trail: passive {seg[0]['contact_force']['std']:.2f} → "
                             f"lqr {seg[1]['contact_force']['std']:.2f}")


def test_each_pantograph_is_compared_with_itself_in_the_passive_run_of_the_same_layout(run):
    out, summary = run
    m = row_metrics(out, summary)
    worse = {k: (2.0 * v if isinstance(v, float) else v) for k, v in m.items()}  # the passive run: twice the std
    single_ref = _row("passive-alone", "passive", {"std": 1.0, "loss_pct": 0.0}, layout="")
    rows = add_reductions([single_ref, _row("passive-two", "passive", worse), _row("active", "lead=pd;trail=lqr", m)])
    active = rows[2]
    assert active["reference"] == "passive-two"  # not the single pantograph's run of the same model and speed
    for g in GROUPS:
        want = 100.0 * (worse[f"{g}.std"] - m[f"{g}.std"]) / worse[f"{g}.std"]
        assert active[f"{g}.std_reduction_pct"] == pytest.approx(want) == pytest.approx(50.0)
        head = 100.0 * (worse[f"{g}.head_pp_mm"] - m[f"{g}.head_pp_mm"]) / worse[f"{g}.head_pp_mm"]
        assert active[f"{g}.head_pp_reduction_pct"] == pytest.approx(head)
    assert rows[0]["reference"] == "passive-alone" and "lead.std_reduction_pct" not in rows[0]


def test_a_pantograph_off_the_wire_half_the_window_makes_the_row_lost_contact(run):
    out, summary = run
    m = row_metrics(out, summary)
    m["trail.loss_pct"] = 62.0
    row, = add_reductions([_row("active", "lead=pd;trail=lqr", m)])
    assert row["status"] == "lost-contact" and "pantograph trail left the wire" in row["error"]


def test_the_tables_show_per_pantograph_columns(run):
    out, summary = run
    m = row_metrics(out, summary)
    rows = add_reductions([_row("passive-two", "passive", m), _row("active", "lead=pd;trail=lqr", m)])
    md = markdown_table(rows)
    head = [h.strip() for h in md.splitlines()[0].strip("|").split("|")]
    for g in GROUPS:
        for col in ("loss [%]", "std [N]", "min [N]", "head pp [mm]", "std red. [%]"):
            assert f"{g} {col}" in head
    assert "std [N]" not in head and "loss [%]" not in head  # no column of "the" pantograph
    cells = [c.strip() for c in md.splitlines()[3].strip("|").split("|")]
    assert cells[head.index("trail std [N]")] == f"{m['trail.std']:.2f}"
    assert cells[head.index("lead min [N]")] == f"{m['lead.min']:.1f}"
    table = list(csv.DictReader(io.StringIO(csv_text(rows))))
    assert float(table[1]["trail_std_N"]) == m["trail.std"] and float(table[1]["lead_loss_pct"]) == m["lead.loss_pct"]
    assert table[1]["pantographs"] == LAYOUT
    single = csv_text([_row("alone", "passive", {"std": 1.0}, layout="")])
    assert single.splitlines()[0].split(",") == [c for _, c, _, _ in COLUMNS]  # a one-pantograph study: as before


def test_the_group_figure_has_its_panels_per_pantograph(run, tmp_path):
    out, summary = run
    ref = write_grouped_run(tmp_path / "passive")
    build_report(ref, plots=False)
    m = row_metrics(out, summary)
    rows = add_reductions([_row("passive-two", "passive", m, str(ref)), _row("active", "lead=pd;trail=lqr", m, str(out))])
    from plant_server.studies.plots import study_figures
    shared = (max(window(g)[0] for g in GROUPS), min(window(g)[1] for g in GROUPS))
    with checked_figures(window=shared) as checked:
        figures = study_figures(rows, tmp_path / "figs")
    assert checked.problems == [], "\n".join(checked.problems)
    group = next(n for n in checked.saved if n.startswith("group_"))
    titles = checked.titles[group]
    assert titles[0] == "thesis-2mass, fe:SYT 15/15, 180 km/h, air-spring, pantographs lead@0 trail@100"
    # each pantograph's spectra panel names it; the two under it are its too
    assert [t for t in titles if t.startswith("pantograph ")] == \
        [f"pantograph {g}: contact-force amplitude spectra (evaluation window)" for g in GROUPS]
    assert len(titles) == 7
    reductions = [n for n in checked.saved if n.startswith("reduction_")]
    assert sorted(reductions) == [f"reduction_thesis-2mass_fe-SYT-15-15_{g}.png" for g in GROUPS]
    assert len(figures) == len(checked.saved)


def test_a_case_knows_its_pantographs_and_their_controllers():
    raw = {"plant": {"pantographs": [{"name": "lead"}, {"name": "trail", "position": 200.0}]},
           "controllers": {"trail": {"name": "passive"}, "lead": {"name": "lqr-actuator"}}}
    assert pantograph_layout(raw) == "lead@0 trail@200"
    assert controllers_label(raw) == "lead=lqr-actuator;trail=passive"  # the pantographs' order
    raw["controllers"]["lead"]["name"] = "passive"
    assert controllers_label(raw) == "passive"  # one name for all: as the trace's controller column says
    assert pantograph_layout({"plant": {}}) == "" and controllers_label({"controller": {"name": "pd"}}) is None
    assert pantograph_layout({"plant": {"pantographs": [{"name": "only"}]}}) == ""


DOUBLE = """
[study]
name = "double"
[[study.case]]
controllers = [{ lead = "passive", trail = "passive" }, { lead = "lqr-actuator", trail = "passive" }]
model = "thesis-3mass"
speed = [250.0, 300.0]
actuator = "air-spring"
[study.params.lqr-actuator]
r = 0.001
[run]
duration = 1.0
[plant]
catenary = "fe:SYT 15/15"
[[plant.pantographs]]
name = "lead"
[[plant.pantographs]]
name = "trail"
position = 200.0
"""


def test_a_study_case_gives_a_controller_per_pantograph(tmp_path):
    from plant_server.config.errors import ScenarioError
    from plant_server.studies.cases import load_study
    (tmp_path / "double.toml").write_text(DOUBLE)
    cases = [c for c in load_study([tmp_path / "double.toml"]).cases if not c.added]
    assert [(c.name, c.controller) for c in cases] == [
        ("passive_thesis-3mass_air-spring_250", "passive"), ("passive_thesis-3mass_air-spring_300", "passive"),
        ("lead-lqr-actuator-trail-passive_thesis-3mass_air-spring_250", "lead=lqr-actuator;trail=passive"),
        ("lead-lqr-actuator-trail-passive_thesis-3mass_air-spring_300", "lead=lqr-actuator;trail=passive")]
    active = cases[2].raw
    assert "controller" not in active and active["controllers"] == {
        "lead": {"name": "lqr-actuator", "params": {"r": 0.001}}, "trail": {"name": "passive", "params": {}}}
    assert {c.layout for c in cases} == {"lead@0 trail@200"}
    (tmp_path / "bad.toml").write_text(DOUBLE.replace('actuator = "air-spring"', 'actuator = "air-spring"\n'
                                                                                 'params = { r = 1.0 }'))
    with pytest.raises(ScenarioError) as e:
        load_study([tmp_path / "bad.toml"])
    assert "study.case[0].params: not with `controllers`" in str(e.value.problems)
    (tmp_path / "bad.toml").write_text(DOUBLE.replace('{ lead = "passive", trail = "passive" }', '"passive"'))
    with pytest.raises(ScenarioError) as e:
        load_study([tmp_path / "bad.toml"])
    assert "study.case[0].controllers[0]: expected a table pantograph = controller name" in str(e.value.problems)
