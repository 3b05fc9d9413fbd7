"""The layout keeps its promises: imports run one way, without cycles, and no module outgrows 500 lines.

The import graph is read from the source (``ast``), function-local imports included, so a cycle
held apart by an import inside a function still counts. ``from gpcbench.config import X`` is an
edge to the package face ``gpcbench.config`` (its ``__init__``), and the face's own imports are its
edges: a re-export cannot hide a dependency. A module importing its own package's face is left out
(the face imports the module, not the other way round at run time).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "gpcbench"
MAX_LINES = 500

#: Layer of each top-level part of the package; a module may import only its own layer or lower ones.
LAYERS = {
    "errors": 0, "_validate": 0, "_files": 0, "_text": 0,
    "robot": 1, "control": 1, "plant": 1, "drives": 1, "integrate": 1, "trajectory": 1, "preview": 1,
    "safety": 1, "simulate": 1, "metrics": 1, "policy": 1, "planning": 1,
    "config": 2, "log": 2, "storage": 2,
    "build": 3,
    "experiment": 4, "results": 4, "analysis": 4, "plan": 4, "sweep": 4, "report": 4, "tools": 4,
    "cli": 5,
    # config/validate.py checks a config against the numerics it would build (DESIGN.md: "validate
    # (cross-field, may build)") and load.py validates what it loads: both sit beside build, above the
    # models (config/models.py and its parts) that build takes as types.
    "config.validate": 3, "config.load": 3,
}
#: The numerics take arrays and plain parameters (DESIGN.md): none of these, not even locally.
NUMERIC_PARTS = ("robot", "control", "plant", "drives", "integrate", "trajectory", "preview", "safety",
                 "simulate", "metrics", "policy", "planning")
FORBIDDEN_IN_NUMERICS = ("gpcbench.config", "gpcbench.cli", "gpcbench.log", "gpcbench.build",
                         "gpcbench.experiment", "gpcbench.plan", "gpcbench.sweep", "gpcbench.report",
                         "mcap", "matplotlib", "typer", "pydantic", "yaml", "rich")


def _modules() -> dict[str, Path]:
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = path
    return mods


MODULES = _modules()
FACES = {name for name, path in MODULES.items() if path.name == "__init__.py"}


def _imports(name: str, path: Path) -> set[str]:
    """Every absolute module name imported anywhere in the file (relative imports resolved)."""
    package = name if name in FACES else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(parts + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in MODULES else base)
    return found


def _edges() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        targets = set()
        for target in _imports(name, path):
            # the closest module of ours that the import names (gpcbench.config.models.X -> ...models)
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if not target or target == name or name.startswith(target + "."):
                continue  # not ours, itself, or its own package face
            targets.add(target)
        graph[name] = targets
    return graph


GRAPH = _edges()


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def _part(name: str) -> str:
    """The key of LAYERS a module belongs to: ``config.validate`` or the top-level part (``control``)."""
    parts = name.split(".")
    if ".".join(parts[1:3]) in LAYERS:
        return ".".join(parts[1:3])
    return parts[1] if len(parts) > 1 else ""


def test_the_walker_sees_function_local_imports_and_cycles(tmp_path: Path) -> None:
    # The checker itself, on a made-up graph and on a made-up file: a test that cannot fail proves nothing.
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    source = tmp_path / "mod.py"
    source.write_text("def f():\n    from gpcbench.build import build_robot\n    from . import errors\n")
    assert _imports("gpcbench.mod", source) == {"gpcbench.build", "gpcbench.errors"}


def test_no_import_cycles() -> None:
    assert _cycles(GRAPH) == []


def test_every_module_has_a_layer() -> None:
    assert sorted({_part(m) for m in MODULES if m != "gpcbench"} - set(LAYERS)) == []


def _layer(name: str) -> int:
    """A module's layer; a package face is as high as the highest module it re-exports."""
    own = LAYERS[_part(name)]
    if name in FACES:
        return max([own, *(_layer(t) for t in GRAPH[name] if t.startswith(name + "."))])
    return own


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m != "gpcbench" and m not in FACES))
def test_imports_run_one_way(module: str) -> None:
    # cli -> experiment/plan/sweep/report -> build (and config loading) -> config models, log -> numerics
    # -> errors/_validate. Importing a package face counts as importing everything it re-exports.
    layer = _layer(module)
    upward = sorted(t for t in GRAPH[module] if t != "gpcbench" and _layer(t) > layer)
    assert upward == [], f"{module} (layer {layer}) imports from a higher layer"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _part(m) in NUMERIC_PARTS))
def test_numerics_import_no_config_io_or_plotting(module: str) -> None:
    bad = sorted(name for name in _imports(module, MODULES[module])
                 if any(name == f or name.startswith(f + ".") for f in FORBIDDEN_IN_NUMERICS))
    assert bad == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_over_500_lines(module: str) -> None:
    lines = len(MODULES[module].read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{MODULES[module].relative_to(PACKAGE.parent)} has {lines} lines"


def _code_map() -> str:
    readme = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    start = readme.index("## Code map")
    return readme[start:readme.index("\n## ", start + 1)]


def test_the_readme_code_map_names_every_module() -> None:
    # Every module file and package of the tree is named in the README's "Code map", and every
    # name the map gives as a file exists: the map cannot drift from the tree unnoticed.
    text = _code_map()
    missing = []
    for name, path in MODULES.items():
        if name == "gpcbench" or path.name == "__main__.py":
            continue
        short = path.name if path.name != "__init__.py" else path.parent.name + "/"
        if not re.search(rf"(?<![\w/]){re.escape(short)}", text):
            missing.append(str(path.relative_to(PACKAGE.parent)))
    assert missing == []
    named = set(re.findall(r"(?<![\w/])([a-z_]+\.py)\b", text))
    existing = {path.name for path in PACKAGE.rglob("*.py")}
    assert sorted(named - existing) == []
