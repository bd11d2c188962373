"""A controller whose answers are NaN: the fallback that must end a run as a failure, not a crash."""


class NaNAnswer:
    def reset(self, welcome) -> None:
        self.n = len(welcome.controls)

    def __call__(self, k, y):
        return [float("nan")] * self.n
