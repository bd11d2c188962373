"""Replaying a wire recording: the recorded STATEs fed to a fresh controller process
(`against_controller`) or the recorded CONTROLs to the plant (`against_plant`), compared
value by value, the first divergence found. `plant-server replay` is
plant_server/commands/replay.py.
"""
from __future__ import annotations

import math
import subprocess
import sys
import time
from dataclasses import dataclass, replace

from protocol.messages import Activate, Deactivate, MsgType, State
from protocol.transports import listen

from .config.sets import toml_value
from .results.wire_recording import Recording

CONTROL = int(MsgType.CONTROL)


@dataclass
class Divergence:
    step: int
    signal: str
    recorded: float
    replayed: float


@dataclass
class ReplayResult:
    what: str
    compared: int
    first: Divergence | None
    max_abs_diff: float
    missing: int = 0

    def report(self) -> str:
        head = f"replay against {self.what}: {self.compared} steps compared, max |diff| {self.max_abs_diff:.3g}"
        if self.missing:
            head += f", {self.missing} recorded steps without a counterpart"
        if self.first is None:
            return head + "\nno divergence"
        d = self.first
        return (head + f"\nfirst divergence at step {d.step}, signal {d.signal!r}: recorded {d.recorded!r}, "
                f"replayed {d.replayed!r} (diff {d.replayed - d.recorded:.3g})")


class _Comparer:
    def __init__(self, names, rtol, atol):
        self.names, self.rtol, self.atol = names, rtol, atol
        self.first: Divergence | None = None
        self.max_diff = 0.0
        self.n = 0

    def compare(self, k, recorded, replayed) -> None:
        self.n += 1
        for i, (a, b) in enumerate(zip(recorded, replayed)):
            diff = abs(b - a)
            self.max_diff = max(self.max_diff, diff) if math.isfinite(diff) else math.inf
            if diff > self.atol + self.rtol * abs(a) and self.first is None:
                self.first = Divergence(k, self.names[i] if i < len(self.names) else f"#{i}", a, b)
        if len(recorded) != len(replayed) and self.first is None:
            self.first = Divergence(k, "length", float(len(recorded)), float(len(replayed)))


def against_plant(rec: Recording, *, rtol=0.0, atol=0.0) -> ReplayResult:
    """Feed the applied CONTROLs to a fresh plant built from the recorded scenario."""
    from .launch import build_plant
    from .config.scenario import scenario_from_dict
    run = rec.header.get("run", {})
    if "scenario" not in run:
        raise ValueError("the recording has no scenario in its header: it cannot rebuild the plant")
    sc = scenario_from_dict(run["scenario"], name=run.get("scenario_name", "replay"))
    plant = build_plant(sc)
    states, active = rec.states(), rec.active_by_step()
    controls = {conn: rec.controls(conn) for conn in set(active.values())}
    names = [m[0] for m in rec.header["measurements"]]
    cmp = _Comparer(names, rtol, atol)
    y = plant.reset()
    missing = 0
    for k in sorted(states):
        cmp.compare(k, states[k], y)
        u = controls.get(active.get(k), {}).get(k)
        if u is None:
            missing += 1
            break
        y = plant.step(list(u))
    return ReplayResult("plant", cmp.n, cmp.first, cmp.max_diff, missing)


def against_controller(rec: Recording, spec: str | None, sets: list[str], *, rtol=0.0, atol=0.0,
                       connect_timeout: float = 30.0) -> ReplayResult:
    """Serve the recorded STATE stream of one connection to a fresh controller process."""
    from .serving.admission import Admission
    conn = _first_active(rec)
    welcome = rec.welcomes[conn]
    spec = spec or conn
    stream = rec.state_stream(conn)
    recorded = rec.controls(conn)
    start = next((m.k for m in stream if isinstance(m, State)), 0)
    listener = listen("tcp://127.0.0.1:0")
    got = []

    def make_welcome(hello):
        return replace(welcome, session=welcome.session + "-replay", active=True, start_step=start)

    adm = Admission(listener, server_name="pantocosim replay", token=None, handshake_timeout=10.0,
                    make_welcome=make_welcome, on_admit=got.append, on_event=lambda *a, **k: None)
    adm.start()
    base = [f"{k}={toml_value(v)}" for k, v in _recorded_params(rec, conn).items()]
    cmd = [sys.executable, "-m", "controller_client", spec, "--endpoint", listener.address, "--name", conn,
           "--quiet"] + [x for s in base + list(sets) for x in ("--set", s)]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    cmp = _Comparer([c.name for c in welcome.controls], rtol, atol)
    try:
        deadline = time.monotonic() + connect_timeout
        while not got:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise ValueError(f"the controller {spec!r} did not connect: {proc.stdout.read().decode()[-400:]}")
            time.sleep(0.02)
        ch = got[0].channel
        for m in stream:
            if isinstance(m, State):
                ch.send_state(m.k, m.y)
                answer = ch.recv_step(welcome.step_deadline, CONTROL, step=m.k)
                if m.k in recorded:
                    cmp.compare(m.k, recorded[m.k], answer.values)
            elif isinstance(m, (Activate, Deactivate)) and m.k != start:
                ch.send(m)
        from protocol.messages import Bye
        ch.send(Bye("replay finished"))
        ch.close()
    finally:
        adm.stop()
        listener.close()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
    return ReplayResult(f"controller {spec!r} (recorded connection {conn!r})", cmp.n, cmp.first, cmp.max_diff)


def _recorded_params(rec: Recording, conn: str) -> dict:
    """The parameters the recorded run gave controller `conn` (its scenario says)."""
    sc = rec.header.get("run", {}).get("scenario", {})
    ctl = sc.get("controller", {})
    if ctl.get("name", "passive") == conn:
        return dict(ctl.get("params", {}))
    for s in sc.get("standby", []):
        if s.get("name", s.get("controller")) == conn:
            return dict(s.get("params", {}))
    return {}


def _first_active(rec: Recording) -> str:
    for conn, w in rec.welcomes.items():
        if w.active:
            return conn
    if rec.welcomes:
        return next(iter(rec.welcomes))
    raise ValueError("the recording holds no WELCOME: nothing to replay against")
