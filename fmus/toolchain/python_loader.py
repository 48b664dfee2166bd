"""Compile the FMUs' Linux binary: the loader of ``python_loader.c`` (finds and starts Python,
then forwards every FMI function to pythonfmu's library shipped beside it).

The loader records the Python that builds the FMU (its libpython and interpreter) as the first
place to look; ``ESCMRAC_LIBPYTHON`` / ``ESCMRAC_PYTHON`` override it (docs/fmus.md). It is
compiled once per process with the system C compiler (``cc``, ``gcc`` or ``clang`` on PATH) or,
where there is none, with ``python -m ziglang cc`` (the ``ziglang`` package).
"""

from __future__ import annotations

import functools
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from . import compilers
from .c_constants import c_string

SOURCE = Path(__file__).with_name("python_loader.c")
#: The vendored FMI headers (those of the native FMUs): the loader and the guard include them.
FMI_INCLUDE = Path(__file__).resolve().parents[1] / "native" / "include"
#: Name of pythonfmu's library inside the FMU (binaries/linux64/), loaded by the loader.
REAL_LIBRARY = "libpythonfmu-export.so"


def recorded_libpython() -> str:
    """The shared libpython of the running interpreter, or "" (a statically linked Python)."""
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    if not (libdir and soname and sysconfig.get_config_var("Py_ENABLE_SHARED")):
        return ""
    path = Path(libdir) / soname
    return str(path) if path.is_file() else ""


def c_compiler() -> list[str]:
    """The system's C compiler, else zig's for the oldest glibc it targets (`compilers`)."""
    cc = compilers.system_cc()
    if cc:
        return [cc]
    zig = compilers.zig_cc(compilers.ZIG_LINUX_TARGET)
    if zig:
        return zig
    raise RuntimeError(
        "escmrac build needs a C compiler for the FMUs' loader (python_loader.c): "
        "install cc/gcc/clang, or `pip install ziglang`"
    )


def compile_linux_library(source: Path, what: str, include_dirs=(), libraries=()) -> bytes:
    """``source`` compiled into a Linux shared object with `c_compiler` and the vendored FMI
    headers (the Python FMUs' loader and guard): its bytes. RuntimeError with the compiler's
    output if it fails."""
    with tempfile.TemporaryDirectory(prefix="escmrac-cc-") as tmp:
        out = Path(tmp) / "out.so"
        cmd = [*c_compiler(), "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall", "-Wextra", "-Werror"]
        cmd += [f"-I{d}" for d in (*include_dirs, FMI_INCLUDE)]
        cmd += ["-o", str(out), str(source), *(f"-l{lib}" for lib in libraries)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{source}: compiling {what} failed:\n{proc.stderr.strip()}")
        return out.read_bytes()


@functools.lru_cache(maxsize=None)
def loader_binary(libpython: str | None = None, python: str | None = None) -> bytes:
    """The compiled loader (a Linux x86-64 shared object) recording libpython and python.

    Defaults: this interpreter's libpython and ``sys.executable``.
    """
    libpython = recorded_libpython() if libpython is None else libpython
    python = sys.executable if python is None else python
    with tempfile.TemporaryDirectory(prefix="escmrac-loader-") as tmp:
        folder = Path(tmp)
        (folder / "config.h").write_text(
            f"#define ESCMRAC_RECORDED_LIBPYTHON {c_string(libpython)}\n"
            f"#define ESCMRAC_RECORDED_PYTHON {c_string(python)}\n",
            encoding="utf-8",
        )
        return compile_linux_library(SOURCE, "the FMU loader", [folder], ["dl", "pthread"])
