"""The transport contract through the protocol on top, passed by every transport (memory,
tcp, zenoh): handshake and steps give the memory run's trace, a bad CONTROL is refused with
its error code at once, a killed controller process fails the run at once and a frozen one
runs into the step deadline. The Connection level and the capabilities: test_conformance.py."""
from __future__ import annotations

import math
import signal
import subprocess
import threading
import time
from pathlib import Path

import msgpack
import pytest

from tests.kit import LOAD_SLACK
from controller_client.client import handshake, run_controller
from plant_server.api import serve_plant
from plant_server.serving.options import RunFailed
from protocol import errors as E
from protocol.codec import decode, encode_control
from protocol.messages import Error, MsgType
from protocol.transports import connect
from tests.protocol.transports.transport_kit import KIT, Gain, TinyPlant, endpoint, raises_within, spawn

pytestmark = pytest.mark.processes


# --- through the protocol ---------------------------------------------------------------------


def serve_with_thread_controller(kind: str, out: Path, n: int = 400) -> dict:
    box: dict = {}

    def start(address):
        def target():
            box["client"] = run_controller(Gain(), address, name="gain", connect_timeout=10.0)
        box["t"] = threading.Thread(target=target)
        box["t"].start()
    summary = serve_plant(TinyPlant(), n_steps=n, endpoint=endpoint(kind), out_dir=out, on_listening=start,
                          step_deadline=5.0, connect_timeout=20.0)
    box["t"].join(10.0)
    assert box["client"].steps_answered == n and box["client"].bye.reason == "finished"
    return summary


@pytest.fixture(scope="module")
def memory_tiny(tmp_path_factory):
    return serve_with_thread_controller("memory", tmp_path_factory.mktemp("tiny") / "memory")


def test_handshake_and_steps_give_the_memory_trace(kind, tmp_path, memory_tiny):
    s = serve_with_thread_controller(kind, tmp_path / kind)
    assert s["complete"] and s["steps"] == 400 and s["transport"] == kind
    assert s["trace_sha256"] == memory_tiny["trace_sha256"]


BAD_CONTROLS = {  # payload sent for step 0 -> the ERROR code the plant answers with
    "wrong-step": encode_control(1, [0.5]),
    "wrong-length": encode_control(0, [0.5, 0.5]),
    "non-finite": encode_control(0, [math.nan]),
    "malformed": msgpack.packb([int(MsgType.CONTROL), 0, 1]),  # an integer where a float64 must be
    "malformed-bytes": b"\xc1",                                 # not msgpack at all
    "malformed-empty": b"",
}


@pytest.mark.parametrize("case", list(BAD_CONTROLS))
def test_a_bad_control_is_refused_with_its_error_code(kind, case, tmp_path):
    code = case.split("-")[0] if case.startswith("malformed") else case
    box: dict = {}

    def serve():
        try:
            serve_plant(TinyPlant(), n_steps=100, endpoint=endpoint(kind), out_dir=tmp_path / "plant",
                        on_listening=lambda a: box.setdefault("address", a), step_deadline=5.0,
                        connect_timeout=20.0)
        except RunFailed as e:
            box["failed"] = e
    t = threading.Thread(target=serve)
    t.start()
    deadline = time.monotonic() + 10
    while "address" not in box and time.monotonic() < deadline:
        time.sleep(0.01)
    conn = connect(box["address"], 10.0)
    try:
        handshake(conn, name="bad", role="controller", token=None, timeout=10.0)
        state = decode(conn.recv(5.0))
        assert state.type is MsgType.STATE and state.k == 0
        conn.send(BAD_CONTROLS[case])
        answer = decode(conn.recv(5.0))  # refused with its own code at once, not at the step deadline
        assert isinstance(answer, Error) and answer.code == code, answer
        raises_within(E.PeerClosed, 5.0 + LOAD_SLACK, conn.recv, 5.0)
    finally:
        conn.close()
        t.join(120.0 + LOAD_SLACK)  # the plant then closes its results (the trace writer has 120 s)
    assert not t.is_alive(), "the plant did not finish after refusing the CONTROL"
    err = box["failed"]
    assert f"[{code}]" in str(err) and "'bad'" in str(err) and err.step == 0


def run_with_process(kind, tmp_path, hurt, *, deadline: float):
    """serve_plant with a SlowGain controller process; `hurt(proc)` once 300 steps are done.
    Returns (RunFailed, seconds from the hurt to the failure)."""
    procs: list[subprocess.Popen] = []
    marks: dict = {}

    def progress(k):
        if k >= 300 and "hurt" not in marks:
            marks["hurt"] = time.monotonic()
            hurt(procs[0])

    try:
        with pytest.raises(RunFailed) as ei:
            serve_plant(TinyPlant(), n_steps=20_000, endpoint=endpoint(kind), out_dir=tmp_path / "plant",
                        step_deadline=deadline, connect_timeout=20.0, progress=progress,
                        on_listening=lambda a: procs.append(spawn(f"{KIT}:SlowGain", a, "victim")))
        return ei.value, time.monotonic() - marks["hurt"]
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.kill()
            p.wait(10)


def test_a_killed_controller_process_fails_the_run_at_once(process_kind, tmp_path):
    """At once: by the closed connection ([closed]), long before the step deadline could."""
    err, took = run_with_process(process_kind, tmp_path, lambda p: p.send_signal(signal.SIGKILL), deadline=60.0)
    assert took < 60.0, f"noticed {took:.2f} s after the kill (step deadline 60 s)"
    assert "'victim'" in str(err) and "[closed]" in str(err) and err.step >= 300


def test_a_frozen_controller_process_runs_into_the_step_deadline(process_kind, tmp_path):
    """The step deadline (1 s), not the start deadline (60 s) nor never."""
    err, took = run_with_process(process_kind, tmp_path, lambda p: p.send_signal(signal.SIGSTOP), deadline=1.0)
    assert 0.9 <= took < 1.0 + LOAD_SLACK, f"gave up {took:.2f} s after the freeze (step deadline 1 s)"
    assert "'victim'" in str(err) and "[timeout]" in str(err)
