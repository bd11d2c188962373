"""Peers that misbehave, for the serving tests over real TCP: `Raw`, a socket that speaks frames by
hand (a HELLO of any content, half a frame, a doubled control), `outcome` naming the plant's
answer, `long_run` (a plant process in a long run with a real controller, for bad peers to try
to disturb), and `serve_in_process` (the quickstart plant served in this process, one attacker)."""
from __future__ import annotations

import socket
import threading

import msgpack

from protocol.framing import FrameBuffer, frame
from tests.kit import wait_for_rows
from tests.plant_server.run_kit import CI, controller, serve


class Raw:
    def __init__(self, ep: str):
        host, port = ep.removeprefix("tcp://").rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=10)
        self.buf = FrameBuffer()

    def send(self, data: bytes):
        self.sock.sendall(data)

    def recv(self):
        while (f := self.buf.next_frame()) is None:
            try:
                data = self.sock.recv(65536)
            except (ConnectionResetError, socket.timeout):
                return None
            if not data:
                return None
            self.buf.feed(data)
        return msgpack.unpackb(f, raw=False)

    def hello(self, name="raw", role="controller", **kw):
        sh = self.recv()
        self.send(frame(msgpack.packb([2, {"protocol": "pantocosim/1", "role": role, "name": name, **kw}])))
        return sh, self.recv()


def outcome(reply) -> str:
    if reply is None:
        return "closed"
    if reply[0] == 12:
        return reply[1]["code"]
    if reply[0] == 4:
        return "REJECT:" + reply[1]["code"]
    return f"type {reply[0]}"


def long_run(tmp_path_factory, handshake_timeout: float):
    """A fixture's body: a plant in a long run with a real controller; bad peers must not disturb it."""
    out = tmp_path_factory.mktemp("victim") / "victim"
    plant, ep = serve(out, "--set", "run.duration=600", "--set", f"run.handshake_timeout={handshake_timeout}")
    c = controller("passive", ep)
    wait_for_rows(out / "trace.csv", 200, timeout=60)
    yield plant, ep, out
    plant.kill(), c.kill()


def serve_in_process(tmp_path, attack):
    """The quickstart plant served in this process (real TCP); `attack(endpoint)` plays the peer."""
    from plant_server.api import serve_plant
    from plant_server.launch import build_plant
    from plant_server.config.scenario import load_scenario
    plant = build_plant(load_scenario(CI / "passive.toml"))
    return serve_plant(plant, n_steps=1000, out_dir=tmp_path,
                       on_listening=lambda ep: threading.Thread(target=attack, args=(ep,), daemon=True).start())
