"""The controller side of pantocosim: controller (the Controller contract), client (the loop
that answers every STATE with one CONTROL), cli (`controller-client`), controllers/ (the
shipped controllers and the registry), design/ (gain synthesis from the WELCOME model
description).

The names below are loaded on first use, so `import controller_client` stays cheap.
"""
from __future__ import annotations

from protocol.exports import lazy_exports

__all__ = ["Controller", "run_controller", "make_controller", "REGISTRY"]

_WHERE = {
    "Controller": "controller_client.controller",
    "run_controller": "controller_client.client",
    "make_controller": "controller_client.controllers",
    "REGISTRY": "controller_client.controllers",
}


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
