"""The package's layers import only downward: controllers <- fmus <- masters <- cli.

Within masters: sweep -> results -> cosim -> structure -> errors (monolithic is a leaf of the
method, importing only controllers and fmus). Checked by parsing every module's imports (top
level and inside functions), so a lazy import cannot hide an upward dependency.
"""

from __future__ import annotations

import ast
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
