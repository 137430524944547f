"""The package's layering holds: the pure layers load no engine, no CLI and no plotting
library, the search knows nothing of the robot, only the CLI imports Typer, and no two
modules import each other (in a loop) at import time.

The import checks run in fresh interpreters, so what the test process itself imported does
not hide a dependency."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import comanwalk

PACKAGE = Path(comanwalk.__file__).resolve().parent
HEAVY = ("pybullet", "typer", "matplotlib")


def _modules(package: str) -> list[str]:
    """``package`` and every module under it (dotted names); ``comanwalk`` itself alone."""
    if package == "comanwalk":
        return [package]
    root = PACKAGE.joinpath(*package.split(".")[1:])
    if root.with_suffix(".py").is_file():
        return [package]
    return [package] + sorted(
        f"{package}." + ".".join(p.relative_to(root).with_suffix("").parts)
        for p in root.rglob("*.py")
        if p.name != "__init__.py"
    )


def _loaded_after_import(modules: list[str]) -> list[str]:
    """The names in ``sys.modules`` of a fresh interpreter after importing ``modules``."""
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print(json.dumps(sorted(sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    return json.loads(out.stdout)


@pytest.mark.parametrize(
    "package",
    ["comanwalk", "comanwalk.config", "comanwalk.experiments", "comanwalk.gait",
     "comanwalk.search", "comanwalk.outcome", "comanwalk.analysis", "comanwalk.robot",
     "comanwalk.physics", "comanwalk.sim.config", "comanwalk.sim.schedule",
     "comanwalk.sim.measures"],
)  # fmt: skip
def test_pure_layers_load_no_engine_cli_or_plotting(package):
    loaded = _loaded_after_import(_modules(package))
    assert [m for m in HEAVY if m in loaded] == []


def test_a_farm_worker_loads_no_table_plotting_or_cli_library():
    """A worker imports what a trial needs: the trial runner, the engine and the kernels,
    not pandas, pyarrow, matplotlib or typer (their import is a third of a worker's start)."""
    loaded = _loaded_after_import(["comanwalk.runs.farm", "comanwalk.runs.trial"])
    assert "comanwalk.sim.world" in loaded
    assert [m for m in ("pandas", "pyarrow", "matplotlib", "typer") if m in loaded] == []


def test_the_search_knows_nothing_of_the_robot():
    loaded = _loaded_after_import(_modules("comanwalk.search"))
    robotic = ("comanwalk.robot", "comanwalk.physics", "comanwalk.gait", "comanwalk.sim",
               "comanwalk.config", "comanwalk.runs")  # fmt: skip
    assert [m for m in loaded if m.startswith(robotic)] == []


def _is_module(name: str) -> bool:
    parts = name.split(".")
    if parts[0] != "comanwalk":
        return False
    path = PACKAGE.joinpath(*parts[1:])
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(imported module, at module level?) of every import statement of a source file; for
    ``from package import name`` the module ``package.name`` when it is one, else
    ``package``."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        at_top = id(node) in top
        if isinstance(node, ast.Import):
            out += [(a.name, at_top) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = [f"{node.module}.{a.name}" for a in node.names]
            mods = [m for m in subs if _is_module(m)]
            out += [(m, at_top) for m in mods]
            if len(mods) < len(subs):
                out.append((node.module, at_top))
    return out


def _source_files():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        yield name, path


def test_only_the_cli_imports_typer_and_no_library_module_uses_pyplot():
    offenders = []
    for name, path in _source_files():
        for mod, _ in _imports(path):
            if mod.split(".")[0] == "typer" and not name.startswith("comanwalk.cli"):
                offenders.append(f"{name} imports typer")
            if mod == "matplotlib.pyplot":
                offenders.append(f"{name} imports matplotlib.pyplot")
    assert offenders == []


def test_no_module_level_import_cycle():
    """The graph of module-level imports between comanwalk's modules has no cycle."""
    modules = dict(_source_files())
    graph = {
        name: {m for m, top in _imports(path) if top and m in modules and m != name}
        for name, path in modules.items()
    }
    state: dict[str, int] = {}

    def visit(node, trail):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return trail + [node, nxt]
            if nxt not in state:
                found = visit(nxt, trail + [node])
                if found:
                    return found
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node, [])
            assert cycle is None, " -> ".join(cycle)
