"""The server does what SPEC.md says where the two used to differ (issue 14, item 16): the HELLO
flags (§4.2), a SWAP to the controller already active (§4.8), a SWAP beyond the run (§4.7), the
order of the handshake checks (§6.4: auth before role and name, so a stranger without the token
learns nothing else). In one process on the memory transport with the real client loop; the
wire-level rules (duplicate-control, DEACTIVATE leave, ACTIVATE history) are in
tests/protocol/test_lockstep.py."""
from __future__ import annotations

import msgpack
import pytest
from tests.plant_server.serving.serving_kit import WAIT, Gain, Run, admin_asks_at, swap_result, wait_until

from protocol.auth import auth_tag
from protocol.messages import MsgType, Swap
from protocol.transports import connect

pytestmark = pytest.mark.processes

N = 200


def test_shadow_without_standby_connects_standby_and_shadows():
    run = Run(N, {"wait_for": ("a", "s")})
    run.controller("a")
    s = run.controller("s", Gain(bias=1.0), shadow=True)  # standby not set: shadow implies it
    outcome = run.serve()
    assert [c["name"] for c in outcome.controllers] == ["a"]
    assert s.result.welcome.active is False and [k for k, n, _ in run.rec.shadows if n == "s"] == list(range(N))


def test_standby_with_takeover_takes_over_at_the_next_boundary():
    def at_step_60():
        run.controller("t", standby=True, takeover=True)
        wait_until(lambda: run.server.roster.inbox, "the takeover's arrival")

    run = Run(N)
    run.controller("a", Gain(hold_at={60: at_step_60}))
    outcome = run.serve()
    assert [(c["name"], c["from_step"]) for c in outcome.controllers] == [("a", 0), ("t", 61)]


@pytest.mark.parametrize("swap, ok, reason", [
    (Swap("a"), True, "already active"),
    (Swap("a", 2 ** 62), False, "beyond the run's last step 199"),
    (Swap("a", N), False, "beyond the run's last step 199"),
])
def test_swap_answers(swap, ok, reason):
    box = {}
    run = Run(N)
    run.controller("a", Gain(hold_at={50: admin_asks_at(run, swap, box)}))
    outcome = run.serve()
    got = swap_result(box)
    assert outcome.steps == N and got and got.ok is ok and reason in got.reason, got
    assert not [e for e in run.rec.events if e["event"] == "swap"]  # nothing changed hands


def _hello(run, **fields):
    conn = connect(run.address, WAIT)
    try:
        sh = msgpack.unpackb(conn.recv(WAIT), raw=False)
        hello = {"protocol": "pantocosim/1", "role": "pilot", "name": "a,b", **fields}
        if "auth" in hello:
            hello["auth"] = auth_tag(hello["auth"], sh[1]["nonce"])
        conn.send(msgpack.packb([2, hello], use_bin_type=True))
        return msgpack.unpackb(conn.recv(WAIT), raw=False)
    finally:
        conn.close()


def test_a_stranger_without_the_token_hears_auth_before_anything_about_its_role_or_name():
    run = Run(N, {"token": b"secret"})
    run.server.admission.start()  # admission alone: no run needed to answer HELLOs
    try:
        assert _hello(run)[1]["code"] == "auth"  # a bad role and a bad name, but first: no token
        assert _hello(run, auth=b"secret")[1]["code"] == "role"  # then the role
        assert _hello(run, auth=b"secret", role="controller")[1]["code"] == "name"  # then the name
        assert _hello(run, auth=b"secret", role="observer", name="x")[0] == MsgType.WELCOME  # served (§4.13)
    finally:
        run.server.admission.stop()
        run.listener.close()


def test_a_doubled_control_over_tcp_is_duplicate_control(tmp_path):
    import time

    from tests.plant_server.serving.peer_kit import Raw, outcome, serve_in_process
    from plant_server.serving.options import RunFailed
    from protocol.framing import frame
    answers = []

    def attack(ep):
        raw = Raw(ep)
        raw.hello()
        raw.recv()  # STATE 0
        control = frame(msgpack.packb([6, 0, 0.0]))
        raw.send(control + control)  # the second one arrives after STATE 1 went out
        answers.append(outcome(raw.recv()))  # STATE 1
        answers.append(outcome(raw.recv()))

    with pytest.raises(RunFailed) as ei:
        serve_in_process(tmp_path, attack)
    time.sleep(0.1)
    assert answers == ["type 5", "duplicate-control"] and "[duplicate-control]" in str(ei.value)
