"""The --executor option of `plant-server study` and `calibrate`: where the runs go.

    local               a process pool on this machine (the default; nothing to install)
    dask://HOST:PORT    the Dask scheduler at HOST:PORT (tcp); dask+tls://HOST:PORT with TLS
                        from Dask's own configuration (docs/cluster.md)
    dask-local:N        a Dask LocalCluster of N worker processes here, for a quick try

Pure: parsing and the options' text, no Dask import.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["ExecutorSpec", "ClusterError", "parse_executor", "add_executor_arguments", "stopped", "RETRIES",
           "EXIT_USAGE", "EXIT_INTERRUPTED"]

RETRIES = 2  # a case whose worker died is started again at most this many times
EXIT_USAGE, EXIT_INTERRUPTED = 2, 130


class ClusterError(RuntimeError):
    """The cluster cannot be used (no Dask, scheduler unreachable, workers with other code)."""


@dataclass(frozen=True)
class ExecutorSpec:
    kind: str  # "local" | "dask" | "dask-local"
    address: str | None = None  # dask: the scheduler as Dask writes it (tcp://H:P, tls://H:P)
    workers: int | None = None  # dask-local: worker processes
    text: str = "local"

    @property
    def is_dask(self) -> bool:
        return self.kind != "local"


_FORMS = "local, dask://HOST:PORT, dask+tls://HOST:PORT or dask-local:N"


def parse_executor(text: str) -> ExecutorSpec:
    """ExecutorSpec of an --executor value; ValueError saying what is wrong and what is allowed."""
    t = (text or "").strip()
    if t == "local":
        return ExecutorSpec("local", text=t)
    if m := re.fullmatch(r"dask-local:(\d+)", t):
        n = int(m.group(1))
        if n < 1:
            raise ValueError(f"--executor {t}: N must be >= 1")
        return ExecutorSpec("dask-local", workers=n, text=t)
    if m := re.fullmatch(r"dask(\+tls)?://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9._-]+):(\d+)", t):
        port = int(m.group(3))
        if not 0 < port < 65536:
            raise ValueError(f"--executor {t}: port {port} is out of range 1..65535")
        scheme = "tls" if m.group(1) else "tcp"
        return ExecutorSpec("dask", address=f"{scheme}://{m.group(2)}:{port}", text=t)
    if t.startswith("dask"):
        raise ValueError(f"--executor {t!r}: expected dask://HOST:PORT (the scheduler's address, "
                         "e.g. dask://10.0.0.5:8786) or dask-local:N (N worker processes here)")
    raise ValueError(f"--executor {t!r}: expected {_FORMS}")


def add_executor_arguments(parser, unit: str) -> None:
    """--executor and --retries, the same for study and calibrate; `unit` names one task."""
    parser.add_argument("--executor", default="local", metavar="WHERE",
                        help=f"where the {unit}s run: local (default: processes here), dask://HOST:PORT "
                             "(a Dask scheduler; dask+tls:// with Dask's TLS settings) or dask-local:N "
                             "(N Dask worker processes here); Dask needs pip install 'pantocosim[cluster]' "
                             "(docs/cluster.md)")
    parser.add_argument("--retries", type=int, default=RETRIES, metavar="N",
                        help=f"start a {unit} again at most N times when the process running it dies "
                             f"(default {RETRIES}; on dask://, the scheduler's "
                             "distributed.scheduler.allowed-failures decides)")


def stopped(command: str, exc: BaseException, manifest, what_reuse_does: str) -> int:
    """Say why `plant-server COMMAND` stopped before the end (Ctrl-C or SIGTERM: 130; a cluster
    that cannot be used: 2) and what the manifest allows; the exit status."""
    import sys
    if isinstance(exc, KeyboardInterrupt):
        print(f"plant-server {command}: interrupted; what finished is in {manifest}: the same command with --reuse "
              f"{what_reuse_does}", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"plant-server {command}: {exc}", file=sys.stderr)
    return EXIT_USAGE
