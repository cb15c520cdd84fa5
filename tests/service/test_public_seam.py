"""The service reaches the planner only through its public names (``planner_core.__all__``)."""

from __future__ import annotations

import ast
from pathlib import Path

import planner_core
import planner_core.bench

SERVICE = Path(__file__).resolve().parents[2] / "service"
PUBLIC = {"planner_core": set(planner_core.__all__), "planner_core.bench": set(planner_core.bench.__all__)}


def planner_imports() -> list[tuple[str, str, list[str]]]:
    """(file:line, module, names) of every import of a planner_core module in service/."""
    found = []
    for path in sorted(SERVICE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            where = f"{path.relative_to(SERVICE.parent)}:{getattr(node, 'lineno', 0)}"
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "planner_core":
                found.append((where, node.module or "", [alias.name for alias in node.names]))
            elif isinstance(node, ast.Import):
                found += [(where, alias.name, []) for alias in node.names if alias.name.split(".")[0] == "planner_core"]
    return found


def test_the_service_imports_only_public_names_of_the_planner():
    offending = [
        f"{where}: {module} {names}"
        for where, module, names in planner_imports()
        if module not in PUBLIC or not names or not set(names) <= PUBLIC[module]
    ]
    assert offending == []


def test_the_service_does_use_the_planner():
    """The scan sees the imports it polices (a scan that found none would pass anything)."""
    modules = {module for _, module, _ in planner_imports()}
    assert modules == {"planner_core", "planner_core.bench"}


def test_every_public_name_exists():
    for module, names in ((planner_core, planner_core.__all__), (planner_core.bench, planner_core.bench.__all__)):
        assert [name for name in names if not hasattr(module, name)] == []
