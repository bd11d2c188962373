"""Controllers for the promise tests: a slow starter (the hijack race), a pusher (the hijacker),
and constant answers that make a trace tell who answered."""
import time


class Slow:
    """Answers 0 N; takes `delay` s to build, so a stranger can try to take its place first."""

    def __init__(self, delay: float = 3.0):
        time.sleep(delay)

    def reset(self, welcome) -> None:
        self.n = len(welcome.controls)

    def __call__(self, k, y):
        return [0.0] * self.n


class Push:
    """Answers `force` N every step."""

    def __init__(self, force: float = 100.0):
        self.force = force

    def reset(self, welcome) -> None:
        self.n = len(welcome.controls)

    def __call__(self, k, y):
        return [self.force] * self.n
