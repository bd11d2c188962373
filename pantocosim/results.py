"""`pantocosim.load_results(DIR)`: any results folder as a Result (.summary, .events, .trace,
.meta, .to_pandas()); plant_server/results/folder.py reads it."""
from __future__ import annotations

from plant_server.results.folder import RunResults as Result
from plant_server.results.folder import read_folder as load_results

__all__ = ["Result", "load_results"]
