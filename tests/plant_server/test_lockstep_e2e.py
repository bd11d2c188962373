"""The lockstep loop end to end with a user-written plant (examples/mass_spring.py):
real TCP sockets on 127.0.0.1, the controller as a separate OS process."""
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import msgpack
import pytest

from tests.kit import EXAMPLE, spawn_controller, wait_for_rows
from controller_client.client import run_controller
from mass_spring import MassSpring, PDController
from plant_server.api import serve_plant
from plant_server.plant_run import SUMMARY_KEYS
from plant_server.serving.options import RunFailed
from protocol.framing import FrameBuffer, frame

pytestmark = pytest.mark.processes

N = 1500


def serve_with_process(tmp_path, name="tcp", n=N, deadline=5.0, spec=f"{EXAMPLE}:PDController", hook=None):
    procs = []

    def start(address):
        procs.append(spawn_controller(spec, address, "--name", "msd-pd"))
        if hook:
            threading.Thread(target=hook, args=(procs[0],), daemon=True).start()

    try:
        return serve_plant(MassSpring(), n_steps=n, out_dir=tmp_path / name, step_deadline=deadline,
                           on_listening=start), procs[0]
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)  # a frozen controller must still be able to exit
                p.wait(10)


def test_two_processes_over_tcp_give_the_memory_trace_bit_for_bit(tmp_path):
    tcp, proc = serve_with_process(tmp_path)
    assert proc.returncode == 0, proc.stderr.read()
    t = threading.Thread(target=lambda: run_controller(PDController(), "memory://msd", name="msd-pd"))
    mem = serve_plant(MassSpring(), n_steps=N, endpoint="memory://msd", out_dir=tmp_path / "mem",
                      on_listening=lambda a: t.start())
    t.join(5)
    assert tcp["steps"] == mem["steps"] == N
    assert tcp["trace_sha256"] == mem["trace_sha256"]
    rows = (tmp_path / "tcp" / "trace.csv").read_text().splitlines()
    assert rows[0] == "k,t [s],x [m],v [m/s],u_force [N],controller" and len(rows) == N + 1
    assert rows[-1].endswith(",msd-pd")
    # The controller really acted: the PD damps the oscillation far faster than c = 0.4 would.
    assert abs(float(rows[-1].split(",")[2])) < 1e-4
    # One summary shape, returned and written, whoever builds the run (see test_cli for a scenario's).
    assert tuple(tcp) == tuple(mem) == SUMMARY_KEYS and tcp["complete"] and tcp["error"] is None
    assert json.loads((tmp_path / "tcp" / "summary.json").read_text()) == tcp
    assert tcp["transport"] == "tcp" and mem["transport"] == "memory" and tcp["scenario_hash"] is None


def test_the_library_example_runs_as_two_processes(tmp_path):
    """examples/mass_spring.py as the README shows it: `plant` prints its endpoint, `controller`
    connects there; both finish and say so."""
    plant = subprocess.Popen([sys.executable, str(EXAMPLE), "plant"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, cwd=tmp_path)
    try:
        endpoint = plant.stdout.readline().strip()
        assert endpoint.startswith("tcp://127.0.0.1:"), endpoint + plant.stderr.read()
        ctl = subprocess.run([sys.executable, str(EXAMPLE), "controller", endpoint], capture_output=True, text=True,
                             timeout=120, cwd=tmp_path)
        assert ctl.returncode == 0 and "answered 3000 steps" in ctl.stdout, ctl.stderr
        out, err = plant.communicate(timeout=120)
        assert plant.returncode == 0 and "3000 steps," in out, err
    finally:
        plant.kill()
    assert json.loads((tmp_path / "results" / "mass_spring" / "summary.json").read_text())["steps"] == 3000


def test_killed_controller_aborts_the_plant_with_the_step_and_a_readable_trace(tmp_path):
    def kill_midway(proc):
        wait_for_rows(tmp_path / "tcp" / "trace.csv", 50)
        proc.send_signal(signal.SIGKILL)

    slow = tmp_path / "slow.py"
    slow.write_text("import time\nfrom mass_spring import PDController\n"
                    "class Slow(PDController):\n"
                    "    def __call__(self, k, y):\n        time.sleep(0.002)\n        return super().__call__(k, y)\n")
    env_path = os.environ.get("PYTHONPATH", "")
    os.environ["PYTHONPATH"] = f"{EXAMPLE.parent}:{env_path}"
    try:
        with pytest.raises(RunFailed) as ei:
            serve_with_process(tmp_path, n=100_000, deadline=3.0, spec=f"{slow}:Slow", hook=kill_midway)
    finally:
        os.environ["PYTHONPATH"] = env_path
    msg = str(ei.value)
    assert "[closed]" in msg, msg  # noticed by the closed connection, not at the step deadline
    assert "'msd-pd'" in msg and f"step {ei.value.step}" in msg and ei.value.step > 0
    lines = (tmp_path / "tcp" / "trace.csv").read_text().splitlines()
    assert int(lines[-1].split(",")[0]) == ei.value.step - 1  # every answered step is there


def test_frozen_controller_runs_into_the_step_deadline(tmp_path):
    def freeze(proc):
        wait_for_rows(tmp_path / "tcp" / "trace.csv", 20)
        proc.send_signal(signal.SIGSTOP)

    with pytest.raises(RunFailed, match=r"\[timeout\].*no complete message within 0.5 s.*p99 step time"):
        serve_with_process(tmp_path, n=10_000_000, deadline=0.5, hook=freeze)


class RawClient:
    """A hand-written protocol peer on a raw socket, to send what a real client never would."""

    def __init__(self, address: str):
        host, port = address.removeprefix("tcp://").rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=5)
        self.buf = FrameBuffer()

    def send(self, obj):
        self.sock.sendall(frame(msgpack.packb(obj, use_bin_type=True)))

    def recv(self):
        while (f := self.buf.next_frame()) is None:
            data = self.sock.recv(65536)
            if not data:
                return None
            self.buf.feed(data)
        return msgpack.unpackb(f)


@pytest.mark.parametrize("bad_control,code", [
    ([6, 1, 0.0], "wrong-step"),
    ([6, 0, 0.0, 1.0], "wrong-length"),
    ([6, 0, float("nan")], "non-finite"),
    ([6, 0, 1], "malformed"),
    ([77, {}], "unknown-type"),
])
def test_a_bad_control_gets_an_error_and_aborts_naming_the_problem(tmp_path, bad_control, code):
    answers = []

    def raw_controller(address):
        def go():
            c = RawClient(address)
            c.recv()  # SERVER_HELLO
            c.send([2, {"protocol": "pantocosim/1", "role": "controller", "name": "raw"}])
            c.recv()  # WELCOME
            c.recv()  # STATE 0
            c.send(bad_control)
            answers.append(c.recv())
        threading.Thread(target=go, daemon=True).start()

    with pytest.raises(RunFailed, match="'raw'.*step 0") as ei:
        serve_plant(MassSpring(), n_steps=10, out_dir=tmp_path, on_listening=raw_controller)
    time.sleep(0.2)
    assert answers and answers[0][0] == 12 and answers[0][1]["code"] == code, answers
    assert f"[{code}]" in str(ei.value) and f'"error_code": "{code}"' in (tmp_path / "events.jsonl").read_text()
    s = json.loads((tmp_path / "summary.json").read_text())  # a failed run still says how far it got
    assert tuple(s) == SUMMARY_KEYS and s["complete"] is False and f"[{code}]" in s["error"]
    assert s["steps"] == 0 and s["last_complete_step"] is None and s["n_steps"] == 10
