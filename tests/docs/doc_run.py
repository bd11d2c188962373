"""Run a doc block's commands as a user types them: in a fresh copy of the repository (so that
results/ and build/ folders land in tmp), each command through bash with a deadline, terminal
commands as concurrent processes started in the order written. The ports a page names are
replaced by free ones, so that the tests run beside anything else on the machine."""
from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from tests.docs.doc_blocks import Block, Plan, Step, steps

ROOT = Path(__file__).resolve().parents[2]
LOOPBACK_PORT = re.compile(r"(?<=127\.0\.0\.1:)(\d{4,5})\b")
TAIL = 40  # lines of a failing command's output in the message


def repository_copy(dest: Path) -> Path:
    """The repository's files (tracked and new, not ignored; no figures) under dest."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                             capture_output=True, check=True, timeout=60).stdout
        names = [n for n in out.decode().split("\0") if n]
    except (OSError, subprocess.CalledProcessError):  # a source tree without git
        skip = {".git", ".venv", "results", "build", "__pycache__"}
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*")
                 if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]
    for name in names:
        src = ROOT / name
        if name.endswith(".png") or not src.is_file():
            continue
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dest / name)
    return dest


def free_port_pair() -> int:
    """A loopback port P with P + 1 free too (raw+tcp with two connections uses both)."""
    for _ in range(200):
        with socket.socket() as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            if port >= 65535:
                continue
            with socket.socket() as b:
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
            return port
    raise RuntimeError("no free pair of loopback ports")


def with_free_ports(commands: list[str]) -> tuple[list[str], dict[str, int]]:
    written = sorted({p for c in commands for p in LOOPBACK_PORT.findall(c) if p != "0"})
    mapping = {p: free_port_pair() for p in written}
    return [LOOPBACK_PORT.sub(lambda m: str(mapping.get(m.group(1), m.group(1))), c) for c in commands], mapping


@dataclass
class Proc:
    step: Step
    command: str
    popen: subprocess.Popen
    lines: list[str] = field(default_factory=list)
    first_line: threading.Event = field(default_factory=threading.Event)
    readers: list[threading.Thread] = field(default_factory=list)

    def read(self, stream) -> None:
        for line in iter(stream.readline, ""):
            self.lines.append(line.rstrip("\n"))
            self.first_line.set()
        stream.close()

    def output(self) -> str:
        return "\n".join(self.lines[-TAIL:])

    def stop(self) -> None:
        """End this process group (bash and what it started), TERM first."""
        if self.popen.poll() is None:
            for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
                try:
                    os.killpg(self.popen.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self.popen.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        for t in self.readers:
            t.join(5.0)


def environment(plan: Plan) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN")}
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.update(MPLBACKEND="Agg", PYTHONUNBUFFERED="1", **plan.env)
    return env


def in_one_shell(command: str, state: Path) -> str:
    """The lines typed into one terminal share a shell: what one exports, activates or cd's
    into holds for the next (bash's own `export -p` and $PWD carry it from line to line)."""
    q = shlex.quote(str(state))
    return (f"[ -f {q} ] && . {q}\n{command}\n__rc=$?\n"
            f"{{ export -p; printf 'cd %q\\n' \"$PWD\"; }} > {q}\nexit $__rc")


def start(step: Step, command: str, cwd: Path, env: dict, state: Path | None = None) -> Proc:
    script = in_one_shell(command, state) if state is not None else command
    popen = subprocess.Popen(["bash", "-c", script], cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    proc = Proc(step, command, popen)
    t = threading.Thread(target=proc.read, args=(popen.stdout,), daemon=True)
    t.start()
    proc.readers.append(t)
    return proc


class BlockFailed(AssertionError):
    pass


def failure(block: Block, proc: Proc, what: str, procs: list[Proc]) -> BlockFailed:
    others = [f"--- {p.step.shown!r} (line {p.step.line}):\n{p.output()}" for p in procs if p is not proc]
    ran = f" (run as `{proc.command}`)" if proc.command != proc.step.shown else ""
    return BlockFailed(f"{block.source}:{proc.step.line}: `{proc.step.shown}`{ran} {what}\n"
                       f"--- its output (last {TAIL} lines):\n{proc.output()}\n" + "\n".join(others))


def run_block(block: Block, plan: Plan, workdir: Path) -> list[Proc]:
    """Run every step; raise BlockFailed naming the file, line and command that failed."""
    todo = [s for s in steps(block, plan) if s.skip is None]
    commands, _ = with_free_ports([s.command for s in todo])
    env, procs, captured = environment(plan), [], {}
    shell_state = workdir / ".doc-test-shell"
    try:
        for step, command in zip(todo, commands):
            if step.after_all:
                for earlier in procs:
                    try:
                        earlier.popen.wait(plan.timeout)
                    except subprocess.TimeoutExpired:
                        raise failure(block, earlier, f"had not ended {plan.timeout:g} s later, when "
                                                      f"line {step.line} was to start", procs)
            command = fill_captures(block, plan, command, procs, captured, step)
            # terminal lines each open a terminal; the others are typed into the first one
            proc = start(step, command, workdir, env, None if step.terminal else shell_state)
            procs.append(proc)
            deadline = time.monotonic() + plan.timeout
            if step.terminal:  # the next line is typed once this one shows it is up
                while not proc.first_line.wait(0.05):
                    if proc.popen.poll() is not None or time.monotonic() > deadline:
                        break
                continue
            try:
                proc.popen.wait(plan.timeout)
            except subprocess.TimeoutExpired:
                raise failure(block, proc, f"did not finish within its deadline of {plan.timeout:g} s", procs)
            check(block, proc, procs)
        for proc in procs:  # the terminals: each must end by itself
            try:
                proc.popen.wait(max(1.0, plan.timeout))
            except subprocess.TimeoutExpired:
                raise failure(block, proc, f"was still running {plan.timeout:g} s after the block's last "
                                           "command", procs)
            check(block, proc, procs)
    finally:
        for proc in procs:
            proc.stop()
    return procs


def check(block: Block, proc: Proc, procs: list[Proc]) -> None:
    for t in proc.readers:
        t.join(10.0)
    if proc.popen.returncode != proc.step.exit_code:
        raise failure(block, proc, f"exited {proc.popen.returncode} (expected {proc.step.exit_code})", procs)


def fill_captures(block: Block, plan: Plan, command: str, procs: list[Proc], captured: dict, step: Step) -> str:
    for name, pattern in plan.captures:
        if not re.search(rf"\b{re.escape(name)}\b", command):
            continue
        deadline = time.monotonic() + plan.timeout
        while name not in captured:
            for p in reversed(procs):
                if m := next(filter(None, (re.search(pattern, line) for line in list(p.lines))), None):
                    captured[name] = m.group(1)
                    break
            else:
                if time.monotonic() > deadline:
                    raise BlockFailed(f"{block.source}:{step.line}: no earlier output matched {pattern!r} "
                                      f"(for {name} in `{step.shown}`) within {plan.timeout:g} s")
                time.sleep(0.05)
        command = re.sub(rf"\b{re.escape(name)}\b", captured[name], command)
    return command
