"""One run per results folder: a run holds an exclusive lock on DIR/.run.lock from before it
touches the folder until its report is written, and a second run into that folder is refused
with who holds it (pid, command, start time) and what to do.

The lock is `fcntl.flock` on the open file, so the kernel releases it when the process ends in
any way (`kill -9` included): a killed run never leaves a stale lock. What the file says (its
holder, as JSON) is only for the message; the lock is the flock, never the file's presence.
A lock is per open file, so two runs in one process (threads, pantocosim.run) exclude each
other too. Where flock is missing (not POSIX) nothing is locked.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from protocol.errors import ConfigError

try:
    import fcntl
except ImportError:  # Windows: no flock; runs are not guarded there
    fcntl = None

LOCK_FILE = ".run.lock"


class FolderInUse(ConfigError):
    """Another live run holds the results folder (exit 2: bad usage, nothing was touched)."""

    def __init__(self, folder: Path, holder: dict):
        self.folder, self.holder = folder, holder
        who = f"pid {holder.get('pid', '?')}"
        if holder.get("command"):
            who += f": {holder['command']}"
        if holder.get("started"):
            who += f", started {holder['started']}"
        super().__init__(f"{folder} is in use by another run ({who}); nothing was touched: wait for that run "
                         f"to finish (or stop it: kill {holder.get('pid', 'PID')}), or give this run another "
                         "results folder (--out DIR, output.dir, or pantocosim.run(..., out=DIR))")


def command_line() -> str:
    """How this process was started, for the message another run prints."""
    first = sys.argv[0] if sys.argv and sys.argv[0] else "python"
    if os.path.basename(first) == "__main__.py":  # python -m PACKAGE
        first = f"python -m {os.path.basename(os.path.dirname(first))}"
    elif first not in ("-c", "python"):
        first = os.path.basename(first)
    return " ".join([first, *sys.argv[1:]])[:300]


class FolderLock:
    """The lock of results folder `folder` (created if missing), taken by the constructor
    (FolderInUse when a live run holds it); `release` (or the `with` block's end) frees it."""

    def __init__(self, folder: str | Path, *, what: str | None = None):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self._fd: int | None = None
        if fcntl is None:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        holder = {"pid": os.getpid(), "command": what or command_line(),
                  "started": time.strftime("%Y-%m-%d %H:%M:%S")}
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise FolderInUse(self.folder, _holder(self.path)) from None
            # The releaser unlinks the file: a lock taken on a file no longer at the path guards nothing.
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(holder).encode())
        self._fd = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            self.path.unlink(missing_ok=True)  # under the lock: whoever opened it before retries
        except OSError:
            pass
        os.close(fd)

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _holder(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
