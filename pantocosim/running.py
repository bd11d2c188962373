"""`pantocosim.run`: a scenario (a file or a dict) run in this process, its results loaded."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from plant_server.config.scenario import load_scenario, scenario_from_dict

from pantocosim.results import Result, load_results


class RunError(RuntimeError):
    """The run failed (controller lost, protocol error); `.result` holds what it wrote."""

    def __init__(self, message: str, result: Result):
        super().__init__(message)
        self.result = result


def run(scenario: str | Path | Mapping, set: Mapping | None = None, *, transport: str = "inline",
        out: str | Path | None = None, plots: bool = False, name: str | None = None,
        check: bool = True, overwrite: bool = False) -> Result:
    """Run `scenario` (a TOML file, or a dict of the same tables) and return its Result.

    `set`: overrides by dotted key, {"plant.speed": 300, "controller.params.kp": 1500}; each
    value is applied as given (None, a string with a newline, a dict: as they are).
    `transport`: "inline" (the controller called in the plant's thread, in this process:
    the fastest), "memory" (a controller thread) or "tcp" / "zenoh" (the controller as its own
    process); all give the same trace bit for bit. `out`: the results
    folder (default: the scenario's output.dir, as `plant-server run`). `plots`: also write
    plots/*.png. `check`: raise RunError when the run fails (else return the Result, `.ok` False).
    `overwrite`: a folder holding another tool's run (`plant-server run`, a study) is refused
    (plant_server.results.previous.ResultsExist) unless True; an earlier pantocosim.run's
    results there are replaced, as a rerun cell expects. A folder another live run is using is
    always refused (plant_server.results.folder_lock.FolderInUse).
    A bad scenario raises plant_server.config.errors.ScenarioError listing every problem.
    """
    from plant_server.launch import run_scenario

    sets = dict(set or {})
    if isinstance(scenario, Mapping):
        sc = scenario_from_dict(dict(scenario), name=name or "scenario", source="<dict>", sets=sets)
    else:
        sc = load_scenario(scenario, sets)
    done = run_scenario(sc, out_dir=Path(out) if out else None, transport=transport, pin=False, plots=plots,
                        by="pantocosim.run", replace=overwrite)
    result = load_results(done.out_dir)
    if check and not done.ok:
        raise RunError(f"run {sc.name!r} failed: {done.error}", result)
    return result
