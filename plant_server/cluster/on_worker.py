"""What runs on a Dask worker around each task: it tells the client that the task began
(the progress bar's 'running', the manifest's attempts), gives a run a scratch folder
that Dask removes with the worker, and fingerprints the installed code (the client checks
that every worker runs the code it runs). Imported by the workers; Dask only in functions.
"""
from __future__ import annotations

import hashlib
import os
import uuid
from functools import lru_cache
from pathlib import Path

__all__ = ["TOPIC", "call", "scratch_dir", "fingerprint"]

TOPIC = "pantocosim-runs"  # the Dask event topic of task starts
PACKAGES = ("protocol", "plant_server", "controller_client")


def call(fn, arg, tid: str):
    """fn(arg) on this worker, after telling the client (through the scheduler) that `tid` began."""
    from distributed import get_worker
    w = get_worker()
    w.log_event(TOPIC, {"tid": tid, "worker": w.address, "pid": os.getpid()})
    return fn(arg)


def scratch_dir(name: str) -> Path:
    """A fresh folder for one run under the worker's own directory (Dask clears it, also
    after the worker was killed); this process's temp folder outside a worker."""
    try:
        from distributed import get_worker
        base = Path(get_worker().local_directory)
    except (ImportError, ValueError):
        import tempfile
        base = Path(tempfile.gettempdir())
    path = base / "pantocosim" / f"{name}-{uuid.uuid4().hex[:8]}"
    path.mkdir(parents=True)
    return path


@lru_cache(maxsize=1)
def fingerprint() -> str:
    """sha256 (first 16 hex digits) over the source and data files of our packages as installed."""
    import importlib
    h = hashlib.sha256()
    for pkg in PACKAGES:
        root = Path(importlib.import_module(pkg).__file__).parent
        for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".toml", ".md") and p.is_file()):
            h.update(str(path.relative_to(root.parent)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]
