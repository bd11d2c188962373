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


class BareFloat:
    """Answers a bare float (0.0) where the protocol needs a sequence ([0.0]): a user's slip."""

    def reset(self, welcome) -> None:
        pass

    def __call__(self, k, y):
        return 0.0


class Refuses:
    """Refuses its parameter when built (what the signature alone cannot tell)."""

    def __init__(self, gain: float = 1.0):
        if gain < 0:
            raise ValueError(f"gain must be >= 0, got {gain}")

    def reset(self, welcome) -> None:
        pass

    def __call__(self, k, y):
        return [0.0]
