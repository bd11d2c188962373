"""Who was active from which step: the run's segments [{name, from_step, to_step}], the
last one open (to_step None) while its controller answers; in a grouped run each lane has its
own Timeline, and its segments say their `group`. The serving loop and its step
boundaries open and close segments; the outcome (run.json's `controllers`) is a copy."""
from __future__ import annotations

from typing import Callable


class Timeline:
    def __init__(self, on_open: Callable[[str], None], group: str | None = None):
        self.on_open = on_open  # RunRecorder.active_controller: from the next row on, `name` answers
        self.segments: list[dict] = []
        self._group = {} if group is None else {"group": group}

    def open(self, name: str, k: int) -> None:
        """`name` controls from step k on."""
        self.segments.append({"name": name, **self._group, "from_step": k, "to_step": None})
        self.on_open(name)

    def close(self, k: int) -> None:
        """The open segment's last step is k (nothing open: nothing to do)."""
        if self.segments and self.segments[-1]["to_step"] is None:
            self.segments[-1]["to_step"] = k

    def forget_unstarted(self, name: str, k: int) -> None:
        """`name` was made active at step k but never answered it: its segment never was."""
        last = self.segments[-1] if self.segments else None
        if last is not None and last["name"] == name and last["from_step"] == k and last["to_step"] is None:
            self.segments.pop()

    def copy(self) -> list[dict]:
        return [dict(seg) for seg in self.segments]
