"""The package's layers import only downward: controllers <- fmus <- masters <- cli.

Within masters: sweep -> results -> cosim -> structure -> errors (monolithic/ is a leaf of the
method, importing only controllers and fmus). Checked by parsing every module's imports (top
level and inside functions), so a lazy import cannot hide an upward dependency.

Two more rules on the same parse (issue 24): no import cycle between modules (lazy imports
included: a cycle hidden inside a function is still a cycle), and no private name (one leading
underscore) of one module used from another, whether imported (``from .slave import _x``) or
read off an object (``execution._x``, ``ex._x``). Outside `escmrac.cli` (whose per-command imports
keep start-up fast) an import inside a function says why on its line: an optional dependency, or
start-up time.
"""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: folder -> dotted package it is installed as (pyproject's package-dir)
FOLDERS = {
    "controllers": "escmrac.controllers",
    "fmus": "escmrac.fmus",
    "masters": "escmrac.masters",
    "escmrac": "escmrac",
}
#: layer rank; a module may import only modules of a rank <= its own
RANKS = [
    ("escmrac.controllers", 0),
    ("escmrac.fmus", 1),
    ("escmrac.masters.errors", 2),
    ("escmrac.masters.monolithic", 2),
    ("escmrac.masters.structure", 3),
    ("escmrac.masters.cosim", 4),
    ("escmrac.masters.results", 5),
    ("escmrac.masters.sweep", 6),
    ("escmrac.masters.studies", 6),  # studies run sweeps and read systems
    ("escmrac.masters", 6),  # the package's lazy re-exports
    ("escmrac.cli", 7),
    ("escmrac.__main__", 7),
    ("escmrac", 0),  # the root package: __version__ only
]


def rank(module: str) -> int:
    for prefix, r in RANKS:
        if module == prefix or module.startswith(prefix + "."):
            return r
    raise AssertionError(f"{module}: not in any layer")


def modules():
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("").parts
            name = ".".join((package, *rel))
            is_package = name.endswith(".__init__")
            yield path, name.removesuffix(".__init__"), is_package


def imported(path: Path, name: str, is_package: bool):
    """Absolute names of the escmrac modules a file imports."""
    here = name.split(".") if is_package else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "escmrac" or target.startswith("escmrac."):
                for alias in node.names:  # `from pkg import module` names a module, too
                    yield node.lineno, f"{target}.{alias.name}" if alias.name[0].islower() else target
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("escmrac."):
                    yield node.lineno, alias.name


ALL = list(modules())
NAMES = {name for _, name, _ in ALL}


def module_of(target: str, names=NAMES) -> str:
    """The module an imported name lives in: `pkg.mod.func` -> `pkg.mod` (longest known prefix)."""
    while target and target not in names:
        target = target.rpartition(".")[0]
    return target


def import_graph(files) -> dict[str, dict[str, list[str]]]:
    """{module: {module it imports: ["path:line", ...]}} over (path, name, is_package) triples."""
    files = list(files)
    names = {name for _, name, _ in files}
    graph: dict[str, dict[str, list[str]]] = {name: {} for name in names}
    for path, name, is_package in files:
        for line, target in imported(path, name, is_package):
            other = module_of(target, names)
            if other and other != name:
                where = graph[name].setdefault(other, [])
                if f"{path.name}:{line}" not in where:
                    where.append(f"{path.name}:{line}")
    return graph


def cycles(graph: dict[str, dict]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_names_defined(tree: ast.AST) -> set[str]:
    """Private names a module defines: functions, classes, assigned names and attributes, arguments."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.arg):
            out.add(node.arg)
        elif isinstance(node, ast.alias) and node.asname:
            out.add(node.asname)
    return {n for n in out if private(n)}


def private_uses(files) -> list[tuple[str, str, str]]:
    """(module, private name, "path:line") for every use of another module's private name:
    ``from <escmrac module> import _x``, or ``obj._x`` (obj not self/cls) where this module does
    not define ``_x`` but another module of the package does (so a third-party library's private
    names, e.g. ``sys._getframe``, are not counted: they are not the project's to change)."""
    parsed = [(path, name, ast.parse(path.read_text(), str(path))) for path, name, _ in files]
    defined = {name: private_names_defined(tree) for _, name, tree in parsed}
    anywhere = set().union(*defined.values())
    out = []
    for path, name, tree in parsed:
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("escmrac")):
                out += [(name, a.name, f"{path.name}:{node.lineno}") for a in node.names if private(a.name)]
            elif isinstance(node, ast.Attribute) and private(node.attr):
                if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                    continue
                if node.attr not in defined[name] and node.attr in anywhere:
                    out.append((name, node.attr, f"{path.name}:{node.lineno}"))
    return sorted(set(out))


#: Private names used across modules on purpose (none: the kernel drives `Execution` through its
#: public interface, `stepping.InnerLoop`).
KNOWN_PRIVATE_USES: set[tuple[str, str]] = set()


@pytest.mark.parametrize("path,name,is_package", ALL, ids=[m[1] for m in ALL])
def test_imports_go_only_downward(path, name, is_package):
    mine = rank(name)
    upward = [
        f"{path.relative_to(ROOT)}:{line}: {target}"
        for line, target in imported(path, name, is_package)
        if target != "escmrac.__version__" and rank(target) > mine
    ]
    assert not upward, f"{name} (layer {mine}) imports upward: {upward}"


def test_the_checker_sees_an_upward_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from ..masters.cosim import execution\n")
    assert [t for _, t in imported(bad, "escmrac.fmus.bad", False)] == ["escmrac.masters.cosim.execution"]
    assert rank("escmrac.masters.cosim.execution") > rank("escmrac.fmus.bad")


def test_every_package_folder_is_installed():
    """pyproject's explicit package list names every folder with an __init__.py (a wheel would
    silently leave out a missing one; the editable install used by the tests would not notice)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {name for _, name, is_package in ALL if is_package}
    assert found <= listed, (
        f"missing from pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"
    )


def test_no_import_cycles():
    """Lazy imports count: an import inside a function that closes a cycle only hides it."""
    graph = import_graph(ALL)
    found = [
        " <-> ".join(c)
        + ": "
        + "; ".join(f"{a} -> {b} ({', '.join(graph[a][b])})" for a in c for b in c if b in graph[a])
        for c in cycles(graph)
    ]
    assert not found, "import cycles (move the shared name into the lower module):\n" + "\n".join(found)


def test_the_checker_sees_a_cycle(tmp_path):
    (tmp_path / "a.py").write_text("from .b import f\n")
    (tmp_path / "b.py").write_text("def f():\n    from .c import g\n")
    (tmp_path / "c.py").write_text("def g():\n    from . import a\n")
    (tmp_path / "d.py").write_text("from .a import f\n")
    files = [(tmp_path / f"{m}.py", f"escmrac.fmus.{m}", False) for m in "abcd"]
    assert cycles(import_graph(files)) == [["escmrac.fmus.a", "escmrac.fmus.b", "escmrac.fmus.c"]]
    assert cycles(import_graph(files[1:])) == []


def test_no_private_name_is_used_across_modules():
    uses = [u for u in private_uses(ALL) if u[:2] not in KNOWN_PRIVATE_USES]
    assert not uses, (
        "private names used from another module (make them public or stop using them):\n"
        + "\n".join(f"{where}: {module} uses {name}" for module, name, where in uses)
    )
    still = {u[:2] for u in private_uses(ALL)}
    assert KNOWN_PRIVATE_USES <= still, (
        f"no longer used, drop from KNOWN_PRIVATE_USES: {KNOWN_PRIVATE_USES - still}"
    )


def test_the_checker_sees_a_private_name(tmp_path):
    (tmp_path / "a.py").write_text("_LIMIT = 1\n\n\nclass A:\n    def _go(self):\n        return self._go\n")
    (tmp_path / "b.py").write_text(
        "import sys\nfrom .a import _LIMIT, A\n\n\ndef f(x: A):\n    return x._go(), sys._getframe()\n"
    )
    files = [(tmp_path / f"{m}.py", f"escmrac.fmus.{m}", False) for m in "ab"]
    assert private_uses(files) == [
        ("escmrac.fmus.b", "_LIMIT", "b.py:2"),
        ("escmrac.fmus.b", "_go", "b.py:6"),
    ]
    assert private_uses(files[:1]) == []


#: Packages and modules whose imports inside functions do not say why yet (none left). An entry is
#: removed when its imports are moved up or commented.
LAZY_IMPORTS_PENDING: tuple[str, ...] = ()


def lazy_imports_without_reason(files) -> list[str]:
    """ "path:line: import" of every import inside a function with no comment on any of its lines."""
    found = []
    for path, name, _ in files:
        if name == "escmrac.cli" or name.startswith("escmrac.cli."):
            continue
        source = path.read_text()
        commented = {
            tok.start[0]
            for tok in tokenize.generate_tokens(io.StringIO(source).readline)
            if tok.type == tokenize.COMMENT
        }
        for fn in ast.walk(ast.parse(source, str(path))):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)) and not commented & set(
                        range(node.lineno, node.end_lineno + 1)
                    ):
                        found.append(
                            f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name}:"
                            f"{node.lineno}: {ast.unparse(node)}"
                        )
    return sorted(set(found))


def test_imports_inside_functions_say_why():
    files = [f for f in ALL if not any(f[1] == p or f[1].startswith(p + ".") for p in LAZY_IMPORTS_PENDING)]
    found = lazy_imports_without_reason(files)
    assert not found, (
        "imports inside functions without a reason on the line (move them to the top, or say: optional "
        "dependency / start-up time):\n" + "\n".join(found)
    )


def test_the_lazy_import_check_sees_one(tmp_path):
    (tmp_path / "a.py").write_text(
        "import os\n\n\ndef f():\n    import json\n    import lxml  # optional dependency\n"
        "    from fmpy import (  # start-up time\n        read_model_description,\n    )\n"
    )
    (tmp_path / "b.py").write_text("def g():\n    import json\n")
    files = [(tmp_path / "a.py", "escmrac.fmus.a", False), (tmp_path / "b.py", "escmrac.cli.b", False)]
    assert lazy_imports_without_reason(files) == ["a.py:5: import json"]


def test_the_top_of_masters_holds_only_its_package_and_the_errors():
    """Every other module of `masters/` lives in a room that says what it holds (issue 24)."""
    top = sorted(p.name for p in (ROOT / "masters").glob("*.py"))
    assert top == ["__init__.py", "errors.py"]
