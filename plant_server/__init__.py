"""The plant side of pantocosim: the plants, the serving loop and everything around a run.

Folders by concern: serving/ (the lockstep loop and who is connected), config/ (scenario
files), plants/ (what the loop steps), models/ (the physics), results/ (a run's folder),
analysis/ (EN 50317 statistics), calibration/, studies/, validation/ (the commands that
run many plants), cluster/ (where those runs go: a local pool or a Dask cluster); commands/ (one module per plant-server command; cli.py is their table and the parser); at
the top: launch (one scenario run, both sides), plant_run (one run assembled), api (serve your
own plant), replay, progress.

The names below are loaded on first use, so `import plant_server` stays cheap.
"""
from __future__ import annotations

from protocol.exports import lazy_exports

__all__ = ["serve_plant", "run_scenario", "load_scenario", "Plant", "make_plant", "make_fe_plant",
           "read_trace", "build_report", "RunFailed", "ScenarioError", "plant_problems"]

_WHERE = {
    "serve_plant": "plant_server.api",
    "run_scenario": "plant_server.launch",
    "load_scenario": "plant_server.config.scenario",
    "Plant": "plant_server.plants.base",
    "make_plant": "plant_server.plants.lumped",
    "make_fe_plant": "plant_server.plants.fe",
    "read_trace": "plant_server.results.trace",
    "build_report": "plant_server.results.report",
    "RunFailed": "plant_server.serving.options",
    "ScenarioError": "plant_server.config.errors",
    "plant_problems": "plant_server.plants.base",
}


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
