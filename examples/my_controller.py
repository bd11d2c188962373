"""A complete user controller: sky-hook damping of the frame, pantocosim's smallest real example.

    controller-client examples/my_controller.py:Skyhook --endpoint tcp://127.0.0.1:7447 --set c=400

A controller is any class with reset(welcome) and __call__(k, y) -> list of floats (one per
control). Its __init__ keyword arguments are the scenario's [controller.params] (or --set).
WELCOME tells it everything about the plant: measurement names (welcome.measurement_index),
control limits (welcome.controls), the step dt and the model description (welcome.model).
"""


class Skyhook:
    def __init__(self, c: float = 300.0):
        self.c = float(c)  # N s/m: a damper from the frame to a fixed point in the sky

    def reset(self, welcome):
        self.i_v = welcome.measurement_index("vz_frame")  # KeyError listing what exists if absent
        control = welcome.controls[0]
        self.lo, self.hi = control.lo, control.hi

    def __call__(self, k, y):
        u = -self.c * y[self.i_v]
        return [min(self.hi, max(self.lo, u))]
