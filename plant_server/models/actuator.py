"""The air-spring actuator of the thesis (ch. 9): requested -> delivered force.

Linear part, a 3-pole transfer function with unit static gain: a valve pole and a
second-order bellows/nozzle stage,

                  p * wn^2                    p  = 2 pi valve_hz
    G(s) = -----------------------------,     wn = 2 pi bellows_hz,  zeta = bellows_zeta
           (s + p) (s^2 + 2 zeta wn s + wn^2)

realised with physical states (all in N, deviations from the static preload):

    v' = sat_rate( p (r - v) )              valve stage (r: the request, clipped to [lo, hi])
    f' = g
    g' = wn^2 (v - f) - 2 zeta wn g        bellows/nozzle stage
    delivered force = clip(f, lo, hi)

Representative defaults (the thesis's own numbers are not public): valve 3.0 Hz,
bellows 9.0 Hz with zeta = 0.7. They are chosen so that the phase lag at the
span-passing frequency at 300 km/h on SYT 15/15, f = v/L = 83.33/65 = 1.282 Hz, is the
thesis's ~0.6 rad:

    atan(w/p) + atan2(2 zeta wn w, wn^2 - w^2) = 0.4039 + 0.2008 = 0.605 rad at w = 2 pi 1.282

(|G| = 0.92 there; tests/plant_server/models/test_actuator.py checks the phase to 0.05 rad.)

Nonlinear part (representative, documented):
  * range: the Schunk air spring delivers 50..160 N in total (pantographs.toml
    air_spring_range; 50/160 N when a set has none). The control channel is the request
    as a DEVIATION from the static preload (so u = 0 is the passive pantograph and the
    linear models are in deviations, like the plant's), hence the deviation limits
    lo = range_lo - preload, hi = range_hi - preload (e.g. -10..+100 N at 60 N preload).
    The request is clipped to [lo, hi] before the valve, and the delivered force is
    clipped to [lo, hi] too (the bellows stage may overshoot a request at the limit).
  * rate: the valve's flow limit, |v'| <= rate (default 500 N/s: the whole 110 N range
    in 0.22 s). It engages only when |r - v| > rate / p (26.5 N with the defaults):
    small requests see the linear transfer function exactly.

Every number can be overridden from the scenario: [plant.actuator_params] valve_hz,
bellows_hz, bellows_zeta, rate (N/s; a huge value switches the limit off), lo, hi
(TOTAL air-spring force in N).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from plant_server.models.integrator import rk4_exchange_step

__all__ = ["AirSpring", "make_air_spring", "ACTUATOR_PARAMS", "DEFAULTS", "STATE_NAMES",
           "SPAN_PASSING_HZ_300_SYT1515"]

DEFAULTS = {"valve_hz": 3.0, "bellows_hz": 9.0, "bellows_zeta": 0.7, "rate": 500.0}
DEFAULT_RANGE = (50.0, 160.0)  # N, total air-spring force (thesis ch. 2.1.1)
ACTUATOR_PARAMS = ("valve_hz", "bellows_hz", "bellows_zeta", "rate", "lo", "hi")
STATE_NAMES = ("act_valve", "act_force", "act_force_rate")  # N, N, N/s
SPAN_PASSING_HZ_300_SYT1515 = (300.0 / 3.6) / 65.0  # 1.282 Hz


@dataclass(frozen=True, slots=True)
class AirSpring:
    valve_hz: float
    bellows_hz: float
    bellows_zeta: float
    rate: float  # N/s, on the valve stage
    range_lo: float  # N, total air-spring force
    range_hi: float
    preload: float  # N, the static air-spring force (the request's zero)
    # derived
    p: float
    wn2: float
    two_zeta_wn: float
    lo: float  # N, deviation limits of request and delivered force
    hi: float

    # ---------------------------------------------------------------- linear model
    def tf(self) -> tuple[list[float], list[float]]:
        """(num, den) of G(s), descending powers of s."""
        p, wn2, a = self.p, self.wn2, self.two_zeta_wn
        return [p * wn2], [1.0, p + a, wn2 + a * p, p * wn2]

    def poles(self) -> list[complex]:
        wn = math.sqrt(self.wn2)
        z = self.bellows_zeta
        root = cmath.sqrt(complex(z * z - 1.0))
        return [complex(-self.p), -z * wn + wn * root, -z * wn - wn * root]

    def poles_hz(self) -> list[float]:
        """The natural frequencies |pole| / 2 pi: valve, bellows, bellows."""
        return [abs(s) / (2.0 * math.pi) for s in self.poles()]

    def response(self, f_hz: float) -> complex:
        """G(j 2 pi f)."""
        s = 2j * math.pi * f_hz
        return self.p * self.wn2 / ((s + self.p) * (s * s + self.two_zeta_wn * s + self.wn2))

    def phase_lag(self, f_hz: float) -> float:
        """-arg G(j 2 pi f) in rad, unwrapped (positive = lag)."""
        w = 2.0 * math.pi * f_hz
        wn = math.sqrt(self.wn2)
        return math.atan2(w, self.p) + math.atan2(self.two_zeta_wn * w, wn * wn - w * w)

    def state_space(self) -> dict:
        """A, B, C, D (nested lists) of the realisation integrated by the plant."""
        p, wn2, a = self.p, self.wn2, self.two_zeta_wn
        return {"A": [[-p, 0.0, 0.0], [0.0, 0.0, 1.0], [wn2, -wn2, -a]],
                "B": [[p], [0.0], [0.0]], "C": [[0.0, 1.0, 0.0]], "D": [[0.0]],
                "states": list(STATE_NAMES), "inputs": ["request"], "outputs": ["delivered"]}

    # ----------------------------------------------------------- nonlinear, hot path
    def clip(self, value: float) -> float:
        lo, hi = self.lo, self.hi
        return lo if value < lo else (hi if value > hi else value)

    def valve_rate(self, v: float, r: float) -> float:
        """v' with the rate limit (r already clipped to [lo, hi])."""
        dv = self.p * (r - v)
        rate = self.rate
        return rate if dv > rate else (-rate if dv < -rate else dv)

    def rates(self, v: float, f: float, g: float, r: float) -> tuple[float, float, float]:
        """(v', f', g') of the states (act_valve, act_force, act_force_rate) under the request r
        (already clipped): what the lumped plant's right-hand side appends and the FE plant
        integrates on its own (advance)."""
        return self.valve_rate(v, r), g, self.wn2 * (v - f) - self.two_zeta_wn * g

    def advance(self, state, r: float, h: float) -> list[float]:
        """The states after one classical RK4 step of h under the request r held: the lumped
        plant's RK4 substep on these components, operation for operation (their rates do not
        depend on the mechanics), so the two plants' actuators agree bit for bit at the same h."""
        return rk4_exchange_step(_air_rates, 0.0, state, h, 1, (self, r))

    def rate_limited(self, v: float, r: float) -> bool:
        return abs(self.p * (r - v)) > self.rate

    def describe(self, control: str = "force") -> dict:
        num, den = self.tf()
        return {
            "kind": "air-spring", "num": num, "den": den, "poles_hz": self.poles_hz(),
            "lo": self.lo, "hi": self.hi, "rate": self.rate,
            "range_total": [self.range_lo, self.range_hi], "preload": self.preload,
            "request": "deviation", "offset": 0.0, "control": control, "body": None,
            "valve_hz": self.valve_hz, "bellows_hz": self.bellows_hz, "bellows_zeta": self.bellows_zeta,
            "phase_lag_rad_at_1_28_hz": self.phase_lag(SPAN_PASSING_HZ_300_SYT1515),
            "state_space": self.state_space(),
            "about": ("control 'force' = requested air-spring force MINUS the static preload (N); "
                      "delivered = G(s) request, request and delivered force clipped to [lo, hi] "
                      "(= range_total - preload), valve stage rate-limited to 'rate' N/s"),
        }


def _air_rates(t: float, s, air: AirSpring, r: float) -> tuple[float, float, float]:
    return air.rates(s[0], s[1], s[2], r)


def make_air_spring(params: dict | None, *, preload: float,
                    air_spring_range: tuple[float, float] | None = None) -> AirSpring:
    """The actuator from [plant.actuator_params] (any of ACTUATOR_PARAMS) over the defaults;
    ValueError naming the key and what is allowed."""
    params = dict(params or {})
    unknown = sorted(set(params) - set(ACTUATOR_PARAMS))
    if unknown:
        raise ValueError(f"unknown actuator parameter(s) {', '.join(map(repr, unknown))}; "
                         f"allowed: {', '.join(ACTUATOR_PARAMS)}")
    lo_default, hi_default = air_spring_range or DEFAULT_RANGE
    v = {**DEFAULTS, "lo": lo_default, "hi": hi_default}
    for key, value in params.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise ValueError(f"actuator parameter {key!r} must be a number, got {value!r}")
        v[key] = float(value)
    for key in ("valve_hz", "bellows_hz", "bellows_zeta", "rate"):
        if not v[key] > 0.0:
            raise ValueError(f"actuator parameter {key!r} must be > 0, got {v[key]!r}")
    for key in ("valve_hz", "bellows_hz", "bellows_zeta"):
        if not math.isfinite(v[key]):
            raise ValueError(f"actuator parameter {key!r} must be finite, got {v[key]!r}")
    lo, hi = v["lo"], v["hi"]
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= preload <= hi):
        raise ValueError(f"the air-spring range lo..hi = {lo:g}..{hi:g} N (total force) must hold the "
                         f"static preload {preload:g} N; set plant.actuator_params lo/hi or plant.preload")
    p = 2.0 * math.pi * v["valve_hz"]
    wn = 2.0 * math.pi * v["bellows_hz"]
    return AirSpring(valve_hz=v["valve_hz"], bellows_hz=v["bellows_hz"], bellows_zeta=v["bellows_zeta"],
                     rate=v["rate"], range_lo=lo, range_hi=hi, preload=float(preload),
                     p=p, wn2=wn * wn, two_zeta_wn=2.0 * v["bellows_zeta"] * wn,
                     lo=lo - preload, hi=hi - preload)
