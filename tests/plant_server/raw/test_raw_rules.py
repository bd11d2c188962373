"""raw+tcp:// beyond the happy path: deadlines and loss policies as on every transport, who may
connect, bad settings, and `plant-server describe`."""
import json
import signal

import pytest

from tests.kit import LOAD_SLACK, wait_for_rows
from plant_server.config.scenario import load_scenario
from plant_server.serving.security import check_raw_bind
from protocol.endpoints import parse_endpoint
from plant_server.config.errors import ScenarioError
from protocol.errors import ConfigError
from protocol.raw_format import RawFormat, RawSettings
from protocol.transports.raw import is_allowed
from tests.plant_server.raw.raw_kit import THESIS, THESIS_SETS, client, finish, start_plant

pytestmark = pytest.mark.processes

N_Y, HEAD, FRAME = 18, 10, 8  # thesis-2mass: the order `plant-server describe` prints


def test_a_silent_raw_peer_runs_into_the_step_deadline(tmp_path):
    plant, endpoint = start_plant(THESIS, tmp_path / "r", [*THESIS_SETS, "run.step_deadline=1.0",
                                                           "output.flush_every=0.01"])
    sim = client(endpoint, N_Y, HEAD, FRAME)
    wait_for_rows(tmp_path / "r" / "trace.csv", 100, timeout=60)
    sim.send_signal(signal.SIGSTOP)
    try:
        err = finish(plant)
    finally:
        sim.send_signal(signal.SIGCONT)
        sim.kill()
        sim.wait(10)
    assert plant.returncode == 1
    assert "simulink" in err and "no controls" in err and "within 1 s" in err, err


def test_a_lost_raw_peer_falls_back_and_the_run_completes(tmp_path):
    plant, endpoint = start_plant(THESIS, tmp_path / "r", [*THESIS_SETS, 'run.on_controller_loss="fallback"',
                                                           "output.flush_every=0.01"])
    sim = client(endpoint, N_Y, HEAD, FRAME)
    wait_for_rows(tmp_path / "r" / "trace.csv", 200, timeout=60)
    sim.kill()
    err = finish(plant)
    assert plant.returncode == 0, err
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert [c["name"] for c in s["controllers"]][:1] == ["simulink"] and s["complete"]
    assert s["controllers"][-1]["name"].startswith("fallback") or "passive" in s["controllers"][-1]["name"]


def test_who_may_connect():
    assert is_allowed("127.0.0.1", ()) and is_allowed("::1", ())
    assert not is_allowed("10.0.0.7", ())
    assert is_allowed("10.0.0.7", ("10.0.0.7",)) and is_allowed("10.0.0.9", ("10.0.0.0/24",))
    assert not is_allowed("10.0.1.9", ("10.0.0.0/24",))
    check_raw_bind(parse_endpoint("raw+tcp://127.0.0.1:7448"), ())
    check_raw_bind(parse_endpoint("raw+tcp://0.0.0.0:7448"), ("10.0.0.7",))
    with pytest.raises(ConfigError, match="without transport.raw.allow"):
        check_raw_bind(parse_endpoint("raw+tcp://0.0.0.0:7448"), ())


def test_bad_raw_settings_are_scenario_problems():
    with pytest.raises(ScenarioError) as e:
        load_scenario(THESIS, ['transport.raw.byte_order="middle"', "transport.raw.connections=3",
                               'transport.raw.allow=["nowhere"]'])
    text = str(e.value)
    assert "byte_order 'middle'" in text and "connections 3" in text and "'nowhere' is not an IP" in text
    with pytest.raises(ScenarioError, match="unknown key"):
        load_scenario(THESIS, ["transport.raw.endianness=1"])


def test_the_raw_format_packs_bare_numbers():
    fmt = RawFormat(RawSettings(byte_order="little", dtype="f32"), 3, 1)
    assert fmt.y_bytes == 12 and fmt.u_bytes == 4
    assert fmt.pack_measurements([1.0, -2.0, 0.5]) == bytes.fromhex("0000803f000000c00000003f")
    assert fmt.unpack_controls(bytes.fromhex("0000c03f"), 0) == (1.5,)
    with pytest.raises(Exception, match="must be finite"):
        fmt.unpack_controls(bytes.fromhex("0000c07f"), 7)


def test_describe_prints_the_block_settings(run_cli):
    out = run_cli("plant_server", "describe", str(THESIS), "--set", "plant.actuator=frame",
                  "--set", "transport.raw.connections=2", "--endpoint", "raw+tcp://127.0.0.1:7448")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "sample time     0.001 s" in text and "BigEndian" in text and "double (f64, 8 bytes)" in text
    assert f"receive block   {N_Y} values = {N_Y * 8} bytes" in text and "send block      1 value(s)" in text
    assert "127.0.0.1:7448" in text and "127.0.0.1:7449" in text
    lines = text.splitlines()
    assert any(line.split()[:3] == [str(HEAD + 1), str(HEAD), "z_head"] for line in lines)
    assert any(line.split()[:4] == ["1", "0", "force", "N"] for line in lines)


@pytest.mark.parametrize("n_y, what", [(N_Y + 3, "shorter"), (N_Y - 5, "longer")])
def test_the_simulink_like_client_names_a_wrong_frame_size(tmp_path, n_y, what):
    """Nothing on the wire counts the values: a wrong --n-y used to hang (too many) or shift every
    value (too few). The example checks the first frame and exits 1 saying what arrived."""
    plant, endpoint = start_plant(THESIS, tmp_path / "r", THESIS_SETS)
    sim = client(endpoint, n_y, HEAD, FRAME, "--timeout", "3")
    try:
        _, err = sim.communicate(timeout=60 + LOAD_SLACK)
    finally:
        plant.kill()
        plant.communicate(timeout=30)
    assert sim.returncode == 1, err
    assert f"the plant's frame is {what}" in err and f"not --n-y {n_y} values" in err, err
    assert "plant-server describe" in err, err


def test_a_raw_run_nobody_joins_names_the_simulink_blocks_not_controller_client(tmp_path):
    plant, endpoint = start_plant(THESIS, tmp_path / "r", [*THESIS_SETS, "run.connect_timeout=1.0"])
    err = finish(plant)
    assert plant.returncode == 1, err
    assert "no controller connected" in err and "Simulink model's TCP/IP blocks" in err, err
    assert f"plant-server describe SCENARIO --endpoint {endpoint}" in err and "controller-client" not in err, err
