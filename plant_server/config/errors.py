"""The error of a scenario (or a study's case file) with problems: every problem at once,
each with its key path. Raised only on the plant side; the CLI prints it and exits 2."""
from __future__ import annotations

from protocol.errors import PantocosimError


class ScenarioError(PantocosimError):
    """A scenario file with problems; `problems` lists every one with its key path."""

    code = "scenario"

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = list(problems)
        n = len(self.problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {n} problem{'s' if n != 1 else ''}:\n{lines}")
