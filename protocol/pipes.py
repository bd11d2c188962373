"""What both command lines do when the reader of their output goes away (`plant-server run … |
head -2`): stop writing and exit quietly with 141 (128 + SIGPIPE, as `cat` or `seq` would), no
traceback. The run itself is not cut short: SIGPIPE stays ignored (Python's default), so a plant
never dies mid-run because a pipe closed; only the printing at the end stops.
"""
from __future__ import annotations

import functools
import os
import sys

EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE (13): what a shell shows for a writer whose reader left

__all__ = ["quiet_when_stdout_closes", "EXIT_BROKEN_PIPE"]


def quiet_when_stdout_closes(main):
    """Wrap a CLI's main(argv) -> int: a BrokenPipeError from stdout becomes EXIT_BROKEN_PIPE."""

    @functools.wraps(main)
    def wrapped(argv: list[str] | None = None) -> int:
        try:
            return main(argv)
        except BrokenPipeError:
            if not _stdout_closed():
                raise  # a socket's, not ours to hide
            # Python flushes stdout once more at exit: point it at /dev/null so that flush is quiet
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)
            return EXIT_BROKEN_PIPE

    return wrapped


def _stdout_closed() -> bool:
    try:
        sys.stdout.flush()  # what failed to go out is still buffered: this fails the same way
        return _pipe_without_reader(sys.stdout.fileno())
    except BrokenPipeError:
        return True
    except (OSError, ValueError):  # no stdout, or not a file descriptor (a test's capture)
        return False


def _pipe_without_reader(fd: int) -> bool:
    """True for a pipe whose reading end is closed (poll reports POLLERR on it)."""
    import select  # only here: the rare path
    if not hasattr(select, "poll"):
        return False
    p = select.poll()
    p.register(fd, select.POLLOUT)
    return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in p.poll(0))
