"""Finding a C compiler, in one place: for the Python FMUs' loader and guard, the native FMUs, the
master's stepping kernel (`escmrac.masters.cosim.kernel`) and the tests' C harnesses.

Two kinds: the system's ``cc`` (``gcc`` or ``clang``) on PATH, and zig's, from the ``ziglang``
package (a dependency): ``python -m ziglang cc``, which also cross-compiles (``-target``).
"""

from __future__ import annotations

import importlib.util
import shutil
import sys

#: The oldest glibc zig targets: a Linux binary built for it loads on old systems too.
ZIG_LINUX_TARGET = "x86_64-linux-gnu.2.17"


def system_cc() -> str | None:
    """The path of the system's C compiler (cc, gcc or clang, the first on PATH), or None."""
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return found
    return None


def zig() -> list[str] | None:
    """``[python, -m, ziglang]`` when the ziglang package is installed (``cc`` compiles, ``version``
    names it), else None."""
    if importlib.util.find_spec("ziglang") is None:
        return None
    return [sys.executable, "-m", "ziglang"]


def zig_cc(target: str | None = None) -> list[str] | None:
    """zig's C compiler command, for ``target`` (a zig triple) when given, or None without zig."""
    command = zig()
    if command is None:
        return None
    return [*command, "cc", *(("-target", target) if target else ())]


def c_compilers() -> list[list[str]]:
    """Every C compiler command found, the system's first (it builds for this machine)."""
    cc = system_cc()
    return [c for c in ([cc] if cc else None, zig_cc()) if c]
