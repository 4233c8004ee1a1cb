"""The package's layers: every import inside rover_drake points down (or stays in its own room), and no module
imports itself back through others. Read from the source with `ast`, so lazy imports inside functions count too."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rover_drake"

# Rooms by floor, bottom first: a room may import rooms on lower floors only. A new room must be placed here.
FLOORS = (
    ("interfaces", "paths", "threads", "precision", "layers", "stats", "fields"),  # shared vocabulary and helpers
    ("checkpoints",),  # checkpoint folders, their configs type-checked by fields
    ("tts", "station", "data"),  # pure math; the Drake station; the episode format
    ("tasks",),
    ("policies",),
    ("verifiers",),
    ("systems",),
    ("rollout", "gym"),
    ("eval", "bench"),
    ("cli",),
)
FLOOR = {room: i for i, rooms in enumerate(FLOORS) for room in rooms}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(source: str, package: str) -> set[str]:
    """The rover_drake modules a source imports, absolute, at any depth (`package`: the one it sits in)."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            found.update(f"{target}.{a.name}" for a in node.names)  # `from pkg import module`
    return {m for m in found if m == "rover_drake" or m.startswith("rover_drake.")}


def _graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        graph[name] = {m for m in _imports(path.read_text(), package) if m in files and m != name}
    return graph


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_room_has_a_floor():
    rooms = {_room(m) for m in _graph()} - {"__init__"}
    assert rooms - set(FLOOR) == set(), "place the new room in FLOORS"


def test_imports_point_down():
    upward = []
    for module, targets in _graph().items():
        src = _room(module)
        if src == "__init__":
            continue
        for target in targets:
            dst = _room(target)
            if dst != src and dst != "__init__" and FLOOR[dst] >= FLOOR[src]:
                upward.append(f"{module} -> {target}")
    assert upward == []


def test_no_import_cycles():
    graph = _graph()
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    cycles = []

    def visit(module, path):
        state[module] = 1
        for target in sorted(graph[module]):
            if target.startswith(module + "."):  # a package importing its own submodule is no cycle
                continue
            if state.get(target) == 1:
                cycles.append(" -> ".join(path[path.index(target):] + [target]))
            elif target not in state:
                visit(target, path + [target])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert cycles == []


@pytest.mark.parametrize("source, expected", [
    ("import rover_drake.eval.runner", {"rover_drake.eval.runner"}),
    ("from ..systems import loop", {"rover_drake.systems", "rover_drake.systems.loop"}),
    ("from . import rover", {"rover_drake.tts", "rover_drake.tts.rover"}),
    ("def f():\n    from rover_drake.cli import main", {"rover_drake.cli", "rover_drake.cli.main"}),
    ("import numpy as np", set()),
])
def test_the_reader_sees_every_import_form(source, expected):
    # A reader that missed a form would let an upward import through.
    assert _imports(source, "rover_drake.tts") == expected
