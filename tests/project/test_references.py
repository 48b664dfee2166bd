"""What the shipped code names must exist (issue 24's small rot): no DESIGN.md (the project has none:
its documents are README.md and docs/), no path or ``escmrac.`` name of a module that was moved or
removed (a user reads them in messages and docstrings), and every third-party package it imports
declared in pyproject.toml."""

from __future__ import annotations

import ast
import importlib
import re
import sys
import tomllib
from functools import cache
from importlib.metadata import packages_distributions
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the folders installed as the package (pyproject's package-dir), and the system files
CODE_FOLDERS = ("controllers", "fmus", "masters", "escmrac", "ssp")
CODE_SUFFIXES = (".py", ".c", ".h", ".mo", ".ssd", ".ssv", ".xml")


def shipped_files():
    for folder in CODE_FOLDERS:
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in CODE_SUFFIXES and "__pycache__" not in path.parts:
                yield path


def shown(path: Path) -> str:
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else path.name


def design_md_references(paths) -> list[str]:
    found = []
    for path in paths:
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if re.search(r"DESIGN(\.md\b|\b)", line):
                found.append(f"{shown(path)}:{n}: {line.strip()}")
    return found


def test_nothing_refers_to_a_design_md():
    """Shipped code, README and docs point at the project's own documents."""
    paths = [
        *shipped_files(),
        ROOT / "README.md",
        ROOT / "pyproject.toml",
        *sorted((ROOT / "docs").rglob("*.md")),
    ]
    found = design_md_references(paths)
    assert not found, "references to a DESIGN.md the project does not have (point at docs/):\n" + "\n".join(
        found
    )


def test_the_design_md_check_sees_one(tmp_path):
    (tmp_path / "a.py").write_text(
        '"""The port contract (DESIGN.md)."""\n# docs/DESIGN, below\nDESIGNER = 1\n'
    )
    found = design_md_references([tmp_path / "a.py"])
    assert [f.split(":")[1] for f in found] == ["1", "2"]


#: a path in the source tree named in the code: a top-level folder, then path characters
PATH = re.compile(
    r"(?<![\w./<-])((?:controllers|fmus|masters|escmrac|ssp|docs|tests|examples|benchmarks)/[\w./-]*\w)"
)
#: an absolute module name, or a Sphinx role's relative one (:mod:`.check`)
DOTTED = re.compile(r"(?<![\w.])(escmrac(?:\.\w+)+)")
RELATIVE = re.compile(r":(?:mod|func|class|data|meth|attr):`~?(\.[\w.]+)`")
#: names that look like module names and are not: file names and a logger
NOT_MODULES = {
    "escmrac.py",
    "escmrac.fmu",
    "escmrac.design_beta",
}  # controllers/escmrac.py, its logger, its function
#: installed-layout folders (escmrac/<folder>) -> the source tree's
INSTALLED = {
    "escmrac/fmus": "fmus",
    "escmrac/ssp": "ssp",
    "escmrac/masters": "masters",
    "escmrac/controllers": "controllers",
}


def resolves(name: str) -> bool:
    """`escmrac.a.b.c`: the longest importable module, then attributes."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def package_of(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(("escmrac", *rel[:-1])) if rel[0] != "escmrac" else ".".join(rel[:-1])


def stale_references(paths, package=package_of) -> list[str]:
    found = []
    for path in paths:
        text = path.read_text(errors="replace")
        for m in PATH.finditer(text):
            ref = m.group(1)
            for installed, source in INSTALLED.items():
                if ref == installed or ref.startswith(installed + "/"):
                    ref = source + ref[len(installed) :]
            if "*" not in ref and not (ROOT / ref).exists():
                found.append(f"{shown(path)}: {m.group(1)}")
        names = [m.group(1) for m in DOTTED.finditer(text)]
        if path.suffix == ".py":
            names += [package(path) + m.group(1) for m in RELATIVE.finditer(text)]
        found += [f"{shown(path)}: {n}" for n in names if n not in NOT_MODULES and not resolves(n)]
    return sorted(set(found))


def test_paths_and_module_names_in_the_code_exist():
    found = stale_references(p for p in shipped_files() if p.suffix in (".py", ".c", ".h", ".mo"))
    assert not found, "names of files or modules that do not exist (moved or removed?):\n" + "\n".join(found)


def test_the_stale_name_check_sees_them(tmp_path):
    bad = tmp_path / "probe.py"
    bad.write_text(
        '"""See :mod:`.ssp_check` and :func:`.reader.open_system`."""\n'
        'MSG = "the monolithic engine (masters/sweep_spec.py MONOLITHIC_TABLE)"\n'
        "# escmrac.masters.sweep_spec.load_spec, escmrac.masters.sweep.spec.load_spec,\n"
        "# masters/sweep/spec.py\n"
    )
    found = stale_references([bad], package=lambda path: "escmrac.masters.structure")  # as if it were there
    assert [f.split(": ")[1] for f in found] == [
        "escmrac.masters.structure.ssp_check",
        "escmrac.masters.sweep_spec.load_spec",
        "masters/sweep_spec.py",
    ]


def declared_distributions() -> set[str]:
    """Every distribution pyproject.toml names (dependencies, optional ones, extras in brackets)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = project["dependencies"] + [
        r for group in project["optional-dependencies"].values() for r in group
    ]
    out = set()
    for req in requirements:
        m = re.match(r"\s*([A-Za-z0-9_.-]+)\s*(?:\[([^\]]*)\])?", req)
        out.add(m.group(1))
        out.update(e.strip() for e in (m.group(2) or "").split(",") if e.strip())
    return {d.lower().replace("_", "-") for d in out}


def third_party_imports(paths) -> dict[str, list[str]]:
    """{top-level module: ["path:line", ...]} of the imports (lazy ones too) outside the stdlib."""
    out: dict[str, list[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module]
            else:
                continue
            for top in {n.split(".")[0] for n in names}:
                if top not in sys.stdlib_module_names and top != "escmrac":
                    out.setdefault(top, []).append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return out


@cache  # reads every installed distribution's metadata: once per session
def _distributions_by_module() -> dict[str, list[str]]:
    return packages_distributions()


def undeclared(imports: dict[str, list[str]], declared: set[str]) -> list[str]:
    by_module = _distributions_by_module()
    found = []
    for top, where in sorted(imports.items()):
        dists = {d.lower().replace("_", "-") for d in by_module.get(top, [top])}
        if not dists & declared:
            found.append(f"{top} ({', '.join(sorted(dists))}): imported at {', '.join(where[:3])}")
    return found


def test_every_imported_package_is_declared():
    """A package that only arrives as another's dependency (lxml through fmpy) may leave with it."""
    imports = third_party_imports(p for p in shipped_files() if p.suffix == ".py")
    found = undeclared(imports, declared_distributions())
    assert not found, "imported but not declared in pyproject.toml [project] dependencies:\n" + "\n".join(
        found
    )


def test_the_declaration_check_sees_a_missing_one():
    imports = {"lxml": ["masters/structure/reader.py:73"], "distributed": ["x.py:1"], "numpy": ["y.py:1"]}
    declared = declared_distributions()
    assert {"lxml", "dask", "distributed", "numpy"} <= declared  # dask[distributed] declares both
    assert undeclared(imports, declared) == []
    assert [f.split(" ")[0] for f in undeclared(imports, declared - {"lxml"})] == ["lxml"]


def named_tests(text: str) -> list[tuple[str, str | None]]:
    """(file, test or None) of every `tests/….py` and `tests/….py::name` in ``text``; a bare
    `::name` right after one is in the same file."""
    found, last = [], None
    for m in re.finditer(r"`(tests/[\w/]+\.py)?(?:::(\w+))?`", text):
        path, name = m.group(1), m.group(2)
        if path or name:
            last = path or last
            found.append((last, name))
    return found


def missing_tests(text: str) -> list[str]:
    missing, defined = [], {}
    for path, name in named_tests(text):
        file = ROOT / path
        if not file.is_file():
            missing.append(path)
            continue
        if path not in defined:  # each file parsed once
            tree = ast.parse(file.read_text())
            defined[path] = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        if name and name not in defined[path]:
            missing.append(f"{path}::{name}")
    return missing


def test_every_test_the_promises_table_names_exists():
    """docs/testing.md, "Promises of the docs and their tests": a renamed or removed test there
    would leave a promise looking guarded."""
    text = (ROOT / "docs" / "testing.md").read_text().split("## Promises of the docs and their tests", 1)[1]
    assert len(named_tests(text)) > 40
    assert missing_tests(text) == []
    assert missing_tests("`tests/project/test_references.py::test_no_such_test`, `::test_nor_this`") == [
        "tests/project/test_references.py::test_no_such_test",
        "tests/project/test_references.py::test_nor_this",
    ]
