"""The shell blocks of the docs and the examples' usage lines, and what their markers say.

Pure parsing (no processes; doc_run.py runs them). A block is a fenced code block; a shell
block (```bash, ```sh, ```console, ```shell) is run by tests/docs/test_doc_commands.py as
written unless an HTML comment right before it says otherwise:

    <!-- doc-test: skip needs two hosts -->                       not run, and why
    <!-- doc-test: terminals -->                                   each line in its own terminal
    <!-- doc-test: replace "--realtime 1" "--realtime 4"; why 15 s of wall time, not 60 -->

Directives, separated by `;` (words are shell words: quote what holds spaces):

    skip REASON…                  the block is not run (the reason is required)
    skip-command TEXT REASON…     the commands containing TEXT are not run
    terminals                     every command runs in its own terminal (a process of its own)
    terminal TEXT                 the commands containing TEXT do
    wait TEXT                     the command containing TEXT starts once every earlier one has
                                  ended (typed after the previous run is over)
    replace OLD NEW               in every command (the marker says what the test changes)
    append PREFIX TEXT            TEXT after every command that starts with PREFIX
    setup COMMAND                 run before the block (what the page assumes was done); one
                                  that ends in `&` is left running, as in another terminal
    peer AFTER COMMAND            another terminal, started after the command containing AFTER
                                  (the side the page says to start by hand: a Simulink model)
    capture NAME REGEX            NAME in later commands is group 1 of REGEX in earlier output
                                  (the latest command's output first)
    exit CODE TEXT                the command containing TEXT exits CODE (default 0)
    env NAME=VALUE                in every command's environment
    timeout SECONDS               each command's deadline (default DEFAULT_TIMEOUT)
    why REASON…                   why the block is adapted (free text)

A terminal command is started and left running; the next command starts once it has printed a
line (or ended), the order of typing into terminals. Every process must end, with its code,
before its deadline."""
from __future__ import annotations

import ast
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

SHELL = {"bash", "sh", "shell", "console", "zsh"}
DEFAULT_TIMEOUT = 240.0
# A line of a non-shell block that starts with one of these is a command hiding in the wrong block.
COMMAND_WORDS = ("plant-server ", "controller-client ", "python ", "python3 ", "pip ", "pythonfmu ", "dask ",
                 "$ ")

FENCE = re.compile(r"^(?P<indent> {0,3})(?P<fence>`{3,}|~{3,})(?P<info>[^`\n]*)$")
MARKER = re.compile(r"^[ \t]*<!--\s*doc-test:(?P<body>.*?)-->[ \t]*$", re.S | re.M)  # on lines of its own


class MarkerError(ValueError):
    """A marker that cannot be read: the message names the file and line."""


@dataclass(frozen=True)
class Block:
    source: str            # the file, relative to the repository
    line: int              # the line of the opening fence (1-based)
    lang: str              # the fence's info word ("" when none)
    text: str
    marker: str | None = None    # the doc-test marker right before it
    marker_line: int | None = None

    @property
    def where(self) -> str:
        return f"{self.source}:{self.line}"

    def commands(self) -> list[tuple[int, str]]:
        """(line, command) for each command: continuation lines joined, comment lines dropped,
        a `$ ` prompt taken off."""
        out, pending, start = [], "", 0
        for i, raw in enumerate(self.text.splitlines(), self.line + 1):
            line = raw.rstrip()
            if not pending and (not line.strip() or line.lstrip().startswith("#")):
                continue
            if not pending:
                start = i
                line = line.removeprefix("$ ")
            if line.endswith("\\"):
                pending += line[:-1] + " "
                continue
            out.append((start, (pending + line).strip()))
            pending = ""
        if pending:
            out.append((start, pending.strip()))
        return out


def markdown_blocks(path: Path, root: Path, problems: list[str] | None = None) -> list[Block]:
    """Every fenced block of a Markdown page, with the doc-test marker that precedes it. A
    marker with no block right after it is an error (a stale marker tests nothing): raised,
    or added to `problems` when given."""
    text = path.read_text(encoding="utf-8")
    source = str(path.relative_to(root))
    markers = {}  # line number of the first line after the comment -> (body, comment's line)
    for m in MARKER.finditer(text):
        after = text.count("\n", 0, m.end()) + 2
        markers[after] = (" ".join(m.group("body").split()), text.count("\n", 0, m.start()) + 1)
    lines = text.splitlines()
    blocks, i, used = [], 0, set()
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, lang = m.group("fence"), (m.group("info").strip().split() or [""])[0]
        j = i + 1
        while j < len(lines) and not lines[j].strip().startswith(fence):
            j += 1
        marker = markers.get(i + 1)
        if marker:
            used.add(i + 1)
        blocks.append(Block(source, i + 1, lang, "\n".join(lines[i + 1:j]), *(marker or (None, None))))
        i = j + 1
    for after, (_, line) in markers.items():
        if after not in used:
            error = f"{source}:{line}: a doc-test marker must be the line right before a ``` block"
            if problems is None:
                raise MarkerError(error)
            problems.append(error)
    return blocks


def example_blocks(path: Path, root: Path) -> list[Block]:
    """An example's usage lines: the indented command lines of its module docstring, one block."""
    source = path.read_text(encoding="utf-8")
    doc = ast.get_docstring(ast.parse(source), clean=False) or ""
    lines = source.splitlines()
    found = []
    for raw in doc.splitlines():
        if raw.startswith("    ") and raw.strip().startswith(COMMAND_WORDS):
            no = next(n for n, line in enumerate(lines, 1) if line == raw)
            found.append((no, raw.strip()))
    if not found:
        return []
    return [Block(str(path.relative_to(root)), found[0][0] - 1, "bash", "\n".join(c for _, c in found))]


# --- markers --------------------------------------------------------------------------------

@dataclass
class Plan:
    """What a block's marker asks of its test."""
    skip: str | None = None
    skip_commands: dict[str, str] = field(default_factory=dict)
    all_terminals: bool = False
    terminals: list[str] = field(default_factory=list)
    waits: list[str] = field(default_factory=list)
    replace: list[tuple[str, str]] = field(default_factory=list)
    append: list[tuple[str, str]] = field(default_factory=list)
    setup: list[str] = field(default_factory=list)
    peers: list[tuple[str, str]] = field(default_factory=list)
    captures: list[tuple[str, str]] = field(default_factory=list)
    exits: dict[str, int] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)
    timeout: float = DEFAULT_TIMEOUT
    why: str = ""


ARITY = {"terminals": 0, "terminal": 1, "wait": 1, "replace": 2, "append": 2, "setup": 1, "peer": 2, "capture": 2,
         "exit": 2, "env": 1, "timeout": 1}


def parse_marker(body: str | None, where: str) -> Plan:
    plan = Plan()
    if not body:
        return plan
    lexer = shlex.shlex(body, posix=True, punctuation_chars=";")
    lexer.whitespace_split = True
    try:
        tokens = list(lexer)
    except ValueError as e:
        raise MarkerError(f"{where}: doc-test marker {body!r}: {e}") from None
    directives, current = [], []
    for t in tokens:
        if t == ";":
            directives.append(current)
            current = []
        else:
            current.append(t)
    directives.append(current)
    for words in filter(None, directives):
        verb, args = words[0], words[1:]
        if verb in ("skip", "why", "skip-command"):
            need = 2 if verb == "skip-command" else 1
            if len(args) < need:
                raise MarkerError(f"{where}: doc-test `{verb}` needs {'TEXT and ' if need == 2 else ''}a reason")
            if verb == "skip":
                plan.skip = " ".join(args)
            elif verb == "why":
                plan.why = " ".join(args)
            else:
                plan.skip_commands[args[0]] = " ".join(args[1:])
            continue
        if verb not in ARITY:
            raise MarkerError(f"{where}: unknown doc-test directive {verb!r} (known: skip, skip-command, why, "
                              f"{', '.join(ARITY)})")
        if len(args) != ARITY[verb]:
            raise MarkerError(f"{where}: doc-test `{verb}` takes {ARITY[verb]} argument(s), got {args}")
        if verb == "terminals":
            plan.all_terminals = True
        elif verb == "terminal":
            plan.terminals.append(args[0])
        elif verb == "wait":
            plan.waits.append(args[0])
        elif verb in ("replace", "append", "peer", "capture"):
            getattr(plan, {"replace": "replace", "append": "append", "peer": "peers",
                           "capture": "captures"}[verb]).append((args[0], args[1]))
        elif verb == "setup":
            plan.setup.append(args[0])
        elif verb == "exit":
            plan.exits[args[1]] = int(args[0])
        elif verb == "env":
            name, sep, value = args[0].partition("=")
            if not sep:
                raise MarkerError(f"{where}: doc-test `env` takes NAME=VALUE, got {args[0]!r}")
            plan.env[name] = value
        elif verb == "timeout":
            plan.timeout = float(args[0])
    return plan


@dataclass(frozen=True)
class Step:
    """One command as the test runs it."""
    line: int
    shown: str              # as the page shows it
    command: str            # as the test runs it (replace / append applied)
    terminal: bool
    exit_code: int
    skip: str | None = None
    after_all: bool = False  # starts once every earlier process has ended


COMMENT = re.compile(r"\s+#\s.*$")


def steps(block: Block, plan: Plan) -> list[Step]:
    """The block's commands in order, as the marker adapts them; setup first, peers after
    the command they follow."""
    out = [Step(block.line, f"(the test's setup) {s}", s.removesuffix("&").strip(), s.endswith("&"), 0)
           for s in plan.setup]  # `COMMAND &`: left running, as in another terminal
    for line, shown in block.commands():
        cmd = shown
        for old, new in plan.replace:
            cmd = cmd.replace(old, new)
        for prefix, text in plan.append:
            if cmd.startswith(prefix):
                m = COMMENT.search(cmd)
                cmd = cmd[:m.start()] + " " + text + cmd[m.start():] if m else cmd + " " + text
        skip = next((why for text, why in plan.skip_commands.items() if text in shown), None)
        terminal = plan.all_terminals or any(t in shown for t in plan.terminals)
        code = next((c for text, c in plan.exits.items() if text in shown), 0)
        out.append(Step(line, shown, cmd, terminal, code, skip, any(t in shown for t in plan.waits)))
        out += [Step(line, f"(the test's peer) {peer}", peer, True, 0)
                for after, peer in plan.peers if after in shown]
    return out


def unused_texts(block: Block, plan: Plan) -> list[str]:
    """Marker texts that match no command: a marker that has gone stale."""
    shown = [s for _, s in block.commands()]
    texts = [*plan.skip_commands, *plan.terminals, *plan.waits, *plan.exits, *(a for a, _ in plan.peers),
             *(p for p, _ in plan.append)]
    bad = [t for t in texts if not any(t in s for s in shown)]
    bad += [old for old, _ in plan.replace if not any(old in s for s in shown)]
    return bad


def looks_like_commands(block: Block) -> bool:
    """A non-shell block whose lines start like commands: they would escape the test."""
    return block.lang not in SHELL and any(line.lstrip().startswith(COMMAND_WORDS)
                                           for line in block.text.splitlines())
