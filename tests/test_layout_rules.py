"""The shape rules of the repository, enforced: which package may import which (over the
import graph of import_graph.py: every import statement, lazy ones included), where
I/O may happen, that no private name crosses modules (private_names.py), and that no
source file grows above MAX_LINES."""
import ast
from pathlib import Path

import pytest
from tests.import_graph import import_graph, inside
from tests.private_names import FOLDERS, crossings, project_crossings

ROOT = Path(__file__).resolve().parents[1]
IO_MODULES = {"socket", "selectors", "asyncio", "threading", "zenoh", "ssl", "subprocess", "time"}


def imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def py_files(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def test_only_transports_import_socket_or_zenoh():
    offenders = [str(p.relative_to(ROOT)) for pkg in ("protocol", "plant_server", "controller_client")
                 for p in py_files(pkg)
                 if {"socket", "zenoh"} & imports(p) and "protocol/transports" not in p.as_posix()]
    assert offenders == []


def test_protocol_core_does_no_io():
    offenders = {str(p.relative_to(ROOT)): sorted(IO_MODULES & imports(p)) for p in py_files("protocol")
                 if "transports" not in p.parts and IO_MODULES & imports(p)}
    assert offenders == {}


# --- which package may import which ------------------------------------------------------
# Each rule: (who, the modules it must not import). A rule is broken by an edge a -> b with
# `who(a)` and `forbidden(a, b)`.
MODELS_MUST_NOT = ("plant_server.serving", "plant_server.results", "plant_server.cli", "plant_server.launch",
                   "plant_server.studies", "plant_server.calibration", "plant_server.validation",
                   "plant_server.plants", "plant_server.config", "plant_server.api", "plant_server.replay",
                   "plant_server.commands", "plant_server.analysis", "plant_server.plant_run")
# The one module that starts controllers in-process (the memory transport): nothing else in
# plant_server knows the controller side.
RUNS_CONTROLLERS_IN_PROCESS = ("plant_server.launch",)
CLUSTER_MUST_NOT = ("plant_server.studies", "plant_server.calibration", "plant_server.validation",
                    "plant_server.commands", "plant_server.serving", "plant_server.plants", "plant_server.models", "plant_server.launch",
                    "plant_server.config", "plant_server.plant_run")

RULES = {
    "protocol imports nothing of ours but protocol":
        (lambda a: inside(a, "protocol"), lambda a, b: not inside(b, "protocol")),
    "controller_client never imports plant_server":
        (lambda a: inside(a, "controller_client"), lambda a, b: inside(b, "plant_server")),
    "plant_server/models imports no serving, results, plants, config, analysis or command code":
        (lambda a: inside(a, "plant_server.models"), lambda a, b: inside(b, *MODELS_MUST_NOT)),
    "plant_server/analysis never imports serving":
        (lambda a: inside(a, "plant_server.analysis"), lambda a, b: inside(b, "plant_server.serving")),
    "only launch imports controller_client":
        (lambda a: inside(a, "plant_server") and a not in RUNS_CONTROLLERS_IN_PROCESS,
         lambda a, b: inside(b, "controller_client")),
    "plant_server/cluster runs tasks, whatever they are: it imports no command, physics or serving code":
        (lambda a: inside(a, "plant_server.cluster"), lambda a, b: inside(b, *CLUSTER_MUST_NOT)),
    "the commands are the edge: in plant_server, only cli imports plant_server/commands":
        (lambda a: inside(a, "plant_server") and not inside(a, "plant_server.commands", "plant_server.cli"),
         lambda a, b: inside(b, "plant_server.commands")),
}


def broken(rule: str, graph: dict[str, set[str]]) -> list[str]:
    who, forbidden = RULES[rule]
    return sorted(f"{a} -> {b}" for a, targets in graph.items() if who(a) for b in targets if forbidden(a, b))


@pytest.fixture(scope="module")
def graph():
    return import_graph()


@pytest.mark.parametrize("rule", RULES)
def test_package_rule(rule, graph):
    assert broken(rule, graph) == []


VIOLATIONS = {  # one edge that breaks each rule, to show the rule can fail
    "protocol imports nothing of ours but protocol": ("protocol.channel", "plant_server.results.recorder"),
    "controller_client never imports plant_server": ("controller_client.client", "plant_server.plants.lumped"),
    "plant_server/models imports no serving, results, plants, config, analysis or command code":
        ("plant_server.models.pantograph.chain", "plant_server.serving.server"),
    "plant_server/analysis never imports serving": ("plant_server.analysis.summary", "plant_server.serving.options"),
    "only launch imports controller_client": ("plant_server.serving.fallback", "controller_client.controllers"),
    "plant_server/cluster runs tasks, whatever they are: it imports no command, physics or serving code":
        ("plant_server.cluster.drive", "plant_server.studies.runner"),
    "the commands are the edge: in plant_server, only cli imports plant_server/commands":
        ("plant_server.launch", "plant_server.commands.run"),
}


@pytest.mark.parametrize("rule", RULES)
def test_package_rule_fails_on_a_violation(rule, graph):
    a, b = VIOLATIONS[rule]
    bad = {k: set(v) for k, v in graph.items()}
    bad.setdefault(a, set()).add(b)
    assert f"{a} -> {b}" in broken(rule, bad) and f"{a} -> {b}" not in broken(rule, graph)


# --- private names stay in their module (tests/private_names.py says what counts) -----------


def test_no_private_name_crosses_modules():
    """A leading underscore is the module's own: elsewhere, ask for a public name (give its
    owner the method you need). Every .py file of the project: packages, bench, examples, tests."""
    found = project_crossings()
    assert found == {}, "private names used outside their module:\n" + "\n".join(
        f"  {path} {where}" for path, got in found.items() for where in got)


CROSSINGS = {  # (source, the module it is): what the rule must report
    "from plant_server.models.fe.model import _cached\n": ("plant_server.validation.fe", "from plant_server.models.fe.model import _cached"),
    "from .config import _z\n": ("protocol.transports.zenoh.link", "from protocol.transports.zenoh.config import _z"),
    "def f(conn):\n    return conn._pub\n": ("protocol.transports.zenoh.listener", "conn._pub"),
    "def f(conn):\n    conn._gone = 'x'\n": ("protocol.transports.zenoh.listener", "conn._gone"),
    "class A(B):\n    def f(self):\n        return self._inherited\n": ("tests.kit", "self._inherited"),
    "from protocol import _stepcodec\n": ("tests.protocol.codec_kit", "from protocol import _stepcodec"),
    "import protocol._stepcodec\n": ("plant_server.api", "import protocol._stepcodec"),
}
NOT_CROSSINGS = {  # each is this module's own, documented public, or a private module of the package
    "class A:\n    def __init__(self):\n        self._x = 1\n    def same(self, other):\n        return other._x\n": "a.b",
    "class A:\n    __slots__ = ('_x',)\n": "a.b",
    "import os\nos._exit(0)\n": "tests.kit",
    "from protocol.messages import Step\nStep._make([0, ()])\n": "protocol.channel",
    "from . import _stepcodec\n": "protocol.step_codec",
    "from plant_server.models.fe import _fekernel\n": "plant_server.models.fe.kernel",
    "x = obj.__class__\n": "a.b",
}


@pytest.mark.parametrize("source", CROSSINGS)
def test_the_private_name_rule_reports_a_crossing(source):
    module, what = CROSSINGS[source]
    assert [line.split(": ", 1)[1] for line in crossings(source, module)] == [what]


@pytest.mark.parametrize("source", NOT_CROSSINGS)
def test_the_private_name_rule_leaves_a_module_its_own(source):
    assert crossings(source, NOT_CROSSINGS[source]) == []


# --- files stay at a few hundred lines (docs/architecture.md) -------------------------------
MAX_LINES = 400
SOURCE_SUFFIXES = ("*.py", "*.c")


def source_files(root: Path = ROOT) -> list[Path]:
    """Every .py and .c file of the project: the packages, tests, bench, examples, the top level."""
    found = [p for folder in FOLDERS for pattern in SOURCE_SUFFIXES for p in (root / folder).rglob(pattern)]
    found += [p for pattern in SOURCE_SUFFIXES for p in root.glob(pattern)]
    return sorted(p for p in found if p.is_file() and not any(
        part.startswith(".") or part in ("__pycache__", "build") or part.endswith(".egg-info")
        for part in p.relative_to(root).parts))


def too_long(files: list[Path], root: Path = ROOT) -> list[str]:
    """What to tell about each file above MAX_LINES: its path, its length and what to do."""
    out = []
    for path in files:
        n = len(path.read_text(encoding="utf-8", errors="replace").splitlines())
        if n > MAX_LINES:
            out.append(f"{path.relative_to(root).as_posix()}: {n} lines, above the limit of {MAX_LINES}; carve it "
                       "by idea (not by line count) into modules of their own, keeping its public names importable "
                       "where they were (docs/architecture.md: files stay at a few hundred lines, one idea each)")
    return out


def test_no_source_file_is_above_the_line_limit():
    found = too_long(source_files())
    assert found == [], "files too long:\n" + "\n".join(f"  {line}" for line in found)


def test_the_line_limit_reports_a_long_file(tmp_path):
    (tmp_path / "tests").mkdir()
    (tmp_path / "plant_server" / "serving").mkdir(parents=True)
    (tmp_path / "plant_server" / "serving" / "long.py").write_text("x = 1\n" * (MAX_LINES + 1))
    (tmp_path / "plant_server" / "serving" / "just.py").write_text("x = 1\n" * MAX_LINES)
    (tmp_path / "tests" / "long.c").write_text("int x;\n" * (MAX_LINES + 7))
    (tmp_path / ".venv").mkdir()
    (tmp_path / ".venv" / "theirs.py").write_text("x = 1\n" * 1000)  # not the project's
    found = too_long(source_files(tmp_path), tmp_path)
    assert [line.split(";")[0] for line in found] == [
        f"plant_server/serving/long.py: {MAX_LINES + 1} lines, above the limit of {MAX_LINES}",
        f"tests/long.c: {MAX_LINES + 7} lines, above the limit of {MAX_LINES}"]
    assert all("carve it by idea" in line for line in found)
