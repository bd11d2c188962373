"""Item 10: bad input is refused before anything starts, every problem at once with its key path:
controller parameters against the controller's signature, [expect] keys against summary.json's
keys (with a suggestion) and their values, TOML dates, runs of no step or of absurdly many, a
distance at no speed; a msgpack map with a doubled key; and a study file's relative paths mean
its own folder's."""
import json
import shutil
import socket
import subprocess
from pathlib import Path

import msgpack
import pytest

from tests.kit import ROOT
from tests.plant_server.run_kit import CI, py, serve
from protocol.codec import encode
from protocol.framing import FrameBuffer, frame
from protocol.messages import PROTOCOL, Hello

pytestmark = pytest.mark.processes

BAD = """
[run]
duration = 1.0
t0 = 1979-05-27T07:32:00Z
[plant]
speed = 250.0
[controller]
name = "pd"
[controller.params]
kp = 1.0
when = 2020-01-01
[expect]
"contact_force.meen" = { value = 1.0, abs = 1.0 }
"steps" = { value = inf, abs = 0 }
"complete" = { value = nan }
"""


def _run(path, *sets, cwd=None):
    return subprocess.run(py("plant_server", "run", str(path), "--quiet", "--no-plots", "--transport", "memory",
                             *sets), capture_output=True, text=True, timeout=120, cwd=cwd)


def test_every_problem_of_a_scenario_at_once_with_its_key_path(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(BAD)
    r = _run(f, "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    for needle in ("run.t0: expected a number (s), got a TOML date/time",
                   "controller.params.when: a TOML date/time",
                   "expect.contact_force.meen: summary.json's 'contact_force' has no key 'meen' "
                   "(did you mean 'contact_force.mean'?)",
                   "expect.steps.value: inf can never be matched", "expect.complete.value: nan can never be matched"):
        assert needle in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("sets, needle", [
    (("--set", "controller.params.kpp=3"), "controller.params.kpp: controller 'pd': unknown parameter 'kpp' (did you mean 'kp'?)"),
    (("--set", "run.duration=1e300"), "run.duration: 1e+300 s is 1e+303 steps of 0.001 s; at most"),
    (("--set", "run.duration=1e-7"), "run.duration: 1e-07 s is less than one step of run.dt = 0.001 s"),
])
def test_bad_lengths_and_parameters_are_refused_by_key(tmp_path, sets, needle):
    r = _run(ROOT / "scenarios" / "pd.toml", "--out", str(tmp_path / "out"), *sets)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert needle in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_a_distance_at_no_speed_is_refused(tmp_path):
    f = tmp_path / "still.toml"
    f.write_text("[run]\ndistance = 100.0\n[plant]\nspeed = 0.0\n")
    r = _run(f, "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "run.distance: 100 m is never covered at plant.speed = 0 km/h" in r.stderr


def test_summary_shape_knows_every_key_of_real_summaries(tmp_path):
    """SUMMARY_SHAPE is what [expect] keys are checked against: it must know every key a run writes."""
    from plant_server.config.expect import OPEN, SUMMARY_SHAPE, key_problem
    for scenario in ("swap.toml", "pd.toml"):
        out = tmp_path / scenario
        r = _run(CI / scenario, "--out", str(out))
        assert r.returncode == 0, r.stderr
        s = json.loads((out / "summary.json").read_text())
        for top, value in s.items():
            assert key_problem(top) is None, top
            if isinstance(value, dict) and SUMMARY_SHAPE[top] is not OPEN:
                assert [k for k in value if key_problem(f"{top}.{k}")] == [], top


def _hello_with_a_doubled_key() -> bytes:
    kind, fields = msgpack.unpackb(encode(Hello(PROTOCOL, "controller", "a")))
    pairs = list(fields.items()) + [("name", "b")]
    body = bytes([0x80 | len(pairs)]) + b"".join(msgpack.packb(k) + msgpack.packb(v) for k, v in pairs)
    return bytes([0x92]) + msgpack.packb(kind) + body


def test_a_msgpack_map_with_a_doubled_key_is_refused(tmp_path):
    plant, ep = serve(tmp_path / "out", "--set", "run.connect_timeout=60")
    host, port = ep.removeprefix("tcp://").rsplit(":", 1)
    try:
        with socket.create_connection((host, int(port)), timeout=30) as s:
            buf = FrameBuffer()
            while buf.next_frame() is None:  # SERVER_HELLO
                buf.feed(s.recv(65536))
            s.sendall(frame(_hello_with_a_doubled_key()))
            while (reply := buf.next_frame()) is None:
                data = s.recv(65536)
                assert data, "closed without an answer"
                buf.feed(data)
        kind, fields = msgpack.unpackb(reply)
        assert kind in (4, 12) and "'name' twice" in (fields.get("reason") or fields.get("message")), fields
        assert fields["code"] == "malformed"
    finally:
        plant.kill()
        plant.wait()


def test_paths_in_a_study_file_are_the_study_files_folders(tmp_path):
    sub = tmp_path / "sub"
    sub.mkdir()
    shutil.copy(Path(__file__).parent / "promise_controllers.py", sub / "ctl.py")
    (sub / "study.toml").write_text(
        '[study]\nname = "paths"\nbaseline = false\n[[study.case]]\ncontroller = "ctl.py:Push"\nspeed = 250.0\n'
        '[run]\nduration = 0.3\n[plant]\nspeed = 250.0\n[controller.params]\nforce = 5.0\n')
    r = subprocess.run(py("plant_server", "study", "sub/study.toml", "--transport", "memory", "--out", "o",
                          "--runs", "r", "--no-plots", "--quiet", "--jobs", "1"),
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    table = (tmp_path / "o" / "table.csv").read_text()
    assert "ok" in table and "no file" not in table, table
