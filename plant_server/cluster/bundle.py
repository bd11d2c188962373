"""A run's results folder shipped from a worker back to the client: a gzip'd tar of the
files a level asks for (--ship), unpacked into the client's runs folder.

    none     nothing (the workers write into a folder every host sees at the same path)
    summary  summary.json, run.json, events.jsonl, the controller logs (a few kB)
    trace    those and trace.csv, shadow.csv (what the figures and --reuse read; default)
    all      the whole folder, the wire recording and plots too
"""
from __future__ import annotations

import io
import shutil
import tarfile
import uuid
from pathlib import Path

from plant_server.results.format import RECORDING_FILE, SHADOW_FILE, TRACE_FILE

__all__ = ["LEVELS", "DEFAULT_LEVEL", "pack", "unpack", "shipped_files"]

LEVELS = ("none", "summary", "trace", "all")
DEFAULT_LEVEL = "trace"
_BIG = {TRACE_FILE: "trace", SHADOW_FILE: "trace", RECORDING_FILE: "all"}


def shipped_files(folder: Path, level: str) -> list[Path]:
    """The files of `folder` that `level` ships (paths relative to it)."""
    if level not in LEVELS:
        raise ValueError(f"--ship {level!r}: expected one of {', '.join(LEVELS)}")
    if level == "none":
        return []
    rank = LEVELS.index(level)
    out = []
    for path in sorted(p for p in Path(folder).rglob("*") if p.is_file()):
        rel = path.relative_to(folder)
        need = "all" if len(rel.parts) > 1 else _BIG.get(rel.name, "summary")
        if LEVELS.index(need) <= rank:
            out.append(rel)
    return out


def pack(folder: Path, level: str) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz", compresslevel=6) as tar:
        for rel in shipped_files(folder, level):
            tar.add(Path(folder) / rel, arcname=rel.as_posix(), recursive=False)
    return buf.getvalue()


def unpack(data: bytes, dest: Path) -> None:
    """Replace `dest` by the folder in `data` (extracted beside it first, then renamed in)."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.{uuid.uuid4().hex[:8]}")
    tmp.mkdir()
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
            tar.extractall(tmp, filter="data")  # no absolute paths, no links out of the folder
        if dest.exists():
            shutil.rmtree(dest)
        tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
