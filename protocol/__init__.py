"""The pantocosim protocol (SPEC.md is the normative text): messages, codec, framing,
lockstep (the state machine), vectors (the one rule for a per-step vector), handshake and
auth, channel (one live connection: codec + lockstep over a transport), errors, endpoints;
transports/ is the only code that does I/O (base.py: the Connection and Listener contracts).

The names below are loaded on first use, so `import protocol` stays cheap.
"""
from __future__ import annotations

from .exports import lazy_exports

__all__ = ["PROTOCOL", "PantocosimError", "Channel", "Step", "encode", "decode", "parse_endpoint", "listen",
           "connect", "Connection", "Listener"]

_WHERE = {
    "PROTOCOL": "protocol.messages",
    "PantocosimError": "protocol.errors",
    "Channel": "protocol.channel",
    "Step": "protocol.messages",
    "encode": "protocol.codec",
    "decode": "protocol.codec",
    "parse_endpoint": "protocol.endpoints",
    "listen": "protocol.transports",
    "connect": "protocol.transports",
    "Connection": "protocol.transports.base",
    "Listener": "protocol.transports.base",
}


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
