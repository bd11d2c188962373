"""Observers (SPEC.md §4.13) with real sockets and a real controller process: copies of every
STATE and CONTROL, a slow observer that loses steps and is told how many (or, without
HELLO watch, is closed with ERROR too-slow), the token as for every role, and the table's
observer rules."""
import json
import threading
import time

import pytest

from tests.kit import EXAMPLE, spawn_controller, wait_for_rows
from mass_spring import MassSpring
from plant_server.api import serve_plant
from protocol import errors as E
from protocol.handshake import client_handshake
from protocol.lockstep import Lockstep, Side, St
from protocol.messages import (PROTOCOL, Bye, Control, ControlSignal, Hello, Notice, ServerHello, Signal, State,
                               Welcome)
from protocol.transports import connect

pytestmark = pytest.mark.processes

TOKEN = b"observer-test-token"


def events(out):
    return [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]


def trace_rows(out) -> dict[int, list[float]]:
    lines = (out / "trace.csv").read_text().splitlines()[1:]
    return {int(r.split(",")[0]): [float(v) for v in r.split(",")[2:5]] for r in lines}  # x, v, u


def observed_run(tmp_path, n, *, watch=True, read_after_rows=None, token=None, hello_token="same"):
    """serve_plant with one observer (connected before the controller starts) and the PD
    example as a process. The observer reads nothing until the trace has `read_after_rows`."""
    out = tmp_path / "run"
    got, box, procs = [], {}, []

    def observe(address):
        try:
            conn = connect(address, 10.0)
            ch, _ = client_handshake(conn, name="eye", role="observer", watch=watch, timeout=10.0,
                                     token=token if hello_token == "same" else hello_token)
        except E.PantocosimError as e:
            box["error"] = e
            return
        if read_after_rows is not None:
            wait_for_rows(out / "trace.csv", read_after_rows, timeout=120.0)
        try:
            while not got or not isinstance(got[-1], Bye):
                got.append(ch.recv(60.0))
        except E.PantocosimError as e:
            box["error"] = e
        finally:
            ch.close()

    def start(address):
        obs = threading.Thread(target=observe, args=(address,), daemon=True)
        obs.start()

        def controller_after_observer():  # the run starts once the observer is in (or refused)
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and "error" not in box:
                if (out / "events.jsonl").exists() and '"role": "observer"' in (out / "events.jsonl").read_text():
                    break
                time.sleep(0.01)
            env = {"PANTOCOSIM_TOKEN": TOKEN.decode()} if token else {}
            import os
            procs.append(spawn_controller(f"{EXAMPLE}:PDController", address, "--name", "pd",
                                          env=dict(os.environ, **env)))
        threading.Thread(target=controller_after_observer, daemon=True).start()
        box["thread"] = obs

    summary = serve_plant(MassSpring(), n_steps=n, out_dir=out, on_listening=start, token=token,
                          connect_timeout=60.0)
    box["thread"].join(60.0)
    for p in procs:
        p.wait(30)
    return summary, got, box.get("error"), out


def test_an_observer_gets_a_copy_of_every_step_and_the_run_goes_on_unchanged(tmp_path):
    summary, got, error, out = observed_run(tmp_path, 3000)
    assert error is None and summary["complete"] and isinstance(got[-1], Bye)
    assert isinstance(got[0], Notice) and got[0] == Notice(0, "pd")  # before the first step: who is active
    states = [m for m in got if isinstance(m, State)]
    controls = [m for m in got if isinstance(m, Control)]
    assert [m.k for m in states] == list(range(3000)) == [m.k for m in controls]  # joined before step 0
    rows = trace_rows(out)
    for s, c in zip(states, controls):  # bit for bit what the plant sent and applied
        assert [*s.y, *c.u] == rows[s.k]
    finished = [e for e in events(out) if e["event"] == "observer_finished"]
    assert finished == [dict(finished[0], name="eye", dropped=0)]


def test_a_slow_observer_loses_steps_and_is_told_exactly_how_many(tmp_path):
    summary, got, error, out = observed_run(tmp_path, 20000, read_after_rows=8000)
    assert error is None and summary["complete"] and summary["steps"] == 20000 and isinstance(got[-1], Bye)
    told, last_k, gaps = 0, None, 0
    for i, m in enumerate(got):
        if isinstance(m, State):
            if last_k is not None and m.k != last_k + 1:
                gaps += 1
                assert isinstance(got[i - 1], Notice) and got[i - 1].dropped == m.k - last_k - 1
            assert isinstance(got[i + 1], Control) and got[i + 1].k == m.k
            last_k = m.k
        elif isinstance(m, Notice):
            told += m.dropped
    assert gaps >= 1 and told > 0  # it did not read while 8000 steps went by: the queue holds 2000
    assert last_k == 19999  # what it got last is the run's last step
    finished = [e for e in events(out) if e["event"] == "observer_finished"]
    assert finished and finished[0]["dropped"] == told


def test_a_slow_observer_without_watch_is_closed_with_too_slow(tmp_path):
    # STATEs only: half the bytes of a watching observer's steps, twice the steps in the buffers
    summary, got, error, out = observed_run(tmp_path, 30000, watch=False, read_after_rows=20000)
    assert summary["complete"] and summary["steps"] == 30000
    assert isinstance(error, E.PeerError) and "too-slow" in str(error) and "watch" in str(error)
    states = [m for m in got if isinstance(m, State)]
    assert states and all(b.k == a.k + 1 for a, b in zip(states, states[1:]))  # never a gap: closed instead
    assert not any(isinstance(m, (Control, Notice)) for m in got)  # v1 observer: STATEs only
    assert any(e["event"] == "observer_dropped" and e["reason"] == "too-slow" for e in events(out))


def test_an_observer_needs_the_token_when_the_plant_has_one(tmp_path):
    out = tmp_path / "run"
    summary, got, error, out = observed_run(tmp_path, 500, token=TOKEN, hello_token=None)
    assert isinstance(error, E.Rejected) and "[auth]" in str(error) and summary["complete"]
    assert any(e["event"] == "rejected" and e["code"] == "auth" for e in events(out))


# --- the table's observer rules (SPEC.md §5.2, §5.4) -----------------------------------------

def observing() -> Lockstep:
    m = Lockstep(Side.CLIENT, "plant")
    m.receive(ServerHello(PROTOCOL, "p", b"n" * 16))
    m.send(Hello(PROTOCOL, "observer", "eye", watch=True))
    m.receive(Welcome("s", 0.001, 0.0, 100, (Signal("x", "m"),), (ControlSignal("f", "N", -1.0, 1.0),), {}, "",
                      False))
    assert m.state is St.OBSERVING
    return m


def test_an_observer_takes_state_control_pairs_and_a_notice_lets_the_next_state_skip():
    m = observing()
    m.receive(Notice(0, "pd"))
    m.receive(State(7, (0.0,)))  # joined mid-run: any first k
    m.receive(Control(7, (0.5,)))
    m.receive(State(8, (0.0,)))
    with pytest.raises(E.WrongStep):
        observing_after(8).receive(State(10, (0.0,)))  # a gap without a NOTICE
    m.receive(Notice(3, "pd"))
    m.receive(State(12, (0.0,)))
    assert m.state is St.OBSERVING


def observing_after(k: int) -> Lockstep:
    m = observing()
    m.receive(State(k, (0.0,)))
    return m


def test_an_observer_refuses_a_control_copy_of_another_step_or_twice():
    m = observing_after(4)
    with pytest.raises(E.WrongStep):
        m.receive(Control(3, (0.5,)))
    m = observing_after(4)
    m.receive(Control(4, (0.5,)))
    with pytest.raises(E.DuplicateControl):
        m.receive(Control(4, (0.5,)))
    with pytest.raises(E.MalformedMessage):
        observing().receive(Notice(-1))
    with pytest.raises(E.LocalProtocolError, match="unexpected"):  # an observer never sends
        observing_after(4).send(Control(4, (0.5,)))
