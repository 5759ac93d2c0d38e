"""Architecture rules that keep the tree layered: no import cycles, heavy imports where needed.

The import graph is read from the source (every ``import`` statement, also those inside
functions, except those under ``if TYPE_CHECKING:``), so a cycle hidden in a function-local
import is found too.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("plant", "controllers", "experiments")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, module: str, known: set[str]) -> set[str]:
    """Project modules imported by ``module`` (resolved to existing module names)."""
    is_package = path.name == "__init__.py"
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()

    def resolve(name: str) -> None:
        # "a.b.c" may name a module or an attribute of module "a.b": take the longest module
        while name and name not in known:
            name = name.rpartition(".")[0]
        if name:
            found.add(name)

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for other in child.orelse:
                    visit(other)
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    resolve(alias.name)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    prefix = ".".join(base)
                    target = f"{prefix}.{child.module}" if child.module else prefix
                else:
                    target = child.module or ""
                for alias in child.names:
                    resolve(f"{target}.{alias.name}")
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    found.discard(module)
    return found


def _graph() -> dict[str, set[str]]:
    files = {
        _module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))
    }
    known = set(files)
    return {name: _imports(path, name, known) for name, path in files.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strongconnect(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    return out


def test_the_graph_sees_known_edges() -> None:
    """Guard against a reader that finds nothing (a test that could not fail)."""
    graph = _graph()
    assert "plant.modes" in graph["plant.model"]
    assert "plant" in graph["controllers.closed_loop"]
    assert "plant.scene" in graph["plant.curvature"] or "plant.scene" in graph["plant.model"]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle_between_project_modules() -> None:
    # a package's __init__ re-exports its submodules, so a submodule importing its own
    # package's __init__ closes a cycle and is reported like any other
    cycles = _cycles(_graph())
    assert cycles == [], f"import cycles: {cycles}"


def test_plant_never_imports_controllers_or_experiments() -> None:
    graph = _graph()
    bad = {
        m: sorted(d for d in deps if d.split(".")[0] in ("controllers", "experiments"))
        for m, deps in graph.items()
        if m.split(".")[0] == "plant"
    }
    assert {m: d for m, d in bad.items() if d} == {}


@pytest.mark.parametrize(
    ("statement", "absent"),
    [
        ("import plant", ("casadi", "matplotlib", "control", "skfem", "dask", "distributed")),
        ("import controllers", ("casadi", "matplotlib", "skfem", "dask", "distributed")),
    ],
)
def test_packages_import_light(statement: str, absent: tuple[str, ...]) -> None:
    code = f"{statement}; import sys; print([m for m in {absent!r} if m in sys.modules])"
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert proc.stdout.strip() == "[]", proc.stdout


def _functions(tree: ast.AST) -> list[ast.FunctionDef | ast.AsyncFunctionDef]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]


MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 100  # docstring included


@pytest.mark.parametrize("package", ["plant", "controllers"])
def test_modules_and_functions_stay_short(package: str) -> None:
    long_modules, long_functions = [], []
    for path in sorted((ROOT / package).rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        if text.count("\n") > MAX_MODULE_LINES:
            long_modules.append((path.name, text.count("\n")))
        for fn in _functions(ast.parse(text)):
            assert fn.end_lineno is not None
            length = fn.end_lineno - fn.lineno + 1
            if length > MAX_FUNCTION_LINES:
                long_functions.append((f"{path.name}:{fn.name}", length))
    assert long_modules == [], f"modules over {MAX_MODULE_LINES} lines: {long_modules}"
    assert long_functions == [], f"functions over {MAX_FUNCTION_LINES} lines: {long_functions}"


def test_output_rows_are_sliced_only_by_the_layout() -> None:
    """Index arithmetic on a plant's output rows belongs to plant/layout.py alone."""
    pattern = re.compile(r"1\s*\+\s*[\w.]*n_profile")
    offenders = [
        f"{path.relative_to(ROOT)}:{i}"
        for pkg in (*PACKAGES, "tests")
        for path in sorted((ROOT / pkg).rglob("*.py"))
        if path.name != "layout.py"
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if pattern.search(line)
    ]
    assert offenders == []


def test_no_outside_design_document_is_cited() -> None:
    """Code, scenes, docs and README cite the project's own docs pages only."""
    word = "SP" + "EC"  # spelled apart so that this file does not match itself
    suffixes = {".py", ".md", ".toml", ".txt", ".cfg", ".rst"}
    tracked = subprocess.run(
        ["git", "ls-files"], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout.split()
    offenders = [
        name
        for name in tracked
        if Path(name).suffix in suffixes or name in ("Makefile", ".ci/run")
        if re.search(rf"\b{word}\b", (ROOT / name).read_text(encoding="utf-8"))
    ]
    assert offenders == []
