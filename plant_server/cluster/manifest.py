"""What is done, for resuming: an append-only JSON-lines file, one line per event of a task
(``running`` on a worker, then its final status with what it produced). The last line of a
task wins. Only the client writes it, a line at a time and flushed to disk, so a crash,
a killed worker or Ctrl-C loses at most the line being written (an unreadable line is
skipped on reading).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

__all__ = ["Manifest", "MANIFEST_FILE"]

MANIFEST_FILE = "manifest.jsonl"


class Manifest:
    def __init__(self, path: Path):
        self.path = Path(path)
        self._fh = None

    def load(self) -> dict[str, dict]:
        """id -> the last entry of that task (empty when there is no file yet)."""
        out: dict[str, dict] = {}
        try:
            lines = self.path.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            return out
        for line in lines:
            try:
                entry = json.loads(line)
            except ValueError:
                continue  # the line a crash cut short
            if isinstance(entry, dict) and isinstance(entry.get("id"), str):
                out[entry["id"]] = entry
        return out

    def record(self, tid: str, status: str, **fields: Any) -> None:
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")
        entry = {"id": tid, "status": status, "t": round(time.time(), 3), **fields}
        self._fh.write(json.dumps(entry, default=str) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
