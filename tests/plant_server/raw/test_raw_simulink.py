"""raw+tcp:// end to end: a thesis scenario with the plant as `plant-server run --transport raw`
and examples/simulink_like_client.py as Simulink, real processes and sockets. The truth: the
same run in memory with a msgpack controller that computes the same values gives the same
trace, row for row."""
import json
import struct
import threading

import pytest

from controller_client.client import run_controller
from plant_server.config.scenario import load_scenario
from plant_server.api import serve_plant
from plant_server.launch import build_plant, run_scenario
from plant_server.results.wire_recording import read_recording
from tests.kit import rows_without_controller
from tests.plant_server.raw.raw_kit import THESIS, THESIS_SETS, client, finish, start_plant, wire_order

pytestmark = pytest.mark.processes

GAINS = ["--kp", "1500", "--kd", "120"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The thesis case with the msgpack PD in memory: the trace a raw run must reproduce (the
    Simulink-like PD holds the first head position as its reference: pd with mean_tau = 0)."""
    out = tmp_path_factory.mktemp("raw") / "memory"
    sc = load_scenario(THESIS, [*THESIS_SETS, 'controller.name="pd"', "controller.params.kp=1500.0",
                                "controller.params.kd=120.0", "controller.params.mean_tau=0.0"])
    res = run_scenario(sc, out_dir=out, transport="memory", pin=False, plots=False)
    assert res.ok
    names = wire_order(out / "trace.csv")
    return out, names


@pytest.mark.parametrize("byte_order, connections", [("big", 1), ("little", 2)])
def test_a_simulink_like_client_gives_the_msgpack_trace(tmp_path, reference, byte_order, connections):
    ref, names = reference
    sets = [*THESIS_SETS, f'transport.raw.byte_order="{byte_order}"', f"transport.raw.connections={connections}"]
    plant, endpoint = start_plant(THESIS, tmp_path / "raw", sets)
    sim = client(endpoint, len(names), names.index("z_head"), names.index("vz_frame"), *GAINS,
                 "--byte-order", byte_order, "--connections", str(connections))
    err = finish(plant, sim)
    assert plant.returncode == 0, err
    assert sim.returncode == 0, sim.stderr.read()
    assert rows_without_controller(tmp_path / "raw") == rows_without_controller(ref)
    summary = json.loads((tmp_path / "raw" / "summary.json").read_text())
    assert summary["transport"] == "raw" and summary["controllers"][0]["name"] == "simulink"
    assert wire_order(tmp_path / "raw" / "trace.csv") == names


def test_the_recording_holds_the_raw_frames_with_their_steps(tmp_path, reference):
    _, names = reference
    plant, endpoint = start_plant(THESIS, tmp_path / "raw", [*THESIS_SETS, "run.distance=65.0"])
    sim = client(endpoint, len(names), names.index("z_head"), names.index("vz_frame"), *GAINS)
    finish(plant, sim)
    rec = read_recording(tmp_path / "raw" / "recording.msgpack")
    raw_tx = {k: p for _, d, _, k, p in rec.records if d == "raw-tx"}
    raw_rx = {k: p for _, d, _, k, p in rec.records if d == "raw-rx"}
    states, controls = rec.states(), rec.controls("simulink")
    assert sorted(raw_tx) == sorted(raw_rx) == sorted(states) == list(range(len(states)))
    for k in (0, 1, len(states) - 1):
        assert raw_tx[k] == struct.pack(f">{len(names)}d", *states[k])  # bare big-endian doubles
        assert struct.unpack(">d", raw_rx[k]) == tuple(controls[k])


def test_replay_against_the_plant_reads_a_raw_recording(tmp_path, reference, run_cli):
    _, names = reference
    plant, endpoint = start_plant(THESIS, tmp_path / "raw", [*THESIS_SETS, "run.distance=65.0"])
    finish(plant, client(endpoint, len(names), names.index("z_head"), names.index("vz_frame"), *GAINS))
    out = run_cli("plant_server", "replay", "--recording", str(tmp_path / "raw" / "recording.msgpack"),
                  "--against", "plant")
    assert out.returncode == 0, out.stdout + out.stderr


class DelayedPD:
    """What a model that sends before it receives computes: u_0 given, u_k = PD(y_{k-1})."""

    def __init__(self, kp=1500.0, kd=120.0, u0=0.0):
        self.kp, self.kd, self.u = kp, kd, [u0]
        self.ref = None

    def reset(self, welcome):
        self.i_h, self.i_v = welcome.measurement_index("z_head"), welcome.measurement_index("vz_frame")

    def __call__(self, k, y):
        u = self.u
        z = y[self.i_h]
        if self.ref is None:
            self.ref = z
        self.u = [min(2000.0, max(-2000.0, -(self.kp * (z - self.ref) + self.kd * y[self.i_v])))]
        return u


class Float32PD:
    """The PD as a model with single-precision ports computes it: y and u rounded to float32."""

    def reset(self, welcome):
        self.i_h, self.i_v = welcome.measurement_index("z_head"), welcome.measurement_index("vz_frame")
        self.ref = None

    def __call__(self, k, y):
        f32 = lambda v: struct.unpack("<f", struct.pack("<f", v))[0]  # noqa: E731
        z, v = f32(y[self.i_h]), f32(y[self.i_v])
        if self.ref is None:
            self.ref = z
        return [f32(min(2000.0, max(-2000.0, -(1500.0 * (z - self.ref) + 120.0 * v))))]


@pytest.mark.parametrize("mode", ["controller-first", "f32"])
def test_other_block_settings_match_the_controller_that_computes_the_same(tmp_path, reference, mode):
    _, names = reference
    sets = [*THESIS_SETS, "run.distance=125.0"]
    if mode == "controller-first":
        sets += ['transport.raw.first="controller"', "transport.raw.initial_control=[25.0]"]
        law, extra = DelayedPD(u0=25.0), ["--first", "controller"]
    else:
        sets += ['transport.raw.dtype="f32"']
        law, extra = Float32PD(), ["--dtype", "f32"]
    plant, endpoint = start_plant(THESIS, tmp_path / "raw", sets)
    sim = client(endpoint, len(names), names.index("z_head"), names.index("vz_frame"), *GAINS, *extra)
    err = finish(plant, sim)
    assert plant.returncode == 0, err
    sc = load_scenario(THESIS, [*THESIS_SETS, "run.distance=125.0"])
    assert rows_without_controller(tmp_path / "raw") == rows_without_controller(memory_run(tmp_path / "mem", sc, law))


def memory_run(out, sc, law):
    """The same scenario's plant in memory, answered by a controller object of the test's own."""
    t = threading.Thread(target=lambda: run_controller(law, "memory://raw-ref", name="same"))
    summary = serve_plant(build_plant(sc), n_steps=sc.n_steps, endpoint="memory://raw-ref", out_dir=out,
                          on_listening=lambda a: t.start())
    t.join(30)
    assert summary["complete"] and summary["steps"] == sc.n_steps
    return out
