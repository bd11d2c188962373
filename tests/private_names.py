"""Where a module reaches for a private name of another module, read from the source (nothing is
imported). Used by test_layout_rules.py: a leading underscore means "this module's own", so
code elsewhere asks for a public name instead (give the owner the method it needs).

What counts as a crossing:
- `from m import _x` / `import m._x` of a name or module private to another module. A private
  module (`_stepcodec`, `_fekernel`: compiled kernels) is private to its package: the modules
  of that package may import it, nobody else.
- `obj._x` (read, set or called) where `_x` is not this module's own: not defined here as a
  function, a class, a name, an attribute of `self`/`cls`, or a `__slots__` entry. So
  `self._x` of an attribute inherited from another module's class is one too.

What does not: dunder names (`__init__`); a namedtuple's documented methods (`_make`,
`_replace`, `_asdict`, `_fields`, `_field_defaults`: public, the underscore only keeps them
apart from field names); attributes of a module from outside the project (`os._exit`,
`sys._getframe`: the standard library's documented functions).

Known limit (a heuristic over names, not types): a module that defines `_x` itself may touch
another object's `_x` unseen."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT_PACKAGES = ("protocol", "plant_server", "controller_client", "pantocosim")
FOLDERS = PROJECT_PACKAGES + ("bench", "examples", "tests")  # every .py file of the project
NAMEDTUPLE_API = frozenset({"_make", "_replace", "_asdict", "_fields", "_field_defaults"})


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def project_files(root: Path = ROOT) -> list[Path]:
    return sorted(p for folder in FOLDERS for p in (root / folder).rglob("*.py")
                  if not any(part.startswith(".") or part == "__pycache__" for part in p.relative_to(root).parts))


def module_name(path: Path, root: Path = ROOT) -> str:
    return ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")


def _own_names(tree: ast.AST) -> set[str]:
    own: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            own.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
        elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
              and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
            own.add(node.attr)
        elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__slots__" for t in node.targets):
            own |= {c.value for c in ast.walk(node.value) if isinstance(c, ast.Constant) and isinstance(c.value, str)}
    return own


def _outside_modules(tree: ast.AST) -> set[str]:
    """Names bound to a module from outside the project (`import os`, `import numpy as np`)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] not in FOLDERS:
                    out.add(a.asname or a.name.split(".")[0])
    return out


def _private_module_ok(dotted: str, importer_package: str) -> bool:
    """`dotted` names a private module (or a name in one): only its own package may use it."""
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if private(part):
            owner = ".".join(parts[:i])
            return importer_package == owner or importer_package.startswith(owner + ".") if owner else False
    return True


def _is_module(package: str, name: str, root: Path) -> bool:
    folder = root.joinpath(*package.split(".")) if package else root
    return any(folder.glob(f"{name}.*")) or (folder / name).is_dir()


def crossings(source: str, module: str, *, is_package: bool = False, root: Path = ROOT) -> list[str]:
    """Each private name of another module that `source` (the module `module`) uses: 'line N: what'."""
    tree = ast.parse(source)
    own, outside = _own_names(tree), _outside_modules(tree)
    package = module if is_package else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if not _private_module_ok(a.name, package):
                    found.append(f"line {node.lineno}: import {a.name}")
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            if not _private_module_ok(base, package):
                found.append(f"line {node.lineno}: from {base} import {', '.join(a.name for a in node.names)}")
                continue
            for a in node.names:
                if private(a.name) and not (_is_module(base, a.name, root)
                                            and _private_module_ok(f"{base}.{a.name}", package)):
                    found.append(f"line {node.lineno}: from {base} import {a.name}")
        elif isinstance(node, ast.Attribute) and private(node.attr):
            if node.attr in own or node.attr in NAMEDTUPLE_API:
                continue
            if isinstance(node.value, ast.Name) and node.value.id in outside:
                continue
            found.append(f"line {node.lineno}: {ast.unparse(node.value)}.{node.attr}")
    return sorted(set(found), key=lambda s: (int(s.split(":")[0].split()[1]), s))


def project_crossings(root: Path = ROOT) -> dict[str, list[str]]:
    """file -> its crossings, for every file of the project that has any."""
    out = {}
    for path in project_files(root):
        got = crossings(path.read_text(), module_name(path, root), is_package=path.name == "__init__.py", root=root)
        if got:
            out[path.relative_to(root).as_posix()] = got
    return out
