"""One run of one plant, assembled in one place: check where it may listen, open the results
folder (the Recorder, run.json), listen, serve the run (serving.server.PlantServer), close
everything, and write summary.json in the one summary shape (SUMMARY_KEYS).

The library API (api.serve_plant) and a scenario run (launch.run_scenario) both build their
run here; they differ only in what they hand in: the plant, the options, run.json's extra
metadata, and what starts the controllers (a hook on the listening address).

    with PlantRun(plant, endpoint, options, out_dir) as run:
        start_controllers(run.address)
        outcome, error = run.serve()
        summary = run.finish(outcome, error)
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from protocol.endpoints import Endpoint
from protocol.framing import DEFAULT_MAX_FRAME
from protocol.raw_format import RawSettings
from protocol.transports import listen

from plant_server.plants.base import Plant, check_plant
from plant_server.results.folder_lock import FolderLock
from plant_server.results.previous import PreviousRun
from plant_server.results.recorder import Recorder
from plant_server.serving.groups import plant_groups
from plant_server.serving.options import RunFailed, RunOutcome, ServeOptions
from plant_server.serving.security import check_listening, check_where
from plant_server.serving.server import PlantServer

# What every run's summary.json holds, whoever built the run (`plant-server report` adds the
# analysis keys to a scenario run's; see results/report.py).
SUMMARY_KEYS = ("complete", "steps", "n_steps", "last_complete_step", "wall_s", "steps_per_s", "transport",
                "controllers", "trace_sha256", "scenario_hash", "error", "step_time_us", "realtime")


def plant_meta(plant: Plant, n_steps: int, t0: float) -> dict:
    """run.json's part that every run has: the steps, the time base, the signals, the model."""
    return {"n_steps": n_steps, "dt": plant.dt, "t0": t0,
            "measurements": [list(m) for m in plant.measurements],
            "controls": [list(c) for c in plant.controls], "plant": {"model": plant.describe()}}


class PlantRun:
    """One run: everything is open from construction (the listener listens) until `close`
    (or the end of the `with` block), which never loses what was recorded.

    The plant is checked first (plants.base.plant_problems: PlantProblems lists every problem)
    and the bind address next, before the results folder is touched; from then on, anything
    that fails before step 0 puts the folder's previous run back as it was."""

    def __init__(self, plant: Plant, endpoint: Endpoint, options: ServeOptions, out_dir: str | Path, *,
                 run_meta: dict | None = None, flush_every: int | None = None,
                 max_frame: int = DEFAULT_MAX_FRAME, fallback=None,
                 progress: Callable[[int], None] | None = None, recording: bool = True, trace_every: int = 1,
                 raw: RawSettings | None = None, lock: FolderLock | None = None):
        check_plant(plant, max_frame=max_frame, params=options.controller_params)  # before anything is touched
        raw_peer = endpoint.kind == "raw+tcp"  # Simulink's blocks: an adapter speaks for them (transports/raw.py)
        check_where(endpoint, options.token, raw.allow if raw else ())
        self.options = options
        self.out_dir = Path(out_dir)
        # One run per folder: `lock` is the caller's (held until its report is written), else ours.
        self._own_lock = None if lock is not None else FolderLock(self.out_dir)
        try:
            self.previous = PreviousRun(self.out_dir)  # back in place when this run never starts
        except BaseException:
            self._release()
            raise
        self.kept_previous = False
        self.recorder = self.listener = None
        try:  # whatever fails from here to step 0 leaves the folder as it was
            self._open(plant, endpoint, options, run_meta=run_meta, flush_every=flush_every, max_frame=max_frame,
                       recording=recording, trace_every=trace_every, raw=raw, raw_peer=raw_peer)

            def started(k: int) -> None:  # called at step 0 (then now and then): the previous run goes
                self.previous.drop()
                if progress is not None:
                    progress(k)
            self.server = PlantServer(plant, self.listener, options, self.recorder, progress=started,
                                      fallback=fallback)
        except BaseException:
            self.close()
            self._release()
            raise

    def _open(self, plant: Plant, endpoint: Endpoint, options: ServeOptions, *, run_meta, flush_every, max_frame,
              recording, trace_every, raw, raw_peer) -> None:
        """The recorder (run.json, the trace) and the listener."""
        meta = {**plant_meta(plant, options.n_steps, options.t0), **(run_meta or {})}
        if groups := plant_groups(plant):  # the pantographs, in plant order (i27: results per pantograph)
            meta["plant"] = {**meta.get("plant", {}), "groups": [g.name for g in groups],
                             "controllers": "per group" if options.per_group else "one for all channels"}
        self.recorder = Recorder(self.out_dir, measurements=plant.measurements, controls=plant.controls,
                                 dt=plant.dt, t0=options.t0, run_meta=meta,
                                 flush_every=flush_every or max(1, round(1.0 / plant.dt)),  # default: 1 s
                                 recording=recording, trace_every=trace_every)
        if raw_peer:
            self.listener = listen(endpoint, raw=raw, token=options.token)
        else:
            self.listener = listen(endpoint, max_frame=max_frame, token=options.token,
                                   also=(options.controller_token,) if options.controller_token else ())
            check_listening(self.listener, options.token)

    @property
    def address(self) -> str:
        """Where controllers connect (the real port when port 0 was asked for)."""
        return self.listener.address

    def serve(self) -> tuple[RunOutcome | None, RunFailed | None]:
        """Serve the run; (outcome, None) when it finished, (None, why) when it failed."""
        try:
            return self.server.serve(), None
        except RunFailed as e:
            return None, e
        finally:
            self.listener.close()

    def finish(self, outcome: RunOutcome | None, error: str | None) -> dict:
        """Close the results and write summary.json (SUMMARY_KEYS); returns it. A results file
        that could not be written (disk full) makes the run incomplete, with that error."""
        self.close()
        if (lost := self.recorder.write_error) is not None:
            error = f"{error}; {lost}" if error else lost
        summary = run_summary(self.options, self.recorder, outcome, error, timeline=self.server.timeline)
        if self.kept_previous:
            summary["error"] = f"{summary['error']} (nothing was run: the previous results in {self.out_dir} are kept)"
            return summary
        try:
            self.recorder.write_summary(summary)
        except OSError as e:
            summary["error"] = f"{summary['error']}; writing summary.json failed ({e.strerror})"
        return summary

    def close(self) -> None:
        if self.listener is not None:
            self.listener.close()
        if self.recorder is not None:
            self.recorder.close()
        if not self.previous.settled:  # never reached step 0: as if it had not been tried
            self.kept_previous = self.previous.restore()

    def _release(self) -> None:
        if self._own_lock is not None:
            self._own_lock.release()

    def __enter__(self) -> PlantRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
        self._release()


def run_summary(options: ServeOptions, rec: Recorder, outcome: RunOutcome | None, error: str | None, *,
                timeline: list[dict] | None = None) -> dict:
    """The one summary shape (SUMMARY_KEYS); a failed run says how far it got and why, and who
    was active until then (`timeline`: the serving loop's, closed at the last recorded step)."""
    steps = outcome.steps if outcome else rec.rows_written
    wall = outcome.wall_s if outcome else None
    controllers = outcome.controllers if outcome else _closed(timeline or [], rec.written_last_step)
    summary = {
        "complete": error is None and outcome is not None, "steps": steps, "n_steps": options.n_steps,
        "last_complete_step": rec.written_last_step, "wall_s": wall, "steps_per_s": steps / wall if wall else None,
        "transport": options.transport, "controllers": controllers,
        "trace_sha256": rec.trace_sha256, "scenario_hash": options.scenario_hash or None, "error": error,
        "step_time_us": None, "realtime": outcome.realtime if outcome else None,
    }
    if outcome and len(outcome.step_times):
        ts = sorted(outcome.step_times)
        q = lambda p: ts[min(len(ts) - 1, int(p * (len(ts) - 1)))] * 1e6  # noqa: E731
        summary["step_time_us"] = {"p50": q(0.5), "p99": q(0.99), "max": ts[-1] * 1e6}
    return summary


def _closed(timeline: list[dict], last_step: int | None) -> list[dict]:
    """The timeline of a run that ended early: segments past the last recorded step dropped,
    an open one closed there."""
    if last_step is None:
        return []
    out = []
    for seg in timeline:
        if seg["from_step"] > last_step:
            continue
        to = seg["to_step"]
        out.append({**seg, "to_step": last_step if to is None or to > last_step else to})
    return out
