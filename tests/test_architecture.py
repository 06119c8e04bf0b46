"""The package's layout (docs/design.md): wings import downward only, no circle, no private name
crosses a module boundary, no module grows into two concepts."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "gaitbounce"

FOUNDATION = {"errors", "files", "jit", "limits", "settings", "_version"}
WINGS = ("model", "collision", "sensing", "evolution", "viewer", "physics")
# What each part may import (besides itself). `plots` and `reference` are top-level helpers:
# figures (matplotlib only, model types for annotations) and the naive reference evaluator.
ALLOWED = {
    "foundation": {"foundation"},
    "model": {"foundation"},
    "collision": {"foundation", "model"},
    "sensing": {"foundation", "model", "plots"},
    "evolution": {"foundation", "model", "collision", "sensing", "physics", "plots"},
    "viewer": {"foundation", "model", "collision"},
    "physics": {"foundation", "model", "plots"},
    "plots": {"foundation"},
    "reference": {"foundation", "model", "collision"},
}
APPLICATIONS = {"cli", "commands", "__init__", "__main__"}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py")}


def part_of(name: str) -> str:
    """The part of the house a module belongs to (`gaitbounce.model.robot` -> "model")."""
    parts = name.split(".")
    if len(parts) == 1:
        return "__init__"
    top = parts[1]
    if top in FOUNDATION:
        return "foundation"
    return top


def runtime_imports(path: Path, name: str) -> set[str]:
    """Package modules `path` imports at run time (function-level imports included; imports
    under `if TYPE_CHECKING:` are annotations only and left out)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            node.body = []
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    known = modules()
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                stem = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*stem, base] if base else stem)
            for alias in node.names:
                target = f"{base}.{alias.name}"
                found.add(target if target in known else base)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {m for m in found if m in known and m != name and m != "gaitbounce"}


def import_graph() -> dict[str, set[str]]:
    return {name: runtime_imports(path, name) for name, path in modules().items()}


def test_the_import_walk_sees_the_known_edges():
    graph = import_graph()
    assert "gaitbounce.model.kernel" in graph["gaitbounce.model.robot"]
    assert "gaitbounce.collision.exact" in graph["gaitbounce.collision.agents"]
    assert "gaitbounce.model.evaluator" in graph["gaitbounce.evolution.runner"]
    assert "gaitbounce.model.robot" in graph["gaitbounce.model.soils"]  # a function-level import


def test_no_import_circle():
    graph = import_graph()
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    circles = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                circles.append(" -> ".join([*path[path.index(nxt) :], nxt]))
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert circles == []


def test_wings_import_only_downward():
    upward = []
    for name, targets in import_graph().items():
        part = part_of(name)
        if part in APPLICATIONS:
            continue
        allowed = ALLOWED[part] | {part}
        upward += [f"{name} -> {t}" for t in targets if part_of(t) not in allowed]
    assert upward == []


def test_the_kernel_is_a_leaf():
    assert import_graph()["gaitbounce.model.kernel"] == {"gaitbounce.jit"}  # its decorator only


def _private_imports(path: Path) -> list[str]:
    """`from gaitbounce.x import _name` and `mod._name` on a package module imported as `mod`."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    aliases: set[str] = set()
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("gaitbounce"):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    found.append(f"{path.name}:{node.lineno} imports {alias.name}")
                aliases.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("gaitbounce"):
                    aliases.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
        ):
            found.append(f"{path.name}:{node.lineno} uses {node.value.id}.{node.attr}")
    return found


@pytest.mark.parametrize("folder", ["src", "tests", "scripts"])
def test_no_private_name_crosses_a_module_boundary(folder):
    found = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        found += _private_imports(path)
    assert found == []


def test_no_module_over_about_700_lines():
    # sweep.py is one concept (a sweep: spec, runs, resume, summary) and may stay whole.
    long = {
        name: n
        for name, path in modules().items()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > 720
        and name != "gaitbounce.evolution.sweep"
    }
    assert long == {}


def test_every_wing_is_a_package_with_a_docstring():
    for wing in WINGS:
        init = PACKAGE / wing / "__init__.py"
        assert ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))), wing


def test_every_public_name_of_the_package_resolves():
    import gaitbounce as gb

    names = {
        "Evaluator",
        "Robot",
        "Gait",
        "GeneticAlgorithm",
        "RunConfig",
        "run_evolution",
        "reproduce",
        "classify_gait",
        "export_html",
        "gait_motion",
        "collides_exact",
        "make_culler",
    }
    assert names <= set(gb.__all__)
    for name in gb.__all__:
        assert getattr(gb, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute"):
        gb.not_a_name  # noqa: B018
