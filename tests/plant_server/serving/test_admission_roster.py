"""Who gets in, as what: the Roster's decisions (pure), and Admission's handshake on a thread per
connection over the memory transport (version, auth, refusals, a WELCOME that cannot be sent)."""
import threading
import uuid

import pytest
from tests.plant_server.serving.serving_kit import WAIT, wait_until

from plant_server.serving.admission import Admission
from plant_server.serving.roster import Peer, Roster
from protocol import errors as E
from protocol.auth import NONCE_SIZE
from protocol.codec import decode, encode
from protocol.handshake import client_handshake
from protocol.messages import PROTOCOL, Hello, Reject, Welcome
from protocol.transports import connect, listen


def hello(name, **kw):
    return Hello(PROTOCOL, "controller", name, **kw)


def peer(name, **kw):
    return Peer(name, channel=None, hello=hello(name, **kw))


def welcome(active: bool) -> Welcome:
    return Welcome("s", 0.001, 0.0, 10, (), (), {}, "h", active)


# --- the roster ----------------------------------------------------------------------------


def test_the_first_active_controller_gets_step_0_and_the_next_is_busy():
    r = Roster()
    assert r.decide(hello("a")) == (True, 0)
    busy = r.decide(hello("b"))
    assert isinstance(busy, Reject) and busy.code == "busy" and "--standby" in busy.reason
    assert r.decide(hello("b", standby=True)) == (False, 0)  # standby, shadow, takeover: never busy
    assert r.decide(hello("c", shadow=True, standby=True)) == (False, 0)
    assert r.decide(hello("d", takeover=True)) == (False, 0)


def test_a_name_is_taken_while_promised_or_connected():
    r = Roster()
    r.decide(hello("a"))
    assert r.decide(hello("a", standby=True)).code == "name"  # promised to the pending WELCOME
    r.take_active(peer("a"))
    assert r.decide(hello("a", standby=True)).code == "name"  # connected
    r.drop(r.active)
    assert r.decide(hello("a", standby=True)) == (False, 0)  # gone: the name is free again


def test_a_welcome_that_never_arrived_frees_its_promise():
    r = Roster()
    r.decide(hello("a"))
    r.welcome_lost(hello("a"))
    assert r.decide(hello("b")) == (True, 0)


def test_a_vacancy_opens_at_the_lost_step_and_closes_when_taken():
    r = Roster()
    r.decide(hello("a"))
    r.take_active(peer("a"))
    assert r.vacancy_step is None and r.decide(hello("b")).code == "busy"
    r.open_vacancy(30)
    assert r.active is None and r.decide(hello("b")) == (True, 30)
    assert r.decide(hello("c")).code == "busy"  # b was promised the vacancy
    r.take_active(peer("b"))
    r.close_vacancy()
    assert r.decide(hello("c")).code == "busy"


def test_arrivals_and_swap_requests_wait_in_the_inbox_for_the_loop():
    r = Roster()
    p = peer("a")
    r.admit(p, active=True)
    assert r.arrived.is_set() and list(r.inbox) == [("peer", p, True)]


# --- admission -------------------------------------------------------------------------------


class Desk:
    """An Admission on a memory listener that welcomes whom `decide(hello)` lets in."""

    def __init__(self, decide=None, token=None):
        self.listener = listen(f"memory://admission-{uuid.uuid4().hex[:8]}")
        self.admitted, self.events, self.lost = [], [], []
        self.got = threading.Event()
        self.admission = Admission(
            self.listener, server_name="desk", token=token, handshake_timeout=WAIT,
            make_welcome=decide or (lambda h: welcome(h.name == "first")), on_admit=self._admit,
            on_event=lambda kind, **f: self.events.append((kind, f)), on_lost=self.lost.append)
        self.admission.start()

    def _admit(self, a):
        self.admitted.append(a)
        self.got.set()

    def kinds(self):
        return [k for k, _ in self.events]

    def close(self):
        self.admission.stop()
        self.listener.close()


@pytest.fixture
def desk():
    d = Desk()
    yield d
    d.close()


def test_an_accepted_hello_is_welcomed_and_handed_to_the_loop(desk):
    ch, w = client_handshake(connect(desk.listener.address, WAIT), name="first", role="controller", token=None,
                             timeout=WAIT)
    assert w.active is True
    assert desk.got.wait(WAIT)
    (a,) = desk.admitted
    assert a.hello.name == "first" and a.active is True and "controller 'first'" in a.channel.peer
    assert ("connected", {"peer": a.channel.peer, "role": "controller", "name": "first", "active": True}) \
        in desk.events
    ch.close()


def test_a_refusal_is_told_to_the_client_and_recorded():
    d = Desk(decide=lambda h: Reject("role", f"role {h.role!r} is not served"))
    try:
        with pytest.raises(E.Rejected, match=r"rejected \[role\]"):
            client_handshake(connect(d.listener.address, WAIT), name="x", role="observer", token=None, timeout=WAIT)
        wait_until(lambda: "rejected" in d.kinds(), "the rejected event")
        assert d.admitted == []
    finally:
        d.close()


def test_a_token_is_checked_before_anything_is_decided():
    asked = []
    d = Desk(decide=lambda h: asked.append(h) or welcome(True), token=b"secret")
    try:
        with pytest.raises(E.Rejected, match=r"\[auth\].*no auth"):
            client_handshake(connect(d.listener.address, WAIT), name="x", role="controller", token=None, timeout=WAIT)
        with pytest.raises(E.Rejected, match=r"\[auth\].*wrong auth"):
            client_handshake(connect(d.listener.address, WAIT), name="x", role="controller", token=b"guess",
                             timeout=WAIT)
        assert asked == []
        _, w = client_handshake(connect(d.listener.address, WAIT), name="x", role="controller", token=b"secret",
                                timeout=WAIT)
        assert w.active and [h.name for h in asked] == ["x"]
    finally:
        d.close()


def test_another_protocol_version_is_refused_with_both_versions(desk):
    conn = connect(desk.listener.address, WAIT)
    conn.recv(WAIT)  # SERVER_HELLO
    conn.send(encode(Hello("pantocosim/9", "controller", "x")))
    reply = decode(conn.recv(WAIT))
    assert isinstance(reply, Reject) and reply.code == "version" and "pantocosim/9" in reply.reason
    assert PROTOCOL in reply.reason


def test_garbage_instead_of_hello_is_a_bad_handshake_and_the_desk_goes_on(desk):
    conn = connect(desk.listener.address, WAIT)
    assert len(conn.recv(WAIT)) > NONCE_SIZE  # SERVER_HELLO carries the nonce
    conn.send(b"\xc1")  # not msgpack
    with pytest.raises(E.PeerClosed):
        while True:
            conn.recv(WAIT)  # an ERROR, then the close
    wait_until(lambda: "bad_handshake" in desk.kinds(), "the bad_handshake event")
    client_handshake(connect(desk.listener.address, WAIT), name="first", role="controller", token=None, timeout=WAIT)
    assert desk.got.wait(WAIT)


def test_a_client_gone_before_its_welcome_frees_what_was_promised():
    gone = threading.Event()

    def decide(h):
        gone.wait(WAIT)  # the client closes while the desk decides
        return welcome(True)

    d = Desk(decide=decide)
    try:
        conn = connect(d.listener.address, WAIT)
        conn.recv(WAIT)
        conn.send(encode(hello("leaver")))
        conn.close()
        gone.set()
        wait_until(lambda: d.lost, "on_lost")
        assert d.lost[0].name == "leaver" and d.admitted == [] and "bad_handshake" in d.kinds()
    finally:
        d.close()
