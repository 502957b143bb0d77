"""The layering of the repository, read from the source with ``ast``: imports only go downward.

``hydro_gym`` (installed) <- ``baselines`` <- ``agents`` <- ``report`` <- ``train.py`` <- ``sweep.py`` (which
runs train.py's training as a library); no module is excused. Inside
``hydro_gym`` the module graph has no cycle and ``params`` imports nothing of the package.
Every import counts, function-local ones included (a local import must not hide a cycle); only
``if TYPE_CHECKING:`` blocks are skipped, since they never run.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"hydro_gym": 0, "baselines": 1, "agents": 2, "report": 3, "train": 4, "sweep": 5}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(path: Path) -> set[str]:
    """Project modules imported anywhere in ``path`` (outside ``if TYPE_CHECKING:``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            # "from pkg import submodule" imports the submodule too
            out.update(f"{mod}.{a.name}" for a in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return {m for m in out if m.split(".")[0] in LAYERS}


def _project_files() -> list[Path]:
    files = [ROOT / "train.py", ROOT / "sweep.py"]
    for pkg in ("hydro_gym", "baselines", "agents", "report"):
        files += sorted((ROOT / pkg).rglob("*.py"))
    return files


def _graph() -> dict[str, set[str]]:
    files = _project_files()
    modules = {_module_name(f) for f in files}
    graph: dict[str, set[str]] = {}
    for f in files:
        deps = set()
        for m in _imports(f):
            # keep only names that are modules of the project (drop "from x import function")
            while m and m not in modules:
                m = m.rpartition(".")[0]
            if m and m != _module_name(f):
                deps.add(m)
        graph[_module_name(f)] = deps
    return graph


def _layer(module: str) -> int:
    return LAYERS[module.split(".")[0]]


def test_imports_only_go_downward():
    bad = [f"{m} imports {d}" for m, deps in _graph().items() for d in deps if _layer(d) > _layer(m)]
    assert not bad, "upward imports:\n" + "\n".join(sorted(bad))


def test_no_import_cycles():
    graph = _graph()
    # a package's __init__ re-exporting its submodules is not a cycle of the submodules: drop the
    # edge from a module up to its own parent packages (importing "a.b" runs "a" first anyway)
    for m, deps in graph.items():
        graph[m] = {d for d in deps if not m.startswith(d + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def dfs(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                dfs(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            dfs(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_params_is_a_leaf():
    assert _imports(ROOT / "hydro_gym" / "params.py") == set()


def test_baselines_import_hydro_gym_only():
    graph = _graph()
    bad = {
        m: d
        for m, d in graph.items()
        if m.startswith("baselines") and any(not x.startswith(("hydro_gym", "baselines")) for x in d)
    }
    assert not bad


@pytest.mark.parametrize(
    "source, expected",
    [
        ("from report import run\n", {"report", "report.run"}),
        ("def f():\n    import agents.policy\n", {"agents.policy"}),
        ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import report\n", set()),
    ],
)
def test_the_reader_sees_local_imports_and_skips_type_checking(tmp_path, source, expected):
    # the guard itself: a function-local import counts, a TYPE_CHECKING import does not
    f = ROOT / "hydro_gym" / "_probe_for_test.py"
    try:
        f.write_text(source)
        assert _imports(f) == expected
    finally:
        f.unlink()
