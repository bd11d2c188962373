"""Disk cache for FE catenary results: one .npz per canonical parameter key.

Two kinds use it: the static FE catenary (kind "fe_static", arrays x, k, w) and the modal
analysis of the dynamic one (kind "fe_modes", array f; models/fe/modes.py).
Directory: $PANTOCOSIM_CACHE if set (read at every call), else ~/.cache/pantocosim.
File name: <kind>-<sha256 of the key>.npz; the key (which includes the model version)
is stored inside too and checked on load. Writes go to a temporary file in the same
directory and are renamed into place (atomic). A file that cannot be read, or that holds
another key or bad arrays, counts as absent: the caller recomputes and overwrites it.
An unwritable cache directory only costs the recomputation next time.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["cache_dir", "cache_path", "load", "store"]

_NAMES = ("x", "k", "w")


def cache_dir() -> Path:
    env = os.environ.get("PANTOCOSIM_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "pantocosim"


def cache_path(key: str, kind: str = "fe_static") -> Path:
    digest = hashlib.sha256(key.encode("utf-8")).hexdigest()
    return cache_dir() / f"{kind}-{digest}.npz"


def load(key: str, kind: str = "fe_static", names: tuple[str, ...] = _NAMES) -> tuple[np.ndarray, ...] | None:
    """The arrays `names` stored under `key`, all 1-D of one size >= 2 and finite; else None."""
    path = cache_path(key, kind)
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            arrays = tuple(np.array(data[name], dtype=np.float64) for name in names)
    except Exception:  # absent, truncated, not an npz, missing entries: recompute
        return None
    n = arrays[0].size
    if any(a.ndim != 1 or a.size != n or not np.all(np.isfinite(a)) for a in arrays) or n < 2:
        return None
    return arrays


def store(key: str, arrays: tuple[np.ndarray, ...], kind: str = "fe_static",
          names: tuple[str, ...] = _NAMES) -> Path | None:
    path = cache_path(key, kind)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, key=np.array(key), **dict(zip(names, arrays)))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path
    except OSError:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        return None
