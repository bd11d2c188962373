"""Every Python process the suite starts logs its command line and CPU time when it ends.

`python -m pytest -p bench.suite_cpu --suite-cpu-processes` puts this folder on PYTHONPATH and
names a log (SUITE_CPU_LOG), so every Python process started below the session (a plant, a
controller, a study's pool, a Dask worker, a doc command) imports this at start-up and, at its
exit (atexit, or a SIGTERM it does not handle itself), appends one line: its CPU (user +
system, its own, not its children's), the seconds it lived, and its argv. The plugin groups the
lines by kind of process (bench/suite_cpu.py). Processes ended by SIGKILL or os._exit (forked
pool workers) write nothing: the table says how much of the total it covers."""
import atexit
import json
import os
import resource
import signal
import sys
import time

_LOG = os.environ.get("SUITE_CPU_LOG")
_BORN = time.time()
_done = False


def _write():
    global _done
    if _done or not _LOG:
        return
    _done = True
    u = resource.getrusage(resource.RUSAGE_SELF)
    line = json.dumps({"cpu": u.ru_utime + u.ru_stime, "lived": time.time() - _BORN,
                       "argv": list(getattr(sys, "orig_argv", sys.argv)), "pid": os.getpid()}) + "\n"
    try:
        fd = os.open(_LOG, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line.encode())
        finally:
            os.close(fd)
    except OSError:
        pass


def _on_sigterm(signum, frame):
    _write()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


if _LOG:
    atexit.register(_write)
    try:
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread
        pass
