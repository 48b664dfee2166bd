"""The code an FMU carries, under a package name unique to its content (FMU isolation).

Every FMU's ``resources/`` holds

    escmrac_<hash>/...                  the project code the slave needs (package ``escmrac`` renamed)
    escmrac_<hash>/_pythonfmu/*.py      pythonfmu's runtime (fmi2slave and what it imports)
    escmrac_<hash>/_external/<m>.py     a slave module from outside the package (test and Modelica slaves)
    <slave>_<hash>.py                   the slave module pythonfmu imports (``slavemodule.txt``): a stub
                                        that subclasses the slave class of the bundle

``<hash>`` is the SHA-256 (first 12 hex digits) of every file of the package, so FMUs of one build
share one package, FMUs of two builds never share a module, and an FMU never runs an ``escmrac``
(or ``pythonfmu``) the host imported. The package code uses relative imports; absolute imports of
``escmrac`` and ``pythonfmu`` (slave modules outside the package, pythonfmu itself) are rewritten to
the bundle's name here, and a bundled file that still imports either by absolute name is an error.

Hosts delete extraction folders (fmpy after ``simulate_fmu``, libcosim at the end of an
execution): a later FMU of the same build finds the bundle in ``sys.modules`` pointing at a folder
that is gone. The stub first points such packages at the copy of the FMU being instantiated
(pythonfmu puts its ``resources`` folder on ``sys.path``), so modules not imported yet still import.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import re
from dataclasses import dataclass
from pathlib import Path

import pythonfmu

#: Packages bundled into every FMU: package -> which of its modules (None: all *.py).
BUNDLED_PACKAGES: dict[str, tuple[str, ...] | None] = {
    "escmrac": ("__init__",),
    "escmrac.controllers": None,
    "escmrac.fmus": ("__init__",),
    "escmrac.fmus.models": None,
    "escmrac.fmus.hil": (
        "__init__",
        "protocol",
        "device",
    ),  # the adapter's link; the device model (ThrustTubeDevice FMU)
    "escmrac.fmus.slaves": None,
}

#: pythonfmu's runtime: what ``pythonfmu.fmi2slave`` imports (not its builders and CLI).
PYTHONFMU_RUNTIME = ("fmi2slave", "enums", "variables", "logmsg", "default_experiment", "_version")

ROOT = "escmrac"
_ABSOLUTE = re.compile(r"^(\s*from\s+)(escmrac|pythonfmu)(?=[\s.])", re.MULTILINE)


class BundleError(ValueError):
    """A module cannot be bundled (names the file and the import)."""


@dataclass(frozen=True)
class Bundle:
    """The files of one package: ``files`` maps archive names under resources/ to their bytes."""

    package: str
    files: dict[str, bytes]
    slave_import: str  # the module the stub imports the slave class from


# Memoized: a pure function of its arguments, and every FMU of a build rewrites the same ~40 modules
# for the same package (parsing them took most of a build's time). A refusal raises, and is not cached.
@functools.lru_cache(maxsize=1024)
def rewrite_imports(source: str, package: str, origin: str) -> str:
    """``source`` with its absolute ``from escmrac``/``from pythonfmu`` imports aimed at ``package``."""
    names = {"escmrac": package, "pythonfmu": f"{package}._pythonfmu"}
    text = _ABSOLUTE.sub(lambda m: m.group(1) + names[m.group(2)], source)
    for node in ast.walk(ast.parse(text, filename=origin)):
        tops = []
        if isinstance(node, ast.Import):
            tops = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            tops = [node.module]
        for name in tops:
            if name.split(".")[0] in names:
                raise BundleError(
                    f"{origin}, line {node.lineno}: `import {name}` cannot be bundled; "
                    f"use `from {name} import ...` or a relative import"
                )
    return text


def _package_sources() -> list[tuple[Path, str]]:
    """(file, path inside the package) of the project code and pythonfmu's runtime."""
    files = []
    for package, modules in BUNDLED_PACKAGES.items():
        folder = Path(importlib.import_module(package).__file__).parent
        names = sorted(p.stem for p in folder.glob("*.py")) if modules is None else modules
        prefix = "/".join(package.split(".")[1:])
        for name in names:
            src = folder / f"{name}.py"
            if not src.is_file():
                raise OSError(f"{src}: bundled module missing")
            files.append((src, f"{prefix}/{name}.py".lstrip("/")))
    runtime = Path(pythonfmu.__file__).parent
    files += [(runtime / f"{name}.py", f"_pythonfmu/{name}.py") for name in PYTHONFMU_RUNTIME]
    return files


def _digest(files: dict[str, bytes]) -> str:
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + hashlib.sha256(files[name]).digest())
    return h.hexdigest()[:12]


def make_bundle(module_name: str, module_file: Path) -> Bundle:
    """The package for the slave ``module_name`` (source ``module_file``), named by its content."""
    sources = {rel: src.read_text(encoding="utf-8") for src, rel in _package_sources()}
    sources["_pythonfmu/__init__.py"] = '"""pythonfmu\'s runtime, as this FMU carries it."""\n'
    if module_name.startswith(ROOT + "."):
        slave_rel = "/".join(module_name.split(".")[1:]) + ".py"
        if slave_rel not in sources:
            raise BundleError(
                f"{module_file}: {module_name} is not among the bundled packages "
                f"({', '.join(BUNDLED_PACKAGES)})"
            )
        inner = module_name.split(".", 1)[1]
    else:  # a slave module outside the package: bundled with its imports rewritten
        sources["_external/__init__.py"] = ""
        sources[f"_external/{module_name}.py"] = module_file.read_text(encoding="utf-8")
        inner = f"_external.{module_name}"
    # The name depends on the content; rewriting depends on the name: hash the sources as written.
    package = f"{ROOT}_{_digest({k: v.encode() for k, v in sources.items()})}"
    files = {
        f"{package}/{rel}": rewrite_imports(
            text, package, f"{module_file if rel.startswith('_external/') else rel}"
        ).encode("utf-8")
        for rel, text in sources.items()
    }
    return Bundle(package, files, f"{package}.{inner}")


STUB = '''"""{identifier}: the slave class of this FMU's own bundle {package} (written by escmrac build)."""

import os as _os
import sys as _sys


def _follow_bundle(package):
    # Packages of this bundle imported from a folder a host has since deleted: import the rest from
    # this FMU's copy (the newest folder on sys.path holding the bundle; see escmrac.fmus.toolchain.bundle).
    here = next((p for p in _sys.path if _os.path.isdir(_os.path.join(p, package))), None)
    for name, module in list(_sys.modules.items()):
        path = getattr(module, "__path__", None)
        if here and (name == package or name.startswith(package + ".")) and isinstance(path, list) \\
                and not all(_os.path.isdir(p) for p in path):
            path[:] = [_os.path.join(here, *name.split("."))]


_follow_bundle({package!r})

from {slave_import} import {cls} as _BundledSlave  # noqa: E402


class {cls}(_BundledSlave):
    pass
'''


def stub_module(bundle: Bundle, cls_name: str, identifier: str) -> tuple[str, str]:
    """(module name, source) of the top-level slave module pythonfmu imports."""
    base = bundle.slave_import.rsplit(".", 1)[-1]
    source = STUB.format(
        identifier=identifier, package=bundle.package, slave_import=bundle.slave_import, cls=cls_name
    )
    return f"{base}_{bundle.package[len(ROOT) + 1 :]}", source
