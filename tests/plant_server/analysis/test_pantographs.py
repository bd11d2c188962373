"""Issue #27 item 3: the statistics of a grouped run (two pantographs, `lead.*` and `trail.*`
columns) per pantograph, from a results folder written by the real recorder and read back
with results/trace.py. Each number is checked against one the test computes from the columns
(numpy; scipy's filter for the 20 Hz low-pass), and each pantograph's block against the
analysis of a single-pantograph run of the same columns (two code paths, one run)."""
import json

import numpy as np
import pytest
from scipy import signal as sps

from plant_server.analysis.pantographs import (PantographView, group_controller, group_controllers,
                                               pantograph_model, pantograph_names)
from plant_server.config.expect import check, key_problem
from plant_server.config.scenario import Expectation
from plant_server.results.recorder import Recorder
from plant_server.results.report import build_report
from plant_server.results.trace import read_trace
from tests.plant_server.grouped_kit import (DT, GROUPS, N, NAMES, SPAN, SWAP_K, shadow_request, signals, window,
                                            write_grouped_run)

pytestmark = pytest.mark.processes  # the trace writer is a process of its own


@pytest.fixture(scope="module")
def grouped(tmp_path_factory):
    out = write_grouped_run(tmp_path_factory.mktemp("grouped") / "run")
    return out, build_report(out, plots=False), read_trace(out / "trace.csv")


def _filtered(force):
    sos = sps.butter(4, 20.0, btype="low", fs=1.0 / DT, output="sos")
    return sps.sosfiltfilt(sos, force)


@pytest.mark.parametrize("g", GROUPS)
def test_each_pantograph_has_the_en50317_statistics_of_its_own_columns(grouped, g):
    _, summary, trace = grouped
    block = summary["pantographs"][g]
    x, force = trace[f"{g}.x"], trace[f"{g}.contact_force"]
    lo, hi = window(g)
    inside = (x >= lo - 1e-6) & (x <= hi + 1e-6)
    assert (block["window"]["x_start"], block["window"]["x_end"]) == (lo, hi)
    assert block["window"]["n"] == inside.sum() == 3501
    f = _filtered(force)[inside]
    cf = block["contact_force"]
    assert cf["mean"] == pytest.approx(f.mean(), rel=1e-9)
    assert cf["std"] == pytest.approx(f.std(), rel=1e-9)
    assert (cf["min"], cf["max"]) == (pytest.approx(f.min(), rel=1e-9), pytest.approx(f.max(), rel=1e-9))
    assert cf["loss_pct"] == pytest.approx(100.0 * np.mean(force[inside] <= 0.0), abs=1e-12)
    unf = block["contact_force_unfiltered"]
    assert unf["std"] == pytest.approx(force[inside].std(), rel=1e-12)
    # the head's largest peak-to-peak over the window's spans, span by span from the column
    z = trace[f"{g}.z_head"]
    pp = [np.ptp(z[(x >= a - 1e-6) & (x <= a + SPAN + 1e-6)]) for a in np.arange(lo, hi, SPAN)]
    assert block["head"]["pp_max"] == pytest.approx(max(pp), rel=1e-12)
    assert block["catenary"]["uplift_at_support_mm"] == pytest.approx(1e3 * trace[f"{g}.uplift_support"][inside].max())
    assert block["control"]["rms"] == pytest.approx(np.sqrt(np.mean(trace[f"{g}.control_force"][inside] ** 2)),
                                                    rel=1e-9)


def test_the_pantographs_differ_as_their_columns_do(grouped):
    """The trailing pantograph leaves the wire, the leading one does not: the statistics are
    not one pantograph's copied to the other."""
    _, summary, _ = grouped
    lead, trail = summary["pantographs"]["lead"], summary["pantographs"]["trail"]
    assert lead["contact_force"]["loss_pct"] == 0.0 and trail["contact_force"]["loss_pct"] > 1.0
    assert trail["contact_force"]["std"] > 3 * lead["contact_force"]["std"]
    assert list(summary["pantographs"]) == ["lead", "trail"]  # the plant's order
    assert "contact_force" not in summary  # no number of "the" pantograph in a run of two


def test_segments_carry_their_group_and_a_pantograph_has_its_own(grouped):
    _, summary, trace = grouped
    got = [(s["group"], s["name"], s["from_step"], s["to_step"]) for s in summary["segments"]]
    assert got == [("lead", "pd", 0, N - 1), ("trail", "passive", 0, SWAP_K - 1), ("trail", "lqr", SWAP_K, N - 1)]
    trail = summary["pantographs"]["trail"]["segments"]
    assert [s["name"] for s in trail] == ["passive", "lqr"] and all(s["group"] == "trail" for s in trail)
    x, k = trace["trail.x"], trace.k
    lo, hi = window("trail")
    f = _filtered(trace["trail.contact_force"])
    after = (x >= lo - 1e-6) & (x <= hi + 1e-6) & (k >= SWAP_K)
    assert trail[1]["window"]["n"] == after.sum()
    assert trail[1]["contact_force"]["std"] == pytest.approx(f[after].std(), rel=1e-9)


def test_a_pantograph_of_a_grouped_run_is_analysed_as_the_same_pantograph_alone(grouped, tmp_path):
    """The leading pantograph's columns written as a single-pantograph run (unprefixed names,
    the recorder again): its summary is the grouped run's lead block, number for number."""
    out, summary, _ = grouped
    cols = signals("lead")
    meta = json.loads((out / "run.json").read_text())
    meta["plant"].pop("groups")
    rec = Recorder(tmp_path / "single", measurements=list(NAMES), controls=[("force", "N", -500.0, 500.0)], dt=DT,
                   run_meta=meta, recording=False)
    rec.active_controller("pd")
    for k in range(N):
        rec.step(k, [cols[n][k] for n, _ in NAMES], [cols["u_force"][k]])
    rec.close()
    single = build_report(tmp_path / "single", plots=False)
    lead = summary["pantographs"]["lead"]
    for key in ("contact_force", "contact_force_unfiltered", "head", "frame", "control", "catenary", "passing",
                "bands", "window"):
        assert lead[key] == single[key], key
    assert [{k: v for k, v in s.items() if k != "group"} for s in lead["segments"]] == single["segments"]


def test_every_key_of_a_pantographs_block_is_one_expect_knows(grouped):
    """config/expect.py's shape of a pantograph's block must know every key a grouped summary
    has (so that an [expect] key is never refused for a key that exists)."""
    from plant_server.config.expect import OPEN, PANTOGRAPH_SHAPE
    _, summary, _ = grouped
    for g, block in summary["pantographs"].items():
        for top, value in block.items():
            assert key_problem(f"pantographs.{g}.{top}") is None, top
            if isinstance(value, dict) and PANTOGRAPH_SHAPE[top] is not OPEN:
                assert [k for k in value if key_problem(f"pantographs.{g}.{top}.{k}")] == [], top


def test_expect_keys_address_a_pantograph(grouped):
    _, summary, _ = grouped
    std = summary["pantographs"]["trail"]["contact_force"]["std"]
    assert key_problem("pantographs.trail.contact_force.std") is None
    assert key_problem("pantographs.lead.catenary.uplift_at_support_mm") is None
    assert "did you mean 'pantographs.trail.contact_force.std'" in key_problem("pantographs.trail.contact_force.sdt")
    assert "has no key 'pantographs.trail.std'" in key_problem("pantographs.trail.std")
    ok, bad, missing = check(summary, [Expectation("pantographs.trail.contact_force.std", std, 1e-9, None),
                                       Expectation("pantographs.lead.contact_force.std", std, 0.01, None),
                                       Expectation("pantographs.rear.contact_force.std", std, 0.01, None)])
    assert ok.ok and not bad.ok and not missing.ok and missing.note == "not in summary.json"


def test_the_en50318_quantities_of_each_pantograph_say_it_is_not_the_reference_case(tmp_path):
    """A pantograph described as the EN 50318 reference (its group's model): its block has the
    standard's quantities, from its own statistics, and says why the run is no reference case."""
    reference = {"model": "en50318-2mass", "catenary": {"name": "fe:en50318"},
                 "speed": {"kind": "constant", "v_kmh": 250.0}}
    model = {"model": "two pantographs", "groups": [{"name": g, "model": reference} for g in GROUPS]}
    out = write_grouped_run(tmp_path / "run", model=model, speed_kmh=250.0)
    summary = build_report(out, plots=False)
    for g in GROUPS:
        block = summary["pantographs"][g]
        q = block["en50318"]["quantities"]
        assert q["std"]["value"] == block["contact_force"]["std"]
        assert q["uplift_at_support_mm"]["value"] == block["catenary"]["uplift_at_support_mm"]
        assert block["en50318"]["reference_case"] is False
        assert "2 pantographs on the wire (the reference case has one)" in block["en50318"]["differs"]


def test_a_shadow_of_a_grouped_run_is_its_request_for_both_pantographs_over_the_run(tmp_path):
    """Each pantograph has its own window: a shadow's statistics are over every row, said so."""
    out = write_grouped_run(tmp_path / "run", shadow=True)
    summary = build_report(out, plots=False)
    block, = summary["shadows"]
    asked = np.array([shadow_request(k) for k in range(N)])
    assert block["name"] == "shadow-lqr" and block["answered"] == block["window_steps"] == N
    for j, g in enumerate(GROUPS):
        req = block["requested_control"][f"{g}.force"]
        assert req["shadow"]["mean"] == pytest.approx(asked[:, j].mean(), rel=1e-12)
        assert req["active"]["mean"] == pytest.approx(signals(g)["u_force"].mean(), abs=1e-12)
    assert "shadows: over every row of the run (each pantograph has its own evaluation window)" in summary["notes"]


def test_the_view_shows_one_pantograph_under_single_names():
    cols = {"k": np.arange(3.0), "t": np.arange(3.0), "lead.x": np.ones(3), "trail.x": np.zeros(3),
            "lead.contact_force": np.ones(3), "trail.contact_force": np.zeros(3), "v": np.ones(3),
            "u_lead.force": np.ones(3), "u_trail.force": np.zeros(3),
            "controller": np.array(["lead=a;trail=b", "lead=a;trail=c", "p"])}
    assert pantograph_names(cols) == ["lead", "trail"] and pantograph_names({"contact_force": 1}) == []
    view = PantographView(cols, "trail", ["lead", "trail"])
    assert list(view) == ["k", "t", "x", "contact_force", "v", "u_force", "controller"]
    assert view["x"] is cols["trail.x"] and view.source("u_force") == "u_trail.force"
    assert list(view["controller"]) == ["b", "c", "p"]  # a name without '=' answers every group
    with pytest.raises(KeyError, match="pantograph 'trail' has no column 'z_head'"):
        view["z_head"]
    assert group_controller("lead=a;trail=b", "rear") == "" and list(group_controllers([], "lead")) == []
    assert pantograph_model({"groups": {"lead": {"model": "x"}}}, "lead") == {"model": "x"}
    assert pantograph_model({"model": "whole"}, "lead") == {"model": "whole"}


USER_NAMES = (("x", "m"), ("z_head", "m"), ("contact_force", "N"), ("control_force", "N"))


class TwoPantographs:
    """A grouped user plant (plants/groups.py): two mass-spring heads on a wire whose stiffness
    varies along the span, the second 100 m behind the first, each with its own control force."""

    dt = DT
    measurements = tuple((f"{g}.{n}", u) for g in GROUPS for n, u in USER_NAMES)
    controls = tuple((f"{g}.force", "N", -50.0, 50.0) for g in GROUPS)

    def __init__(self):
        from plant_server.plants.groups import ChannelGroup
        self.groups = tuple(ChannelGroup(g, measurements=tuple(range(4 * i, 4 * i + 4)), controls=(i,),
                                         model={"model": f"mass-spring {g}"}) for i, g in enumerate(GROUPS))

    def _y(self):
        out = []
        for i, offset in enumerate((0.0, 100.0)):
            x = 50.0 * self.t - offset
            out += [x, self.z[i], self._k(x) * self.z[i], self.u[i]]
        return out

    @staticmethod
    def _k(x):
        return 2000.0 * (1.0 + 0.3 * np.cos(2 * np.pi * x / SPAN))

    def reset(self):
        self.t, self.z, self.v, self.u = 0.0, [0.06, 0.06], [0.0, 0.0], [0.0, 0.0]
        return self._y()

    def step(self, u):
        self.u = [min(50.0, max(-50.0, float(f))) for f in u]
        for i, offset in enumerate((0.0, 100.0)):
            k = self._k(50.0 * self.t - offset)
            a = (120.0 + self.u[i] - k * self.z[i] - 20.0 * self.v[i]) / 10.0
            self.v[i] += a * self.dt
            self.z[i] += self.v[i] * self.dt
        self.t += self.dt
        return self._y()

    def describe(self):
        return {"model": "two mass-spring pantographs"}


class BothForces:
    """One controller answering both pantographs' channels (full names)."""

    def reset(self, welcome):
        self.f = [welcome.measurement_index(f"{g}.contact_force") for g in GROUPS]

    def __call__(self, k, y):
        return [-0.2 * (y[i] - 120.0) for i in self.f]


def test_a_served_grouped_user_plant_is_reported_per_pantograph(tmp_path):
    """A grouped plant served over TCP to one controller answering all its channels (today's
    serving), its folder reported: each pantograph's block from its own columns, the one
    controller the controller of each."""
    import threading

    from controller_client.client import run_controller
    from plant_server.api import serve_plant
    box = {}

    def start(address):
        box["t"] = threading.Thread(target=lambda: box.setdefault(
            "client", run_controller(BothForces(), address, name="both", connect_timeout=20.0)))
        box["t"].start()
    n = 3000
    serve_plant(TwoPantographs(), n_steps=n, endpoint="tcp://127.0.0.1:0", out_dir=tmp_path / "run",
                on_listening=start, step_deadline=30.0, connect_timeout=30.0)
    box["t"].join(30.0)
    assert box["client"].steps_answered == n
    summary = build_report(tmp_path / "run", plots=False)
    trace = read_trace(tmp_path / "run" / "trace.csv")
    assert list(summary["pantographs"]) == list(GROUPS)
    for g in GROUPS:
        block = summary["pantographs"][g]
        assert block["window"]["reduced"] is True  # a library run has no span: the whole run
        f = _filtered(trace[f"{g}.contact_force"])
        assert block["contact_force"]["std"] == pytest.approx(f.std(), rel=1e-9)
        assert block["contact_force"]["mean"] == pytest.approx(f.mean(), rel=1e-9)
        assert [(s["name"], s["group"]) for s in block["segments"]] == [("both", g)]
        # each pantograph felt its own channel: u_k is held over the step, applied in y_k+1
        assert np.array_equal(trace[f"u_{g}.force"][:-1], trace[f"{g}.control_force"][1:])
    # the pantographs ride different parts of the span: not one number copied to the other
    assert summary["pantographs"]["lead"]["contact_force"]["std"] != summary["pantographs"]["trail"]["contact_force"]["std"]
