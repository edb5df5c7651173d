"""The package's layers import one way, and no module imports itself round a circle.

Library (``ship_gym`` but its arena and CLI) -> baselines -> agents -> arena -> CLI. Every import
statement counts, at module level or inside a function: a deferred import is still an arrow.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ship_gym", "baselines", "agents")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _target(name: str) -> str | None:
    """The module of ours that importing ``name`` runs (a name inside a module counts as the module)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports(module: str) -> set[str]:
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] or [base]
        for name in names:
            target = _target(name)
            if target and target != module:
                out.add(target)
    return out


GRAPH = {m: imports(m) for m in MODULES}


def layer(module: str) -> int:
    if module == "ship_gym.cli":
        return 4
    if module.startswith("ship_gym.arena"):
        return 3
    if module.startswith("agents"):
        return 2
    if module.startswith("baselines"):
        return 1
    return 0


def test_the_walk_sees_the_imports_it_should():
    assert "ship_gym.arena.evaluation" in GRAPH["ship_gym.arena.leaderboard"]
    assert "ship_gym.model" in GRAPH["baselines.kalman"]
    assert "ship_gym.task" in GRAPH["ship_gym.envs.base"]  # from a package: `from ship_gym.task import ...`
    assert "ship_gym.buoy.registration" in GRAPH["ship_gym.buoy.envs"]  # relative: `from .registration import ...`
    assert "ship_gym.buoy.geometry" in GRAPH["ship_gym.buoy"]  # deferred and relative: `from . import geometry`


@pytest.mark.parametrize("module", sorted(MODULES))
def test_layers_import_downward_only(module):
    up = sorted(t for t in GRAPH[module] if layer(t) > layer(module))
    assert not up, f"{module} (layer {layer(module)}) imports {up} from above"


def test_no_import_circle():
    # Depth-first search with colours: grey = on the current path, so a grey target closes a circle.
    colour, path, circles = {}, [], []

    def visit(m):
        colour[m] = "grey"
        path.append(m)
        for t in sorted(GRAPH[m]):
            if colour.get(t) == "grey":
                circles.append(path[path.index(t):] + [t])
            elif t not in colour:
                visit(t)
        path.pop()
        colour[m] = "black"

    for m in sorted(GRAPH):
        if m not in colour:
            visit(m)
    assert not circles, "import circles: " + "; ".join(" -> ".join(c) for c in circles)
