"""The core package `dijit_gym` imports none of its clients (baselines, agents, hw_bridge), anywhere:
they register through entry points (dijit_gym/registry.py) instead."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import dijit_gym

CLIENTS = ("baselines", "agents", "hw_bridge")
CORE = Path(dijit_gym.__file__).parent
MODULE_NAME = re.compile(rf"(?:{'|'.join(CLIENTS)})(?:\.\w+)*(?::[\w.]+)?")


def _imported_modules(tree: ast.AST, package: str) -> list[tuple[int, str]]:
    """Every module an import statement anywhere in `tree` (functions included) names, and every
    string that is a client's module path (`pkg.mod` or `pkg.mod:attr`, as importlib takes them)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                found.append((node.lineno, ".".join(base + ([node.module] if node.module else []))))
            else:
                found.append((node.lineno, node.module))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and MODULE_NAME.fullmatch(node.value):
            found.append((node.lineno, node.value))  # a module named for importlib, e.g. in a list
    return found


def _client_imports(root: Path) -> list[str]:
    bad = []
    for path in sorted(root.rglob("*.py")):
        package = ".".join(path.relative_to(root.parent).with_suffix("").parts[:-1])
        for line, module in _imported_modules(ast.parse(path.read_text(), str(path)), package):
            if module.split(".")[0] in CLIENTS:
                bad.append(f"{path.relative_to(root.parent)}:{line} imports {module}")
    return bad


def test_the_core_package_imports_none_of_its_clients():
    assert _client_imports(CORE) == []


def test_the_import_walk_finds_function_level_and_dynamic_imports(tmp_path):
    pkg = tmp_path / "dijit_gym"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "a.py").write_text("def f():\n    from agents import train\n")
    (pkg / "b.py").write_text("import importlib\nimportlib.import_module('hw_bridge.cli')\n")
    (pkg / "c.py").write_text("import os\nfrom . import sub\nNAMES = ('baselines.x:f', 'agents are')\n")
    assert _client_imports(pkg) == [
        "dijit_gym/b.py:2 imports hw_bridge.cli",
        "dijit_gym/c.py:3 imports baselines.x:f",
        "dijit_gym/sub/a.py:2 imports agents",
    ]
