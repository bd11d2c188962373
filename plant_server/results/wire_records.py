"""The wire recording's records on their way to the trace writer: a fixed binary header and
the payload bytes as they went over the wire, appended to one bytearray by the taps (the
stepping loop's and the handshake threads'). Packing them into the recording's msgpack
records (results/format.py) is the writer process's job, off the stepping loop.

Record: >d t_monotonic, B direction (its index in DIRECTIONS), q step (-1: none), I payload length,
B connection-name length, the name (UTF-8), the payload.
"""
from __future__ import annotations

import struct
import time

HEADER = struct.Struct(">dBqIB")
# a Channel's taps say tx / rx; the raw transport's (transports/raw.py) the bare numbers' raw-tx / raw-rx
DIRECTIONS = ("tx", "rx", "raw-tx", "raw-rx")
_CODE = {d: i for i, d in enumerate(DIRECTIONS)}


def tap_into(buf: bytearray, conn: str):
    """A channel tap (protocol.channel.Tap) that appends a record per payload to `buf`."""
    name = conn.encode()[:255]
    n, clock, code = len(name), time.monotonic, _CODE
    pack = struct.Struct(HEADER.format + f"{n}s").pack  # the header and the name in one call

    def tap(direction: str, payload: bytes, k) -> None:
        # one += per record: taps on other threads append whole records, never interleaved
        buf.extend(pack(clock(), code[direction], -1 if k is None else k, len(payload), n, name) + payload)
    return tap


def take(buf: bytearray) -> bytes:
    """The records so far, removed from `buf` (appends from other threads stay for later)."""
    chunk = bytes(buf)
    del buf[:len(chunk)]
    return chunk


def records(chunk: bytes):
    """[t_mono, direction, conn, k, payload] per record of `chunk`, as the recording stores them."""
    pos, end, size, unpack = 0, len(chunk), HEADER.size, HEADER.unpack_from
    while pos < end:
        t, d, k, length, n = unpack(chunk, pos)
        pos += size
        conn = chunk[pos:pos + n].decode()
        pos += n
        yield [t, DIRECTIONS[d], conn, None if k < 0 else k, chunk[pos:pos + length]]
        pos += length
