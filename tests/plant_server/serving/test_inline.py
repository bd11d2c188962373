"""The inline transport: the controller called in the plant's own thread, through the same
Channels (codec, lockstep machine) as any transport. Same traces as the memory transport;
the same errors, told the same way."""
import json
import threading

import pytest

from controller_client.client import run_controller
from controller_client.inline import InlineController
from mass_spring import MassSpring, PDController
from plant_server.api import serve_plant
from plant_server.serving.options import RunFailed
from protocol import errors as E
from protocol.channel import Channel
from protocol.codec import decode, encode_state
from protocol.endpoints import parse_endpoint
from protocol.lockstep import Side
from protocol.messages import PROTOCOL, ControlSignal, ServerHello, Signal, Welcome
from protocol.transports import listen

N = 800


def inline_run(tmp_path, controller, name="inline", n=N, **kw):
    clients = []
    summary = serve_plant(MassSpring(), n_steps=n, endpoint=f"inline://{name}-{tmp_path.name}",
                          out_dir=tmp_path / name,
                          on_listening=lambda a: clients.append(InlineController(controller, a, name="msd-pd")), **kw)
    return summary, clients[0]


@pytest.mark.processes
def test_inline_gives_the_memory_trace_bit_for_bit(tmp_path):
    inline, client = inline_run(tmp_path, PDController())
    t = threading.Thread(target=lambda: run_controller(PDController(), f"memory://m-{tmp_path.name}", name="msd-pd"))
    mem = serve_plant(MassSpring(), n_steps=N, endpoint=f"memory://m-{tmp_path.name}", out_dir=tmp_path / "mem",
                      on_listening=lambda a: t.start())
    t.join(5)
    assert inline["complete"] and inline["transport"] == "inline" and inline["steps"] == N
    assert inline["trace_sha256"] == mem["trace_sha256"]
    assert client.error is None and client.result.steps_answered == N and client.result.bye.reason == "finished"
    assert client.conn.closed


class Crashes(PDController):
    def __call__(self, k, y):
        if k == 5:
            raise ZeroDivisionError("a bug in the controller")
        return super().__call__(k, y)


class Short(PDController):
    def __call__(self, k, y):
        return [] if k == 3 else super().__call__(k, y)


@pytest.mark.parametrize("controller,step,words", [
    (Crashes(), 5, "crashed: ZeroDivisionError"),
    (Short(), 3, "returned [] for step 3: it must return 1 finite value"),
])
@pytest.mark.processes
def test_a_failing_inline_controller_tells_the_plant_through_the_protocol(tmp_path, controller, step, words):
    with pytest.raises(RunFailed, match=f"'msd-pd' lost at step {step}") as ei:
        inline_run(tmp_path, controller)
    assert words in str(ei.value)
    lost = [json.loads(x) for x in (tmp_path / "inline" / "events.jsonl").read_text().splitlines()
            if '"controller_lost"' in x]
    assert lost and lost[0]["error_type"] == "PeerError" and lost[0]["step"] == step  # an ERROR it sent


def test_the_inline_client_checks_what_the_plant_sends_with_the_lockstep_machine():
    """A plant that skips a step: the inline controller answers ERROR wrong-step, as over TCP."""
    ep = parse_endpoint("inline://checks")
    listener = listen(ep)
    try:
        client = InlineController(PDController(), str(ep), name="c")
        conn = listener.accept(1.0)
        plant = Channel(conn, Side.SERVER)
        plant.send(ServerHello(PROTOCOL, "test plant", b"n" * 16))
        assert plant.recv(0.0).name == "c"  # its HELLO was there when send returned
        plant.send(Welcome("s", 0.001, 0.0, 10, (Signal("x", "m"), Signal("v", "m/s")),
                           (ControlSignal("force", "N", -50.0, 50.0),), {}, "", True))
        conn.send(encode_state(1, [0.0, 0.0]))  # step 0 is due: a wrong step
        answer = decode(conn.recv(0.0))
        assert answer.type.name == "ERROR" and answer.code == "wrong-step"
        assert isinstance(client.error, E.WrongStep) and client.conn.closed
        with pytest.raises(E.PeerClosed):
            conn.recv(0.0)
    finally:
        listener.close()
