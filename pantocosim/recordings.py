"""`pantocosim.load_recording`: a run's wire recording (recording.msgpack), frame by frame."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from plant_server.results.format import RECORDING_FILE
from plant_server.results.wire_recording import iter_records
from protocol.codec import decode


@dataclass(frozen=True)
class Frame:
    """One frame as it crossed the wire: `t` (monotonic s), `direction` "tx" (plant -> peer)
    or "rx" (a raw+tcp peer's bare frames: "raw-tx", "raw-rx"), `connection` (the peer), `k`
    (the step, None for the handshake), `payload` (the bytes), `message` (decoded:
    protocol.messages.State, Control, Welcome, ...; None for a raw frame)."""
    t: float
    direction: str
    connection: str
    k: int | None
    payload: bytes

    @property
    def message(self) -> Any:
        return None if self.direction.startswith("raw") else decode(self.payload)


class RecordingFrames:
    """Iterable over the frames of a recording (read as it goes; a file cut by a crash ends at
    its last complete frame); `header` is the recording's header map."""

    def __init__(self, path: Path):
        self.path = path
        self.header, _ = iter_records(path)

    def __iter__(self) -> Iterator[Frame]:
        _, records = iter_records(self.path)
        for t, d, conn, k, payload in records:
            yield Frame(t, d, conn, k, payload)


def load_recording(path) -> RecordingFrames:
    """Frames of `path` (a recording.msgpack, or a results folder holding one)."""
    p = Path(path)
    return RecordingFrames(p / RECORDING_FILE if p.is_dir() else p)
