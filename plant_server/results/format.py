"""A run's results folder, defined once: the names of its files, the layout of trace.csv and
shadow.csv, the wire recording's header, and the tags of the frames the recorder
(recorder.py) hands the trace-writer process (trace_writer.py). trace.py and
wire_recording.py read what these say.

trace.csv: one header line ``k,t [s],<name> [<unit>]...,u_<control> [<unit>]...,controller``,
then one row per exchange step: k, t_k = t0 + k dt, the measurements y_k, the controls u_k,
the name of the controller whose u_k it is (every number written with repr).
"""
from __future__ import annotations

from typing import Iterable, Sequence

__all__ = ["TRACE_FILE", "SUMMARY_FILE", "EVENTS_FILE", "RECORDING_FILE", "SHADOW_FILE", "RUN_FILE",
           "RESULT_FILES", "EXPORT_FILES", "CONTROLLER_COLUMN", "TEXT_COLUMNS", "trace_header", "shadow_header",
           "RECORDING_KIND", "RECORDING_VERSION", "TAG_HEADER", "TAG_ROWS", "TAG_NAMES", "TAG_FRAMES",
           "TAG_SHADOWS"]

TRACE_FILE = "trace.csv"
SUMMARY_FILE = "summary.json"
EVENTS_FILE = "events.jsonl"
RECORDING_FILE = "recording.msgpack"
SHADOW_FILE = "shadow.csv"
RUN_FILE = "run.json"

# The files a run writes into its results folder (plots/ and run.json aside).
RESULT_FILES = (TRACE_FILE, SUMMARY_FILE, EVENTS_FILE, RECORDING_FILE, SHADOW_FILE)

# Made from a run by `plant-server export` next to its trace; a new run in the folder removes them.
EXPORT_FILES = ("trace.mat", "trace.npz")

CONTROLLER_COLUMN = "controller"  # the trace's last column: who answered that step
TEXT_COLUMNS = {CONTROLLER_COLUMN}  # trace columns that hold names, not numbers


def trace_header(measurements: Iterable[Sequence[str]], controls: Iterable[Sequence]) -> list[str]:
    """The fields of trace.csv's header line: measurements (name, unit), controls (name, unit, ...)."""
    return ["k", "t [s]"] + [f"{n} [{u}]" for n, u in measurements] + \
           [f"u_{c[0]} [{c[1]}]" for c in controls] + [CONTROLLER_COLUMN]


def shadow_header(controls: Iterable[str]) -> str:
    """shadow.csv's header line (no newline): k, the shadow's name, its controls u_<name>."""
    return "k,controller," + ",".join(f"u_{c}" for c in controls)


# recording.msgpack: this header map, then one record [t_mono, direction, connection, k, payload]
# per frame, direction "tx" (plant -> peer) or "rx".
RECORDING_KIND = "pantocosim-recording"
RECORDING_VERSION = 1

# Recorder -> trace writer: frames of protocol.framing, each starting with one of these tags.
TAG_HEADER = b"H"   # JSON {"dir", "header", "ncols", "t0", "dt", "cpus", "recording", ...}
TAG_ROWS = b"R"     # rows [k, y..., u..., controller index] as native float64
TAG_NAMES = b"N"    # JSON {"names": [...]}: controller names by index
TAG_FRAMES = b"F"   # msgpack array of recording records
TAG_SHADOWS = b"S"  # msgpack array of shadow answers [k, name, u...]
