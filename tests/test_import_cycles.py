"""No import circle in the package or in one folder (imports inside functions count too).

And no import of a perch_gym module that does not exist.

Every ``import`` and ``from ... import`` statement of a module is an edge to
the module it names (``from pkg import name`` names ``pkg.name`` where that
is a module, else ``pkg``); imports under ``if TYPE_CHECKING:`` never run and
are left out. The installed names come from pyproject's ``package-dir``
(``baselines/`` is ``perch_gym.baselines``), so the check reads the source
tree and imports nothing.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: tomli, where installed
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[1]


def source_roots() -> dict[str, Path]:
    """Installed dotted name -> source folder: ``perch_gym`` plus pyproject's package-dir table."""
    table = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    roots = {"perch_gym": ROOT / "perch_gym"}
    roots.update({name: ROOT / folder for name, folder in table.items()})
    return roots


def project_modules() -> dict[str, Path]:
    """Dotted module name -> file, for every .py file of the installed packages."""
    modules = {}
    for dotted, folder in source_roots().items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join([dotted, *parts])] = path
    return modules


def _type_checking_nodes(tree: ast.AST) -> set[ast.AST]:
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped.update(n for child in node.body for n in ast.walk(child))
    return skipped


def import_targets(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The dotted names that module ``name`` (file ``path``) imports, anywhere in its body."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skipped = _type_checking_nodes(tree)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if node in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return found


def imported_modules(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules that module ``name`` imports."""
    return {t for t in import_targets(name, path, modules) if t in modules and t != name}


def import_graph() -> dict[str, set[str]]:
    modules = project_modules()
    return {name: imported_modules(name, path, modules) for name, path in modules.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, targets = work[-1]
            for target in targets:
                if target not in index:
                    index[target] = low[target] = len(index)
                    stack.append(target)
                    on_stack.add(target)
                    work.append((target, iter(sorted(graph[target]))))
                    break
                if target in on_stack:
                    low[node] = min(low[node], index[target])
            else:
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


def folder_of(name: str, modules: dict[str, Path]) -> Path:
    return modules[name].parent


def test_the_cycle_finder_finds_a_planted_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]


def test_the_graph_sees_function_level_and_relative_imports(tmp_path):
    modules = {"pkg": tmp_path / "__init__.py", "pkg.x": tmp_path / "x.py", "pkg.y": tmp_path / "y.py"}
    modules["pkg.x"].write_text("def f():\n    from . import y\n    from pkg.y import g\n")
    assert imported_modules("pkg.x", modules["pkg.x"], modules) == {"pkg.y"}


def test_every_perch_gym_import_names_a_module_that_exists():
    # A module moved or renamed on one branch and imported by its old path on
    # another merges without a conflict; this names the stale import.
    modules = project_modules()
    stale = {
        f"{name}: {target}"
        for name, path in modules.items()
        for target in import_targets(name, path, modules)
        if target.split(".")[0] == "perch_gym" and target not in modules
    }
    assert sorted(stale) == []


@pytest.mark.parametrize("folder", sorted({p.parent for p in project_modules().values()}), ids=str)
def test_no_import_circle_inside_a_folder(folder):
    modules = project_modules()
    graph = {
        name: {t for t in targets if folder_of(t, modules) == folder}
        for name, targets in import_graph().items()
        if folder_of(name, modules) == folder
    }
    assert cycles(graph) == []


def test_no_import_circle_anywhere_in_the_package():
    # Across folders too: perch_gym/ -> perch_gym/train/ -> perch_gym/ is a circle the
    # per-folder test cannot see.
    assert cycles(import_graph()) == []


def test_the_core_library_imports_neither_training_nor_the_baselines_except_the_cli():
    # perch_gym/ is what every other part builds on; only the command line dispatches to them.
    modules = project_modules()
    core = ROOT / "perch_gym"
    upward = {
        f"{name} -> {target}"
        for name, targets in import_graph().items()
        if modules[name].is_relative_to(core) and name != "perch_gym.cli"
        for target in targets
        if target.startswith(("perch_gym.train", "perch_gym.baselines"))
    }
    assert sorted(upward) == []
