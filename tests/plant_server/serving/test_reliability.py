"""Faults, bad input and security, with real processes and raw sockets."""
import json
import os
import random
import signal
import socket
import subprocess
import time
from pathlib import Path

import msgpack
import pytest

from tests.kit import LOAD_SLACK, ROOT, wait_for_rows
from tests.plant_server.run_kit import controller, events, py, serve, summary, trace_steps
from tests.plant_server.serving.peer_kit import Raw, long_run, outcome, serve_in_process
from protocol.auth import auth_tag
from protocol.framing import frame

pytestmark = pytest.mark.processes

CI = ROOT / "scenarios" / "ci"
CORPUS = json.loads((Path(__file__).parent / "corpus" / "bad_frames.json").read_text())


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref"
    r = subprocess.run(py("plant_server", "run", str(CI / "passive.toml"), "--out", str(out), "--no-plots",
                          "--quiet", "--set", "run.duration=20", "--set", "run.connect_timeout=120"),
                       capture_output=True, text=True, timeout=600)
    # hang guards, not speeds: at load 30-50 (two xdist workers among other suites) the spawned
    # controller took over 30 s to connect, and the 20,000 steps over 120 s
    assert r.returncode == 0, r.stderr
    return summary(out)


# --- loss policies --------------------------------------------------------------------------


def test_hold_resumes_with_a_restarted_controller_and_loses_no_step(tmp_path, uninterrupted):
    out = tmp_path / "hold"
    plant, ep = serve(out, "--set", "run.duration=20", "--set", 'run.on_controller_loss="hold"')
    c = controller("passive", ep)
    wait_for_rows(out / "trace.csv", random.Random(1).randint(1000, 8000), timeout=60)
    c.send_signal(signal.SIGKILL)
    c.wait()
    c = controller("passive", ep)  # the same name rejoins the holding plant
    assert plant.wait(120) == 0, plant.stderr.read()
    assert c.wait(10) == 0
    assert trace_steps(out) == list(range(20000))
    kinds = [e["event"] for e in events(out)]
    assert "controller_lost" in kinds and "hold" in kinds and "resume" in kinds
    assert summary(out)["trace_sha256"] == uninterrupted["trace_sha256"]


def test_fallback_takes_over_at_the_next_step_and_says_so(tmp_path):
    out = tmp_path / "fb"
    plant, ep = serve(out, "--set", "run.duration=20", "--set", 'run.on_controller_loss="fallback"',
                      scenario=CI / "pd.toml")
    c = controller("pd", ep, "--set", "kp=2000.0", "--set", "kd=100.0")
    wait_for_rows(out / "trace.csv", 3000, timeout=60)
    c.send_signal(signal.SIGKILL)
    assert plant.wait(120) == 0, plant.stderr.read()
    assert trace_steps(out) == list(range(20000))
    tl = summary(out)["controllers"]
    assert [x["name"] for x in tl] == ["pd", "fallback:passive"] and tl[1]["from_step"] == tl[0]["to_step"] + 1
    fb = [e for e in events(out) if e["event"] == "fallback"]
    assert fb and fb[0]["lost"] == "pd" and fb[0]["step"] == tl[1]["from_step"]


def test_abort_exits_within_the_deadline_naming_controller_and_step(tmp_path):
    out = tmp_path / "abort"
    plant, ep = serve(out, "--set", "run.duration=600", "--set", "run.step_deadline=1.0")
    c = controller("passive", ep)
    wait_for_rows(out / "trace.csv", random.Random(2).randint(500, 5000), timeout=60)
    c.send_signal(signal.SIGSTOP)  # hung, not dead: only the deadline can tell
    t0 = time.time()
    try:
        assert plant.wait(60) == 1
    finally:
        c.send_signal(signal.SIGCONT)
        c.kill()
    lost = [e for e in events(out) if e["event"] == "controller_lost"][0]
    assert lost["wall"] - t0 < 1.0 + LOAD_SLACK  # the step deadline, not the 600 s run
    assert "deadline 1 s" in lost["error"] and "p99 step time so far" in lost["error"]
    err = plant.stderr.read()
    assert f"lost at step {lost['step']}" in err and "'passive'" in err


def test_chaos_ten_kills_and_restarts_lose_nothing(tmp_path, uninterrupted):
    out = tmp_path / "chaos"
    plant, ep = serve(out, "--set", "run.duration=20", "--set", 'run.on_controller_loss="hold"')
    rnd = random.Random(7)
    marks = sorted(rnd.sample(range(500, 19000), 10))
    c = controller("passive", ep)
    for m in marks:
        wait_for_rows(out / "trace.csv", m, timeout=60)
        c.send_signal(signal.SIGKILL)
        c.wait()
        c = controller("passive", ep)
    assert plant.wait(180) == 0, plant.stderr.read()
    steps = trace_steps(out)
    assert steps == list(range(20000))  # zero steps lost or duplicated
    # A kill lands on a controller the plant has taken, or on one still starting (the plant ran
    # past the next mark before the kill): only the first are losses, and each one is held and
    # resumed. So 1 to 10 losses, and as many holds and resumes.
    kinds = [e["event"] for e in events(out)]
    lost = kinds.count("controller_lost")
    assert 1 <= lost <= 10 and kinds.count("hold") == lost and kinds.count("resume") == lost, kinds
    s = summary(out)
    assert s["trace_sha256"] == uninterrupted["trace_sha256"]
    assert s["contact_force"] == uninterrupted["contact_force"]


# --- the plant dying ----------------------------------------------------------------------------


def test_killed_plant_leaves_a_readable_partial_run_and_the_controller_says_so(tmp_path):
    out = tmp_path / "dead"
    plant, ep = serve(out, "--set", "run.duration=600")
    c = controller("passive", ep)
    wait_for_rows(out / "trace.csv", 3000, timeout=60)  # 3000 rows: steps 0 to 2999
    plant.send_signal(signal.SIGKILL)
    assert c.wait(30) == 1
    err = c.stderr.read()  # noticed by the closed connection, not by its step deadline
    assert "plant 'pantocosim passive'" in err and ("connection lost" in err or "peer closed" in err), err
    time.sleep(0.5)  # the trace writer finishes what it was handed
    r = subprocess.run(py("plant_server", "report", str(out), "--no-plots"), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s = summary(out)
    assert s["complete"] is False and s["last_complete_step"] >= 2999
    assert trace_steps(out) == list(range(s["last_complete_step"] + 1))
    assert s["contact_force"]["mean"] is not None


# --- bad input ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def running_plant(tmp_path_factory):
    yield from long_run(tmp_path_factory, 2.0)


@pytest.mark.parametrize("case", [c for c in CORPUS if c["phase"] == "handshake"], ids=lambda c: c["name"])
def test_bad_frames_from_a_raw_socket_get_the_right_answer_and_disturb_nothing(running_plant, case):
    plant, ep, out = running_plant
    raw = Raw(ep)
    raw.recv()  # SERVER_HELLO
    raw.send(bytes.fromhex(case["hex"]))
    if case["expect"] == "closed":
        raw.sock.shutdown(socket.SHUT_WR)
    assert outcome(raw.recv()) == case["expect"]
    n = len(trace_steps(out))
    wait_for_rows(out / "trace.csv", n + 200, timeout=30)  # the active run goes on
    assert plant.poll() is None


@pytest.mark.parametrize("case", [c for c in CORPUS if c["phase"] == "step"], ids=lambda c: c["name"])
def test_bad_frames_from_the_active_controller_end_the_run_cleanly(tmp_path, case):
    from plant_server.serving.options import RunFailed
    answers = []

    def attack(ep):
        raw = Raw(ep)
        raw.hello()
        raw.recv()  # STATE 0
        raw.send(bytes.fromhex(case["hex"]))
        answers.append(outcome(raw.recv()))

    with pytest.raises(RunFailed) as ei:
        serve_in_process(tmp_path, attack)
    time.sleep(0.1)
    assert answers == [case["expect"]]
    assert f"[{case['expect']}]" in str(ei.value) and "'raw'" in str(ei.value) and "step 0" in str(ei.value)


def test_the_plant_process_never_prints_a_traceback_for_a_bad_peer(tmp_path):
    out = tmp_path / "bad"
    plant, ep = serve(out, "--set", "run.duration=10")
    raw = Raw(ep)
    raw.hello()
    raw.recv()
    raw.send(bytes.fromhex(CORPUS[-1]["hex"]))
    assert outcome(raw.recv()) == CORPUS[-1]["expect"]
    assert plant.wait(30) == 1
    err = plant.stderr.read()
    assert "Traceback" not in err and "run failed" in err and "'raw'" in err


def test_slow_loris_runs_into_the_handshake_deadline(running_plant):
    plant, ep, out = running_plant
    raw = Raw(ep)
    raw.recv()
    raw.send(b"\x00\x00\x00\x40" + b"\x92")  # promises 64 bytes, sends 1
    raw.sock.settimeout(2.0 + 2 * LOAD_SLACK)  # without the plant's deadline: over the bound below
    t0 = time.monotonic()
    assert outcome(raw.recv()) in ("timeout", "closed")
    assert time.monotonic() - t0 < 2.0 + LOAD_SLACK  # the handshake deadline (2 s), not never
    ev = [e for e in events(out) if e["event"] == "bad_handshake"]
    assert ev and "unfinished frame are pending" in ev[-1]["error"]


# --- security ----------------------------------------------------------------------------------


TOKEN = "s3cret-for-tests"


@pytest.fixture
def token_plant(tmp_path):
    env = dict(os.environ, PANTOCOSIM_TOKEN=TOKEN)
    out = tmp_path / "auth"
    plant, ep = serve(out, "--set", "run.duration=600", env=env)
    yield plant, ep, out, env
    plant.kill()


def test_no_token_is_rejected(token_plant):
    plant, ep, out, env = token_plant
    _, reply = Raw(ep).hello()
    assert outcome(reply) == "REJECT:auth" and "no auth" in reply[1]["reason"]


def test_wrong_token_is_rejected(token_plant):
    plant, ep, out, env = token_plant
    raw = Raw(ep)
    sh = raw.recv()
    raw.send(frame(msgpack.packb([2, {"protocol": "pantocosim/1", "role": "controller", "name": "x",
                                      "auth": auth_tag(b"wrong", sh[1]["nonce"])}], use_bin_type=True)))
    assert outcome(raw.recv()) == "REJECT:auth"


def test_a_replayed_hello_is_rejected(token_plant):
    plant, ep, out, env = token_plant
    first = Raw(ep)
    sh = first.recv()
    good = frame(msgpack.packb([2, {"protocol": "pantocosim/1", "role": "admin", "name": "ops",
                                    "auth": auth_tag(TOKEN.encode(), sh[1]["nonce"])}], use_bin_type=True))
    first.send(good)
    assert first.recv()[0] == 3  # the genuine HELLO is welcome
    second = Raw(ep)
    second.recv()  # a fresh nonce
    second.send(good)  # the captured bytes, replayed
    assert outcome(second.recv()) == "REJECT:auth"


def test_the_right_token_from_a_file_gets_in_and_swaps_need_it(token_plant, tmp_path):
    plant, ep, out, env = token_plant
    tf = tmp_path / "token"
    tf.write_text(f"  {TOKEN}\n")
    env2 = {k: v for k, v in env.items() if k != "PANTOCOSIM_TOKEN"}
    env2["PANTOCOSIM_TOKEN_FILE"] = str(tf)
    c = controller("passive", ep, env=env2)
    wait_for_rows(out / "trace.csv", 100, timeout=60)
    no_env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN")}
    r = subprocess.run(py("plant_server", "swap", "--endpoint", ep, "--to", "passive"), capture_output=True,
                       text=True, timeout=60, env=no_env)
    assert r.returncode == 1 and "rejected [auth]" in r.stderr
    c.kill()


@pytest.mark.parametrize("transport", ["tcp", "zenoh"])
def test_the_corpus_of_bad_controls_gets_the_same_answers_over_every_transport(tmp_path, transport):
    """The step-phase corpus through a raw Connection of each transport (Zenoh carries the
    payload without the length prefix): each bad CONTROL ends the run with its own code."""
    import threading
    from plant_server.api import serve_plant
    from plant_server.launch import build_plant
    from plant_server.config.scenario import load_scenario
    from plant_server.serving.options import RunFailed
    from protocol.handshake import client_handshake
    from protocol.transports import connect
    plant = build_plant(load_scenario(CI / "passive.toml"))
    for i, case in enumerate(c for c in CORPUS if c["phase"] == "step"):
        answers = []

        def attack(ep, case=case):
            conn = connect(ep, 10.0)
            ch, _ = client_handshake(conn, name="raw", role="controller", token=None, timeout=10.0)
            conn.recv(10.0)  # STATE 0, below the channel: what follows is not ours to check
            conn.send(bytes.fromhex(case["hex"])[4:])
            try:
                answers.append(msgpack.unpackb(conn.recv(10.0), raw=False)[1]["code"])
            except Exception as e:  # noqa: BLE001 - the assertion below says what was expected
                answers.append(repr(e))
            conn.close()

        with pytest.raises(RunFailed) as ei:
            serve_plant(plant, n_steps=100, endpoint=f"{transport}://127.0.0.1:0", out_dir=tmp_path / str(i),
                        on_listening=lambda ep: threading.Thread(target=attack, args=(ep,), daemon=True).start())
        time.sleep(0.05)
        assert answers == [case["expect"]], case["name"]
        assert f"[{case['expect']}]" in str(ei.value)


def test_a_bad_shadow_and_a_bad_admin_do_not_disturb_the_active_run(running_plant):
    plant, ep, out = running_plant
    shadow = Raw(ep)
    _, welcome = shadow.hello(name="bad-shadow", shadow=True)
    assert welcome[0] == 3 and welcome[1]["active"] is False
    state = shadow.recv()
    assert state[0] == 5  # a shadow gets every STATE…
    shadow.send(frame(msgpack.packb([6, state[1], float("nan")])))
    assert outcome(shadow.recv()) == "non-finite"  # …and is dropped for a bad answer
    admin = Raw(ep)
    _, welcome = admin.hello(name="bad-admin", role="admin")
    assert welcome[0] == 3
    admin.send(frame(msgpack.packb([6, 0, 0.0])))  # an admin never sends CONTROL
    assert outcome(admin.recv()) == "unexpected"
    n = len(trace_steps(out))
    wait_for_rows(out / "trace.csv", n + 200, timeout=30)
    assert plant.poll() is None
    kinds = {e["event"] for e in events(out)}
    assert "controller_dropped" in kinds and "admin_error" in kinds and "controller_lost" not in kinds
