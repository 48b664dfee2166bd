"""A Ctrl-C that lands at a chosen point of a child process, every time.

Timing a SIGINT from outside (sleep, then send) lands it wherever the machine's load puts the
child, so a test of "Ctrl-C while stepping" may see loading or the end instead. Here the child
sends SIGINT to itself from inside a chosen function: :func:`sigint_env` writes a
``sitecustomize`` that wraps ``attr`` of module ``module`` (a dotted path inside it, e.g.
``"EscmracSlave.do_step"``) when the module is imported, and raises SIGINT on the ``nth`` call —
counted among the calls whose second argument is ≥ ``at_time`` when that is given (a doStep's
communication point) — before the call, or after it with ``after=True``. A module name that
starts with ``*`` matches by suffix: the Python FMUs import their own vendored copy of the
package (``escmrac_<hash>.fmus.slaves.base``). The child's own handlers do the rest, as they do
for a real Ctrl-C: Python's, the run's DeferredInterrupt, or the compiled kernel's C handler
(while a Python FMU steps inside the kernel).
"""

from __future__ import annotations

import os
from pathlib import Path

_SITE = """\
import importlib.machinery, os, signal, sys

_MODULE, _ATTR, _NTH, _AT, _AFTER = {module!r}, {attr!r}, {nth!r}, {at_time!r}, {after!r}
_seen = [0]


def _matches(name):
    return name.endswith(_MODULE[1:]) if _MODULE.startswith("*") else name == _MODULE


def _wrap(fn):
    def wrapped(*args, **kwargs):
        fire = False
        if _seen[0] < _NTH and (_AT is None or (len(args) > 1 and args[1] >= _AT)):
            _seen[0] += 1
            fire = _seen[0] == _NTH
        if fire and not _AFTER:
            os.kill(os.getpid(), signal.SIGINT)
        out = fn(*args, **kwargs)
        if fire and _AFTER:
            os.kill(os.getpid(), signal.SIGINT)
        return out

    return wrapped


def _patch(module):
    *owner_path, name = _ATTR.split(".")
    owner = module
    for part in owner_path:
        owner = getattr(owner, part)
    setattr(owner, name, _wrap(getattr(owner, name)))


class _Finder:
    def find_spec(self, name, path=None, target=None):
        if not _matches(name):
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            _patch(module)

        spec.loader.exec_module = exec_module
        return spec


sys.meta_path.insert(0, _Finder())
"""


def sigint_env(
    folder: Path, module: str, attr: str, *, nth: int = 1, at_time: float | None = None, after: bool = False
) -> dict:
    """The environment for a child that interrupts itself as described above (``folder`` holds
    the generated sitecustomize)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sitecustomize.py").write_text(
        _SITE.format(module=module, attr=attr, nth=nth, at_time=at_time, after=after)
    )
    path = os.pathsep.join(p for p in (str(folder), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, "PYTHONUNBUFFERED": "1"}


#: The Python FMUs' doStep (every component of the Python-FMU systems runs through it).
PYTHON_DOSTEP = ("*.fmus.slaves.base", "EscmracSlave.do_step")
