"""Length-prefixed frames over a byte stream (TCP): 4-byte big-endian unsigned length,
then that many payload bytes. Pure: the buffer is fed whatever the socket returned,
in any split, and hands back whole payloads.
"""
from __future__ import annotations

import struct

from .errors import FrameTooLarge, MalformedMessage

DEFAULT_MAX_FRAME = 1 << 20  # 1 MiB: a WELCOME with a big model description fits easily
HEADER = struct.Struct(">I")
HEADER_SIZE = HEADER.size


def frame(payload: bytes, max_frame: int = DEFAULT_MAX_FRAME) -> bytes:
    if len(payload) > max_frame:
        from .errors import LocalProtocolError
        raise LocalProtocolError(f"refusing to send a {len(payload)}-byte frame: the limit is {max_frame} bytes")
    return HEADER.pack(len(payload)) + payload


class FrameBuffer:
    """Accumulates stream bytes; `next_frame()` returns one payload or None if incomplete.

    The length prefix is checked against the limit as soon as its 4 bytes are in, so an
    oversize announcement is an error before anything is allocated for it.
    """

    __slots__ = ("_buf", "_pos", "max_frame")

    def __init__(self, max_frame: int = DEFAULT_MAX_FRAME):
        self._buf = bytearray()
        self._pos = 0
        self.max_frame = max_frame

    def feed(self, data: bytes) -> None:
        if self._pos and self._pos == len(self._buf):
            self._buf.clear()  # everything consumed: restart instead of growing
            self._pos = 0
        self._buf += data

    def next_frame(self) -> bytes | None:
        buf, pos = self._buf, self._pos
        if len(buf) - pos < HEADER_SIZE:
            return None
        (n,) = HEADER.unpack_from(buf, pos)
        if n > self.max_frame:
            raise FrameTooLarge(f"peer announced a {n}-byte frame; the limit is {self.max_frame} bytes")
        if n == 0:
            raise MalformedMessage("empty frame (length 0): every frame carries one message")
        end = pos + HEADER_SIZE + n
        if len(buf) < end:
            return None
        payload = bytes(buf[pos + HEADER_SIZE:end])
        if end == len(buf):
            buf.clear()
            self._pos = 0
        else:
            self._pos = end
            if end > 65536:  # compact now and then so a long stream does not keep old bytes
                del buf[:end]
                self._pos = 0
        return payload

    @property
    def pending(self) -> int:
        """Bytes of an incomplete frame held (a slow peer shows up here)."""
        return len(self._buf) - self._pos
