"""The shape rules of DESIGN.md §1, enforced."""
import ast
from pathlib import Path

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


def test_controller_client_never_imports_plant_server():
    assert [str(p) for p in py_files("controller_client") if "plant_server" in imports(p)] == []


def test_plant_server_imports_controller_client_only_in_the_launcher():
    # launch.py runs the in-process (memory) controller; nothing else may know controllers.
    users = [p.name for p in py_files("plant_server") if "controller_client" in imports(p)]
    assert users in ([], ["launch.py"])
