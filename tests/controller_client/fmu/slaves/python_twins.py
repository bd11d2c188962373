"""Python controllers the test FMUs are held to, operation for operation (file.py:Class)."""


class _PD:
    """u = -(kp (z_head - z_head at its first computation) + kd vz_frame), saturated."""

    def __init__(self, kp: float = 2000.0, kd: float = 100.0):
        self.kp, self.kd, self.lo, self.hi = kp, kd, -2000.0, 2000.0

    def reset(self, welcome) -> None:
        names = [m.name for m in welcome.measurements]
        self.iz, self.iv = names.index("z_head"), names.index("vz_frame")
        self.ref = None

    def pd(self, y) -> float:
        z = y[self.iz]
        if self.ref is None:
            self.ref = z
        return min(self.hi, max(self.lo, -(self.kp * (z - self.ref) + self.kd * y[self.iv])))


class RoundedPD(_PD):
    """The PD rounded to whole newtons (typed_pd.py's Integer output force_rounded)."""

    def __call__(self, k, y):
        return [float(int(round(self.pd(y))))]


class SampledPD(_PD):
    """The PD computed every `every`-th step only, held between (fmi3/pd_fmi3.c with a fixed
    internal step of `every` plant steps: its first internal step ends at step every-1)."""

    def __init__(self, kp: float = 2000.0, kd: float = 100.0, every: int = 1):
        super().__init__(kp, kd)
        self.every = every

    def reset(self, welcome) -> None:
        super().reset(welcome)
        self.u = 0.0

    def __call__(self, k, y):
        if (k + 1) % self.every == 0:
            self.u = self.pd(y)
        return [self.u]


class FeedThrough:
    """force = one measurement, as it is (the Reference FMUs' Feedthrough, Float64 in -> out)."""

    def __init__(self, signal: str = "z_head"):
        self.signal = signal

    def reset(self, welcome) -> None:
        self.i = [m.name for m in welcome.measurements].index(self.signal)

    def __call__(self, k, y):
        return [y[self.i]]
