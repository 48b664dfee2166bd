"""Extracted FMUs, once per process: an FMU archive is unpacked once (keyed by its SHA-256) into
one private temporary folder that is removed when the process exits."""

from __future__ import annotations

import hashlib
import atexit
import re
import os
import shutil
import tempfile
import threading
from typing import Any

from ..structure.fmi_types import clock_refusal
from ..structure.safety import extract_archive

_FMU_CACHE: dict[str, tuple[str, Any]] = {}  # sha256 of the .fmu -> (unzip dir, model description)
_FMU_CACHE_LOCK = threading.Lock()
_FMU_CACHE_ROOT: list[str] = []


def prepared_fmu(fmu_path: str, component: str = "?") -> tuple[str, Any]:
    """(folder with the extracted FMU, its fmpy ModelDescription), extracted once per process.

    Keyed by the archive's SHA-256, so repeated runs (sweeps, benchmarks, an .ssp opened again into
    a new temporary folder) reuse one extraction. Instances of one FMU may share the folder (the
    FMU library is loaded once and instantiated per component). Everything lives in one private
    temporary folder that is removed when the process exits (:func:`clear_fmu_cache` earlier).
    """
    from fmpy import read_model_description  # start-up time (fmpy)

    try:
        with open(fmu_path, "rb") as f:
            digest = hashlib.sha256(f.read()).hexdigest()
    except OSError as exc:
        raise ValueError(f"component {component}: cannot read {fmu_path}: {exc.strerror or exc}") from None
    with _FMU_CACHE_LOCK:
        hit = _FMU_CACHE.get(digest)
        if hit is not None and os.path.isdir(hit[0]):
            return hit
        if not _FMU_CACHE_ROOT:
            _remove_orphaned_caches()
            _FMU_CACHE_ROOT.append(tempfile.mkdtemp(prefix=f"escmrac-fmus-{os.getpid()}-"))
            atexit.register(clear_fmu_cache)
        unzipdir = os.path.join(_FMU_CACHE_ROOT[0], digest[:20])
        shutil.rmtree(unzipdir, ignore_errors=True)
        os.mkdir(unzipdir)
        try:  # the archive limits and zip-slip checks of an .ssp apply to the FMUs inside it too
            extract_archive(fmu_path, unzipdir)
            md = read_model_description(unzipdir, validate=False)
        except Exception as exc:
            shutil.rmtree(unzipdir, ignore_errors=True)
            raise ValueError(f"component {component}: cannot read {fmu_path}: {exc}") from None
        refusal = clock_refusal(md, f"component {component}: {fmu_path}")
        if refusal:
            shutil.rmtree(unzipdir, ignore_errors=True)
            raise ValueError(refusal)
        if md.fmiVersion not in ("2.0", "3.0") or (md.coSimulation is None and md.modelExchange is None):
            shutil.rmtree(unzipdir, ignore_errors=True)
            neither = ""
            if md.coSimulation is None and md.modelExchange is None:
                neither = ", neither CoSimulation nor ModelExchange"
            raise ValueError(
                f"component {component}: {fmu_path} is not an FMI 2.0 or 3.0 FMU with a co-simulation "
                f"or model exchange interface (fmiVersion {md.fmiVersion!r}{neither})"
            )
        _FMU_CACHE[digest] = (unzipdir, md)
        return unzipdir, md


def _remove_orphaned_caches() -> None:
    """Remove caches left by processes that died without running atexit (killed workers)."""
    root = tempfile.gettempdir()
    try:
        names = os.listdir(root)
    except OSError:
        return
    for name in names:
        m = re.fullmatch(r"escmrac-fmus-(\d+)-\w+", name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)
        except ProcessLookupError:
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)
        except OSError:  # alive (e.g. another user's): leave it
            pass


def clear_fmu_cache() -> None:
    """Remove every extracted FMU of this process (call only when no instance is alive)."""
    with _FMU_CACHE_LOCK:
        _FMU_CACHE.clear()
        while _FMU_CACHE_ROOT:
            shutil.rmtree(_FMU_CACHE_ROOT.pop(), ignore_errors=True)
