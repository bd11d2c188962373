"""The controller processes `plant-server run` starts, and what it owes them: a one-time
secret in their environment (so that nobody else takes their place), a log file each, a
restart of the lost one under on_controller_loss = "hold" (up to run.max_restarts), and a
stop at the end of the run, however it ends.

Each is `python -m controller_client SPEC --endpoint … --name NAME`, in a session of its
own: a Ctrl-C at the terminal reaches the plant only, which ends the run at a step boundary
and stops its controllers itself.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Callable

from protocol.transports.zenoh.config import ZENOH_LOGIN_ENV


def child_env(secret: bytes | None) -> dict:
    """A spawned controller's environment: the run's secret as its token (never on the command
    line, which every local user can read; /proc/PID/environ is the owner's only)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PANTOCOSIM_TOKEN", "PANTOCOSIM_TOKEN_FILE")}
    if secret is not None:
        env["PANTOCOSIM_TOKEN"] = secret.decode()
        if "PANTOCOSIM_TOKEN" not in os.environ and "PANTOCOSIM_TOKEN_FILE" not in os.environ:
            # A plant without a token asks Zenoh for no login (docs/zenoh.md, Security).
            env[ZENOH_LOGIN_ENV] = "0"
    return env


def safe_name(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


class ControllerProcess:
    """One controller as a child process; `start()` again restarts it (same command, same log)."""

    def __init__(self, c, endpoint: str, out_dir: Path, connect_timeout: float, secret: bytes | None):
        self.cmd = [sys.executable, "-m", "controller_client", c.spec, "--endpoint", endpoint, "--name", c.name,
                    "--quiet", "--connect-timeout", str(connect_timeout)]
        self.cmd += ["--standby"] * c.standby + ["--shadow"] * c.shadow
        self.group = getattr(c, "group", None)  # one pantograph's controller (--group), or every channel's
        if self.group is not None:
            self.cmd += ["--group", self.group]
        stem = safe_name(c.name if self.group is None else f"{self.group}.{c.name}")  # two groups, one name
        if c.params:  # as JSON in a file: every value arrives exactly (TOML text on --set did not)
            params_path = out_dir / f"controller-{stem}.params.json"
            params_path.write_text(json.dumps(c.params, indent=1, default=str) + "\n", encoding="utf-8")
            self.cmd += ["--params-json", str(params_path)]
        self.name = c.name
        self.secret = secret
        self.log_path = out_dir / f"controller-{stem}.log"
        self._log = open(self.log_path, "w")
        self.proc: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        self.proc = subprocess.Popen(self.cmd, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=child_env(self.secret), start_new_session=True)

    def dead(self, tail: bool = True) -> str | None:
        """Why it is gone (None: it runs), with the last lines it printed unless `tail` is False
        (the error says them already: the controller's own ERROR)."""
        rc = self.proc.poll()
        if rc is None:
            return None
        return f"the controller process {self.name!r} exited with status {rc}" + (f": {self.tail()}" if tail else "")

    def tail(self) -> str:
        self._log.flush()
        try:
            text = self.log_path.read_text().strip().splitlines()
        except OSError:
            return ""
        return " | ".join(text[-3:]) if text else "(no output)"

    def stop(self) -> None:
        """Ask it to end (SIGTERM): the run is over for it."""
        if self.proc.poll() is None:
            try:
                self.proc.terminate()
            except ProcessLookupError:
                pass

    def finish(self, timeout: float = 5.0) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(1.0)
        finally:
            self._log.close()


class Spawned:
    """The run's controller processes. `why_dead()` answers the serving loop's question "is the
    controller we wait for still there?" (server.peer_alive); `on_hold(name, k)` is told when the
    active controller is lost under "hold": the process of that name is then restarted when it
    has died, up to `max_restarts` times in the run."""

    def __init__(self, max_restarts: int, event: Callable[..., None]):
        self.procs: list[ControllerProcess] = []
        self.max_restarts = max_restarts
        self.restarts = 0
        self._event = event
        self._watch: ControllerProcess | None = None  # whose death ends the wait
        self._holding = False

    def add(self, p: ControllerProcess) -> None:
        self.procs.append(p)
        if self._watch is None:
            self._watch = p

    def on_hold(self, name: str, k: int, group: str | None = None) -> None:
        self._holding = True
        self._step = k
        self._watch = next((p for p in self.procs if p.name == name and getattr(p, "group", None) == group), None)

    def why_dead(self) -> str | None:
        p = self._watch
        if p is None or (why := p.dead()) is None:
            return None
        if not self._holding:
            return why
        if self.restarts >= self.max_restarts:
            return f"{why}; run.max_restarts = {self.max_restarts} restart(s) used up"
        self.restarts += 1
        self._event("restart", name=p.name, step=self._step, attempt=self.restarts, exit=p.proc.returncode)
        p.start()
        return None

    def dead(self, tail: bool = True) -> list[str]:
        return [why for p in self.procs if (why := p.dead(tail))]

    def stop(self) -> None:
        for p in self.procs:
            p.stop()

    def finish(self) -> None:
        for p in self.procs:
            p.finish()
