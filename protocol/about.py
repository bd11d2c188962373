"""What this install is, for the commands' --version: pantocosim's version, the protocol's,
and which step codec runs (compiled, or its Python twin: step_codec.py)."""
from __future__ import annotations

from importlib import metadata

from .messages import PROTOCOL
from .step_codec import IMPLEMENTATION


def version_line(prog: str) -> str:
    try:
        version = metadata.version("pantocosim")
    except metadata.PackageNotFoundError:  # a source tree on the path, not installed
        version = "(not installed)"
    return f"{prog} {version} (protocol {PROTOCOL}; step codec: {IMPLEMENTATION})"
