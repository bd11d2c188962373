"""Writing a JSON file whole or not at all (run.json, summary.json): a reader (the report, a
study, a crash) never sees half of one. The one writer of the results folder's JSON files."""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def write_json_atomic(path: Path, obj: Any, *, allow_nan: bool = True) -> None:
    """`obj` as indented JSON at `path`, via a temporary file renamed over it once on disk.
    numpy values are written as lists; allow_nan=False refuses NaN and infinities (strict JSON)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=2, default=json_default, allow_nan=allow_nan)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def json_default(o):
    """json's `default`: numpy arrays and scalars as plain lists and numbers."""
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
