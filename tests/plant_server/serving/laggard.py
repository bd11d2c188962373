"""Controllers for the shadow tests (issue 14, item 1), loaded as 'laggard.py:Class': a shadow
that answers after half a second, and one that never answers."""
import time


class Slow:
    def __init__(self, delay: float = 0.5):
        self.delay = delay

    def reset(self, welcome):
        self.n = len(welcome.controls)

    def __call__(self, k, y):
        time.sleep(self.delay)
        return [0.0] * self.n


class Silent(Slow):
    def __call__(self, k, y):
        time.sleep(3600.0)  # killed by the test when the run is over
        return [0.0] * self.n
