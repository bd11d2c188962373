"""raw+tcp:// has no credentials, so the first connection is not trusted until it answers: a
port probe (connect, close) or a silent connection before the Simulink-like client never takes
its place, and controls that no controller means (a wrong byte order) stop the run at once
with "byte order?" advice. Real plant processes, real sockets on 127.0.0.1."""
import json
import socket
import time

import pytest

from tests.plant_server.raw.raw_kit import THESIS, THESIS_SETS, client, finish, start_plant

pytestmark = pytest.mark.processes

N_Y, HEAD, FRAME = 18, 10, 8  # thesis-2mass: the order `plant-server describe` prints
SETS = [*THESIS_SETS, "run.distance=30.0", "output.flush_every=0.01"]


def address(endpoint: str) -> tuple[str, int]:
    host, port = endpoint.removeprefix("raw+tcp://").rsplit(":", 1)
    return host, int(port)


def summary(out):
    return json.loads((out / "summary.json").read_text())


def events(out):
    return [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]


def test_a_port_probe_before_simulink_does_not_take_its_place(tmp_path):
    out = tmp_path / "probe"
    plant, endpoint = start_plant(THESIS, out, SETS)
    for _ in range(3):  # connect, close: what a port scanner or a health check does
        socket.create_connection(address(endpoint), timeout=10).close()
    time.sleep(0.5)
    sim = client(endpoint, N_Y, HEAD, FRAME)
    err = finish(plant, sim)
    assert plant.returncode == 0, err
    assert sim.returncode == 0, sim.stderr.read()
    s = summary(out)
    assert s["complete"] and [c["name"] for c in s["controllers"]] == ["simulink"]
    assert any(e["event"] == "controller_unproven" for e in events(out))


def test_a_silent_first_connection_is_displaced_by_simulink(tmp_path):
    out = tmp_path / "squat"
    plant, endpoint = start_plant(THESIS, out, SETS)
    squatter = socket.create_connection(address(endpoint), timeout=10)  # connects, says nothing
    try:
        time.sleep(1.5)  # it has held the place longer than a real peer takes to answer
        sim = client(endpoint, N_Y, HEAD, FRAME)
        err = finish(plant, sim)
    finally:
        squatter.close()
    assert plant.returncode == 0, err
    assert sim.returncode == 0, sim.stderr.read()
    s = summary(out)
    assert s["complete"] and [c["name"] for c in s["controllers"]] == ["simulink"]
    assert any(e["event"] == "controller_displaced" for e in events(out))


def test_the_wrong_byte_order_stops_the_run_with_advice(tmp_path):
    out = tmp_path / "order"
    plant, endpoint = start_plant(THESIS, out, SETS)  # the plant reads big-endian (the default)
    sim = client(endpoint, N_Y, HEAD, FRAME, "--byte-order", "little")
    err = finish(plant, sim)
    assert plant.returncode == 1, err
    assert "Byte order?" in err and 'byte_order = "little"' in err and "step 0" in err, err
    assert "Traceback" not in err
