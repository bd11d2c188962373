"""No control: the baseline every result is compared with."""
from __future__ import annotations


class Passive:
    def reset(self, welcome) -> None:
        self._zero = [0.0] * len(welcome.controls)

    def __call__(self, k: int, y) -> list[float]:
        return self._zero
