"""The names a package exports from its __init__.py, imported on first use (PEP 562), so
that importing the package alone stays cheap. protocol, plant_server and controller_client
use it:

    __getattr__, __dir__ = lazy_exports(__name__, {"name": "package.module", ...})
"""
from __future__ import annotations

import importlib
import sys

_HOMES: dict[str, dict[str, str]] = {}  # package -> its `where`


def lazy_exports(package: str, where: dict[str, str]):
    """(__getattr__, __dir__) for `package`, exporting each name from the module `where` gives."""
    _HOMES[package] = dict(where)

    def __getattr__(name: str):
        if name in where:
            return getattr(importlib.import_module(where[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__


def home(package: str, name: str) -> str:
    """The module that `package` (imported) exports `name` from; KeyError for a name it does not export."""
    return _HOMES[package][name]
