"""The code and the docs name only files and modules that exist: every ``x.py`` that a
docstring, comment, experiment file or document names is a file of the project, every
``comanwalk.a.b`` dotted name resolves to a module and a name defined in it, and nothing
cites the brief's ``DESIGN.md`` (the project's own is ``docs/design.md``).

A line that maps an old name to a new one (``old → new``, as the README's "Moved in this
layout") names old paths on purpose and is not checked; nor is a wildcard (``bench_*``)."""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "comanwalk"
TEXTS = sorted(
    [*PACKAGE.rglob("*.py"), *ROOT.glob("experiments/*.toml"), *ROOT.glob("docs/*.md")]
    + [ROOT / "README.md", ROOT / "Makefile"]
)
FILE_REF = re.compile(r"(?<![\w./-])((?:[\w-]+/)*[\w-]+\.py)\b")
DOTTED = re.compile(r"\bcomanwalk(?:\.\w+)+")


def _project_files() -> list[Path]:
    return [p for p in ROOT.rglob("*.py") if ".venv" not in p.parts and "build" not in p.parts]


def _file_exists(ref: str, names: dict[str, int]) -> bool:
    if "/" not in ref:  # a bare name: a file of that name somewhere in the project
        return names.get(ref, 0) >= 1
    return any((base / ref).is_file() for base in (ROOT, PACKAGE, ROOT / "tests"))


@cache
def _top_level_names(path: Path) -> frozenset[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.ImportFrom | ast.Import):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        if (  # the names a package exports lazily (comanwalk/__init__.py's _LAZY table)
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in node.targets)
            and isinstance(node.value, ast.Dict)
        ):
            names.update(k.value for k in node.value.keys if isinstance(k, ast.Constant))
    return frozenset(names)


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")[1:]
    here = PACKAGE
    for i, part in enumerate(parts):
        if (here / part).is_dir():
            here = here / part
            continue
        module = here / f"{part}.py"
        if module.is_file():
            rest = parts[i + 1 :]
            return not rest or rest[0] in _top_level_names(module)
        init = here / "__init__.py"
        return init.is_file() and part in _top_level_names(init)
    return True


def _refs(pattern: re.Pattern) -> list[tuple[str, str]]:
    found = []
    for path in TEXTS:
        rel = str(path.relative_to(ROOT))
        for line in path.read_text().splitlines():
            if " → " in line:
                continue
            for m in pattern.finditer(line):
                if line[m.end() : m.end() + 1] == "*":
                    continue
                found.append((rel, m.group(0).rstrip(".")))
    return found


def test_every_named_python_file_exists():
    names: dict[str, int] = {}
    for p in _project_files():
        names[p.name] = names.get(p.name, 0) + 1
    missing = sorted({(f, r) for f, r in _refs(FILE_REF) if not _file_exists(r, names)})
    assert missing == []


def test_every_dotted_comanwalk_name_resolves():
    missing = sorted({(f, r) for f, r in _refs(DOTTED) if not _resolves(r)})
    assert missing == []


def test_nothing_cites_the_briefs_design_notes():
    citing = [str(p.relative_to(ROOT)) for p in TEXTS if "DESIGN.md" in p.read_text()]
    assert citing == []
    assert (ROOT / "docs" / "design.md").is_file()


def test_the_checks_find_what_they_forbid():
    names = {"world.py": 1}
    assert not _file_exists("sim.py", names) and _file_exists("world.py", names)
    assert _file_exists("sim/world.py", names) and not _file_exists("sim/nothing.py", names)
    assert _resolves("comanwalk.sim.world.World") and _resolves("comanwalk.runs.loop")
    assert not _resolves("comanwalk.sim.world.NoSuchThing")
    assert not _resolves("comanwalk.nosuch.module")
    assert [m.group(1) for m in FILE_REF.finditer("see ``sim/world.py`` and reward.py.")] == [
        "sim/world.py",
        "reward.py",
    ]
