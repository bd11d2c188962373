"""Reading a wire recording (recording.msgpack): a header map, then one record per frame,
[t_mono, direction, connection, k, payload], direction "tx" (plant -> peer) or "rx".
A recording cut short by a crash reads up to its last complete record."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import msgpack

from plant_server.results.format import RECORDING_FILE, RECORDING_KIND
from protocol.codec import decode
from protocol.messages import Activate, Control, Deactivate, State, Welcome


@dataclass
class Recording:
    header: dict
    records: list                                  # [t, dir, conn, k, payload]
    welcomes: dict[str, Welcome] = field(default_factory=dict)

    def active_by_step(self) -> dict[int, str]:
        """The connection whose CONTROL was applied at each step, from WELCOME and ACTIVATE."""
        first: dict[str, int] = {}
        changes: list[tuple[int, str]] = []
        for t, d, conn, k, payload in self.records:
            if d != "tx":
                continue
            m = decode(payload)
            if isinstance(m, Welcome) and m.active:
                changes.append((m.start_step, conn))
            elif isinstance(m, Activate):
                changes.append((m.k, conn))
            elif isinstance(m, State):
                first.setdefault(conn, m.k)
        changes.sort()
        steps = sorted({k for _, d, _, k, _ in self.records if d == "tx" and k is not None})
        out, i, who = {}, 0, None
        for k in steps:
            while i < len(changes) and changes[i][0] <= k:
                who = changes[i][1]
                i += 1
            if who is not None:
                out[k] = who
        return out

    def states(self, conn: str | None = None) -> dict[int, tuple]:
        """STATE k -> y as sent (to `conn`, or to anyone: every copy of a step is the same)."""
        out = {}
        for t, d, c, k, payload in self.records:
            if d == "tx" and (conn is None or c == conn) and k is not None and k not in out:
                m = decode(payload)
                if isinstance(m, State):
                    out[m.k] = m.y
        return out

    def controls(self, conn: str) -> dict[int, tuple]:
        out = {}
        for t, d, c, k, payload in self.records:
            if d == "rx" and c == conn:
                m = decode(payload)
                if isinstance(m, Control):
                    out[m.k] = m.u
        return out

    def state_stream(self, conn: str) -> list[tuple[int, tuple]]:
        """What `conn` was sent per step, in order, with the ACTIVATE/DEACTIVATE between."""
        out = []
        for t, d, c, k, payload in self.records:
            if d == "tx" and c == conn:
                m = decode(payload)
                if isinstance(m, (State, Activate, Deactivate)):
                    out.append(m)
        return out


def iter_records(path: str | Path):
    """(header, iterator over the [t, dir, conn, k, payload] records), read as they are taken
    (a recording of a long run need not fit in memory)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording (runs write DIR/{RECORDING_FILE})")
    fh = open(path, "rb")
    items = iter(msgpack.Unpacker(fh, raw=False, max_buffer_size=1 << 30))
    try:
        header = next(items)
    except (StopIteration, ValueError):
        fh.close()
        raise ValueError(f"{path}: empty recording") from None
    if not isinstance(header, dict) or header.get("kind") != RECORDING_KIND:
        fh.close()
        raise ValueError(f"{path}: not a pantocosim recording (no header)")

    def records():
        with fh:
            try:
                for r in items:
                    if isinstance(r, list) and len(r) == 5:
                        yield r
            except ValueError:  # a record cut short by a crash ends the recording
                return
    return header, records()


def read_recording(path: str | Path) -> Recording:
    header, records = iter_records(path)
    rec = Recording(header, list(records))
    for t, d, conn, k, payload in rec.records:
        if d == "tx" and payload[:2] == b"\x92\x03":  # [3, {...}]: a WELCOME
            m = decode(payload)
            if isinstance(m, Welcome):
                rec.welcomes[conn] = m
    return rec
