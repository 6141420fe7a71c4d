"""The package layout: small modules, imports that only go down, facts stated once.

The floors are those of ``docs/architecture.md``. Every ``import`` statement
counts, including the ones inside functions and the type-only ones under
``if TYPE_CHECKING:`` (a module that names another's type depends on it as
much as one that calls it), except the one-line façades ``plot`` /
``_repr_html_`` / ``save_figure`` through which a result draws itself with
:mod:`vpbo.viz`.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "vpbo"

FLOORS: dict[str, int] = {
    "errors": 0, "_config": 0, "_format": 0, "_outputs": 0, "_build_lock": 0,
    "geometry": 1, "track": 1, "vehicle": 1,
    "raceline": 2,
    "sim": 3, "control": 3, "baselines": 3, "planner": 3,
    "race": 4, "objective": 4,
    "bo": 5, "tuning": 5, "ident": 5,
    "export": 6, "viz": 6,
    "cli": 7, "experiments": 7, "integrations": 7, "__init__": 7,
}
"""Floor of each room (top-level module or package of ``vpbo``); imports go to the same floor or below."""

FACADES = ("plot", "_repr_html_", "save_figure")
"""Methods allowed to import :mod:`vpbo.viz` lazily from a lower floor (a result draws itself)."""

MAX_LINES = 600


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _room(module: str) -> str:
    parts = module.split(".")
    return "__init__" if len(parts) == 1 else parts[1]


def _imports(path: Path, module: str, modules: dict[str, Path]) -> list[tuple[str, str | None]]:
    """(imported vpbo module, enclosing function name or None) for every import in ``path``."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found: list[tuple[str, str | None]] = []

    def visit(node: ast.AST, func: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) else func
            if isinstance(child, ast.Import):
                found.extend((a.name, func) for a in child.names if a.name.startswith("vpbo"))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                if not target.startswith("vpbo"):
                    continue
                for alias in child.names:
                    sub = f"{target}.{alias.name}"
                    found.append((sub if sub in modules else target, func))
            visit(child, name)

    visit(tree, None)
    return found


def _graph(skip_facades: bool) -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        for target, func in _imports(path, module, modules):
            if skip_facades and func in FACADES and _room(target) == "viz":
                continue
            while target not in modules and "." in target:
                target = target.rsplit(".", 1)[0]
            if target != module:
                graph[module].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            strong(v)
    return out


def test_every_module_is_small() -> None:
    big = {str(p.relative_to(SRC)): n for p in SRC.rglob("*.py") if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not big, f"modules over {MAX_LINES} lines: {big}"


def test_every_room_has_a_floor() -> None:
    rooms = {_room(m) for m in _modules()}
    assert rooms <= set(FLOORS), f"rooms without a floor in docs/architecture.md: {sorted(rooms - set(FLOORS))}"


def test_no_import_cycle() -> None:
    assert _cycles(_graph(skip_facades=True)) == []


def test_type_only_imports_are_counted(tmp_path: Path) -> None:
    path = tmp_path / "m.py"
    path.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from vpbo.tuning.result import X\n")
    assert _imports(path, "vpbo.m", {"vpbo.tuning.result": path}) == [("vpbo.tuning.result", None)]


def test_the_cycle_detector_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_imports_only_go_down() -> None:
    up = []
    for module, targets in _graph(skip_facades=True).items():
        src = _room(module)
        for target in targets:
            dst = _room(target)
            if FLOORS[dst] > FLOORS[src]:
                up.append(f"{module} -> {target}")
    assert not up, "imports that reach up a floor:\n" + "\n".join(sorted(up))


def test_the_optimizer_knows_nothing_of_racing() -> None:
    reach = sorted(
        f"{m} -> {t}" for m, ts in _graph(skip_facades=True).items() if _room(m) == "bo"
        for t in ts if FLOORS[_room(t)] > 0 and _room(t) != "bo"
    )
    assert not reach, reach


def _string_tuples(path: Path) -> list[set[str]]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Tuple | ast.List) and node.elts and all(
            isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts
        ):
            out.append({e.value for e in node.elts})
    return out


def _number_tuples(path: Path) -> list[tuple[float, ...]]:
    tree = ast.parse(path.read_text())
    return [
        tuple(float(e.value) for e in node.elts)
        for node in ast.walk(tree)
        if isinstance(node, ast.Tuple) and len(node.elts) == 9
        and all(isinstance(e, ast.Constant) and isinstance(e.value, int | float) for e in node.elts)
    ]


@pytest.mark.parametrize(
    ("members", "home"),
    [
        ({"vpmpcc", "mpcc"}, "control.py"),
        ({"ofr", "baseline", "ablation1"}, "objective.py"),
        ({"N_p", "q_v", "gamma", "xi"}, "planner/theta.py"),
    ],
    ids=["planner names", "objective kinds", "theta names"],
)
def test_each_list_of_names_is_defined_once(members: set[str], home: str) -> None:
    where = sorted(
        str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if any(members <= t for t in _string_tuples(p))
    )
    assert where == [home]


def test_the_paper_theta_bounds_are_defined_once() -> None:
    lower = (0.1, 1.0, 1.0, 1.0, 1.0, 0.1, 1.0, 1.0, 0.01)
    upper = (1.0, 50.0, 10.0, 10.0, 10.0, 20.0, 50.0, 20.0, 0.4)
    for bounds in (lower, upper):
        where = sorted(str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if bounds in _number_tuples(p))
        assert where == ["planner/theta.py"]
