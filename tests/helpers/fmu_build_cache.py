"""Built FMUs kept across pytest processes, keyed by the content of everything that goes into them.

mutmut runs one pytest process per mutant, and the FMUs of conftest's ``built_fmus`` and of
test_swap (~10 s each to build here) would be rebuilt for each. An FMU is made from
``controllers/``, ``fmus/`` and the package version only (tests/project/test_layout.py keeps ``fmus``
from importing ``masters``), so a change to the masters cannot change it. The key hashes every
file of those trees, the caller's ``recipe`` (what it builds: e.g. an edited Modelica text), the
Python that runs the FMUs, the C compiler and the versions of the build tools: any change there
rebuilds. Each test gets its own copy of the cached folder, so nothing a test does reaches the
cache. ``ESCMRAC_TEST_FMU_CACHE`` sets the folder (default ``~/.cache/escmrac/test-fmus``).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]
#: The sources an FMU is built from (the package-dir mapping of pyproject.toml).
SOURCES = ("controllers", "fmus", "escmrac/__init__.py", "pyproject.toml")
TOOLS = ("pythonfmu", "pymoca", "casadi", "fmpy", "ziglang", "numpy")
#: Entries kept (a few MB each); beyond them, those unused for an hour (other source trees) are
#: removed when a new one is stored. The hour keeps an entry another session is copying.
KEEP = 30
IDLE_S = 3600.0


def _cache_root() -> Path:
    env = os.environ.get("ESCMRAC_TEST_FMU_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "escmrac" / "test-fmus"


def _tool_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "absent"


def source_key(recipe: str) -> str:
    """sha256 of the FMU sources, the tools' versions and ``recipe``."""
    # an FMU records the python that runs it (the loader's config) and is compiled by the first cc found
    compilers = [shutil.which(c) for c in ("cc", "gcc", "clang")]
    h = hashlib.sha256(f"{sys.version}\n{sys.executable}\n{compilers}\n{recipe}\n".encode())
    h.update(" ".join(f"{t}={_tool_version(t)}" for t in TOOLS).encode())
    for top in SOURCES:
        base = ROOT / top
        files = [base] if base.is_file() else sorted(p for p in base.rglob("*") if p.is_file())
        for path in files:
            if "__pycache__" in path.parts:
                continue
            h.update(b"\0" + path.relative_to(ROOT).as_posix().encode() + b"\0")
            h.update(path.read_bytes())
    return h.hexdigest()


def cached_build(recipe: str, build: Callable[[Path], dict[str, Path]], dest: Path) -> dict[str, Path]:
    """What ``build(folder)`` returns ({name: file in folder}), with the folder's content in ``dest``.

    The first process to build a key stores the folder (renamed into place in one step, so a
    concurrent process sees a whole entry or none); later ones copy it.
    """
    root = _cache_root()
    entry = root / source_key(recipe)[:32]
    if not (entry / "manifest.json").is_file():
        root.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=".building-", dir=root))
        built = build(work / "files")
        manifest = {name: Path(path).relative_to(work / "files").as_posix() for name, path in built.items()}
        (work / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
        try:
            os.replace(work, entry)
        except OSError:  # another process stored the same key first
            shutil.rmtree(work, ignore_errors=True)
        _prune(root)
    os.utime(entry)  # in use: the last to be pruned
    manifest = json.loads((entry / "manifest.json").read_text(encoding="utf-8"))
    shutil.copytree(entry / "files", dest, dirs_exist_ok=True)
    return {name: dest / rel for name, rel in manifest.items()}


def _prune(root: Path) -> None:
    for left in root.glob(".building-*"):  # of a process that died building
        if time.time() - left.stat().st_mtime > IDLE_S:
            shutil.rmtree(left, ignore_errors=True)
    entries = sorted(
        (p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")),
        key=lambda p: p.stat().st_mtime,
        reverse=True,
    )
    for old in entries[KEEP:]:
        if time.time() - old.stat().st_mtime > IDLE_S:
            shutil.rmtree(old, ignore_errors=True)
