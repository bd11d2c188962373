"""What a stranger may take before it has authenticated, and what a name may be.

Anyone who can reach the port can open connections and send a HELLO, token or not. These
bounds keep what that costs the plant small and fixed: a few handshakes in flight, each reading
at most a small frame, at a bounded rate, and roles and names short enough to log.
"""
from __future__ import annotations

import threading
import time
import unicodedata

MAX_HANDSHAKES = 64        # connections between accept() and WELCOME/REJECT at any moment
FIRST_BYTES_S = 3.0        # s a connection may stay silent after SERVER_HELLO (a client answers at once)
SILENT_EVICT_S = 0.5       # s of silence after which, all slots taken, a connection makes room for the next
MAX_OBSERVERS = 16         # observer feeds (a thread and a queue each) a run serves at once
HANDSHAKE_RATE = 100.0     # handshakes started per second, sustained ...
HANDSHAKE_BURST = 50       # ... after a burst of this many
PRE_AUTH_FRAME = 4096      # bytes a frame may have before WELCOME (a HELLO is ~100 bytes)
MAX_NAME = 256             # characters of a HELLO name (a file.py:Class spec fits)
SHOWN = 40                 # characters of a stranger's text an event or a REJECT repeats

_NOT_IN_NAMES = {",": "a comma", '"': "a double quote"}  # the trace's CSV controller column


def shown(text: str) -> str:
    """`text` as an event or a REJECT may repeat it: its repr, cut to SHOWN characters."""
    if len(text) <= SHOWN:
        return repr(text)
    return f"{text[:SHOWN]!r}… ({len(text)} characters)"


def name_problem(name: str) -> str | None:
    """Why `name` cannot name a controller or admin (it appears in the trace, the events, the
    recording and SWAP), or None."""
    if not name or name != name.strip():
        return "a name must be non-empty, without surrounding whitespace"
    if len(name) > MAX_NAME:
        return f"a name has at most {MAX_NAME} characters, this one has {len(name)}"
    for ch in name:
        if ch in _NOT_IN_NAMES:
            return f"a name cannot contain {_NOT_IN_NAMES[ch]} (it is a column of trace.csv)"
        if unicodedata.category(ch)[0] == "C":
            return f"a name cannot contain control or format characters (found U+{ord(ch):04X})"
    return None


class RateLimit:
    """A token bucket: `wait(stop)` returns once a handshake may start (or stop is set)."""

    def __init__(self, rate: float = HANDSHAKE_RATE, burst: int = HANDSHAKE_BURST):
        self.rate, self.burst = rate, burst
        self._tokens = float(burst)
        self._t = time.monotonic()

    def wait(self, stop: threading.Event) -> bool:
        while True:
            now = time.monotonic()
            self._tokens = min(self.burst, self._tokens + (now - self._t) * self.rate)
            self._t = now
            if self._tokens >= 1.0:
                self._tokens -= 1.0
                return True
            if stop.wait((1.0 - self._tokens) / self.rate):
                return False
