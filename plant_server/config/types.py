"""What a scenario file loads into: frozen dataclasses, one per table ([run], [plant],
[controller], [transport], [output], [analysis], [[swap]], [[standby]], [expect]). The key
names are a contract (docs/scenarios.md); config/scenario.py checks a file and builds them."""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.raw_format import RawSettings

from plant_server.config.pantographs import PantographCfg


@dataclass(frozen=True)
class RunCfg:
    duration: float | None
    distance: float | None
    dt: float
    substeps: int
    seed: int
    step_deadline: float
    handshake_timeout: float
    connect_timeout: float
    on_controller_loss: str
    t0: float
    x0: float
    hold_timeout: float
    fallback: str
    swap_history: int | None  # None: the last 2 s of steps (serving/options.py history_rows)
    start_deadline: float
    shadow_lag: int
    max_restarts: int = 3
    realtime: float | None = None  # pace step k to t0 + k*dt/realtime of wall time (serving/pacing.py)
    overrun: str = "warn"          # what a step that lost its real-time slot does: warn | abort


@dataclass(frozen=True)
class PlantCfg:
    model: str
    catenary: str
    catenary_params: dict[str, float]
    direction: str
    preload: float | None
    speed: float | None
    speed_profile: tuple[tuple[float, float], ...] | None
    actuator: str
    actuator_params: dict[str, Any]
    overrides: dict[str, float]
    pantographs: tuple[PantographCfg, ...] = ()  # [[plant.pantographs]] (config/pantographs.py); () = one


@dataclass(frozen=True)
class ControllerCfg:
    name: str
    params: dict[str, Any]


@dataclass(frozen=True)
class SwapCfg:
    to: str
    at: float | None
    step: int | None
    group: str | None = None  # whose controller: a [controllers.GROUP] (config/controllers.py)


@dataclass(frozen=True)
class StandbyCfg:
    """Another controller process started with the run, standby (or shadowing)."""
    name: str
    controller: str
    params: dict[str, Any]
    shadow: bool
    group: str | None = None  # whose standby: a [controllers.GROUP] (config/controllers.py)


@dataclass(frozen=True)
class TransportCfg:
    kind: str
    endpoint: str
    max_frame: int
    pin: str | int  # "auto" (true), "none" (false) or a CPU number: plant_server/cpu_pin.py
    raw: RawSettings = field(default_factory=RawSettings)  # [transport.raw]: raw+tcp:// (Simulink)


@dataclass(frozen=True)
class OutputCfg:
    dir: str
    flush_every: float
    plots: bool
    recording: bool = True   # write recording.msgpack (every frame of the wire)
    trace_every: int = 1     # write every N-th step's row to trace.csv (large grids)


@dataclass(frozen=True)
class AnalysisCfg:
    skip_spans: int
    filter_hz: float | None


@dataclass(frozen=True)
class Expectation:
    key: str
    value: Any
    rel: float | None
    abs: float | None


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    run: RunCfg
    plant: PlantCfg
    controller: ControllerCfg
    swaps: tuple[SwapCfg, ...]
    standby: tuple[StandbyCfg, ...]
    transport: TransportCfg
    output: OutputCfg
    analysis: AnalysisCfg
    expect: tuple[Expectation, ...]
    raw: dict[str, Any] = field(repr=False)
    notes: tuple[str, ...] = ()  # what loading changed that the user should hear of (a replaced catenary)
    controllers: dict[str, ControllerCfg] = field(default_factory=dict)  # [controllers.GROUP]: one per pantograph

    @property
    def n_steps(self) -> int:
        if self.run.duration is not None:
            return int(round(self.run.duration / self.run.dt))
        return int(math.ceil(self.run.distance / (self.plant.speed / 3.6) / self.run.dt))

    @property
    def hash(self) -> str:
        canon = json.dumps(self.raw, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(canon.encode()).hexdigest()

    def results_dir(self) -> Path:
        return Path(self.output.dir.replace("{scenario}", self.name))
