"""The suite's own layout (docs/development.md, Tests): kits import by their package name, no test
module imports another test module, and nothing in tests/ edits sys.path."""
from __future__ import annotations

import ast

from tests.kit import ROOT

TESTS = ROOT / "tests"
KITS = {p.stem for p in TESTS.rglob("*.py") if p.stem != "__init__" and not p.stem.startswith("test_")}


def problems(path, root=ROOT) -> list[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for name in names:
            last = name.split(".")[-1]
            if name in KITS and name != "conftest":  # a kit by its bare name: only sys.path made that work
                out.append(f"{path.relative_to(root)}:{node.lineno}: import {name} by its package name (tests....{name})")
            elif last.startswith("test_") or name == "conftest" or name.endswith(".conftest"):
                out.append(f"{path.relative_to(root)}:{node.lineno}: imports the test module {name}: move what it "
                           "shares into a kit")
        if isinstance(node, ast.Attribute) and node.attr in ("insert", "append") and \
                isinstance(node.value, ast.Attribute) and node.value.attr == "path" and \
                isinstance(node.value.value, ast.Name) and node.value.value.id == "sys":
            out.append(f"{path.relative_to(root)}:{node.lineno}: sys.path.{node.attr}: use pyproject's pythonpath")
    return out


def test_kits_import_by_package_name_and_tests_import_no_test_module():
    found = [line for p in sorted(TESTS.rglob("*.py")) if "slaves" not in p.parts for line in problems(p)]
    assert found == [], "\n".join(found)


def test_the_rule_sees_a_violation(tmp_path):
    f = tmp_path / "test_bad.py"
    f.write_text("import sys\nsys.path.insert(0, 'x')\nfrom run_kit import serve\nfrom test_reliability import Raw\n")
    found = problems(f, root=tmp_path)
    assert len(found) == 3, found
    assert any("sys.path.insert" in x for x in found)
    assert any("import run_kit by its package name" in x for x in found)
    assert any("imports the test module test_reliability" in x for x in found)
