"""The worker plugin of a dask-local cluster: its workers ignore SIGINT. They sit in the
terminal's process group, so Ctrl-C reaches them too; ignoring it leaves Ctrl-C to the
client, which cancels the runs and shuts the cluster down (otherwise every worker printed
its own KeyboardInterrupt). Imported only where Dask is (dask_backend, the workers).
"""
from __future__ import annotations

import signal

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["IgnoreSigint"]


class IgnoreSigint(WorkerPlugin):
    name = "pantocosim-ignore-sigint"

    def setup(self, worker) -> None:
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not this process's main thread: leave it
            pass
