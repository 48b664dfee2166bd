"""The FMI 2.0 guard library in front of pythonfmu's (``fmi2_guard.c``: the state machine,
FMU-state tokens, refusals as fmi2Error). In a Linux FMU the chain is ``<id>.so`` (the loader,
`escmrac.fmus.toolchain.python_loader`) → ``libpythonfmu-export.so`` (this guard) →
``libpythonfmu-export.pythonfmu.so`` (pythonfmu's library): the guard loads the library whose
name is its own with ``.so`` replaced by :data:`REAL_SUFFIX`. Compiled at build time with the
loader's compiler (cc, gcc, clang, or ziglang for glibc 2.17), with the FMI 2.0 headers of the
native FMUs (``fmus/native/include``) on the include path. Windows FMUs are unguarded."""

from __future__ import annotations

import functools
from pathlib import Path

from ..python_loader import compile_linux_library

SOURCE = Path(__file__).resolve().with_name("fmi2_guard.c")
#: pythonfmu's library beside the guard: the guard's own file name with ``.so`` -> this.
REAL_SUFFIX = ".pythonfmu.so"


def real_name(guard_name: str) -> str:
    """The file name the guard named ``guard_name`` loads (``x.so`` -> ``x.pythonfmu.so``)."""
    return guard_name[:-3] + REAL_SUFFIX if guard_name.endswith(".so") else guard_name + REAL_SUFFIX


@functools.lru_cache(maxsize=None)
def guard_binary() -> bytes:
    """The compiled guard (a Linux shared object), once per process."""
    return compile_linux_library(SOURCE, "the FMI guard", libraries=["dl"])


__all__ = ["REAL_SUFFIX", "SOURCE", "guard_binary", "real_name"]
