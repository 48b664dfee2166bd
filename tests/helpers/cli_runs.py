"""`escmrac` runs in this process and their one-line errors, and archives repacked with edits:
shared by the hostile-input tests of the command line."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import zipfile
from pathlib import Path

from escmrac.masters.structure.reader import SSD_FILE


def escmrac(*args, cwd=None) -> subprocess.CompletedProcess:
    """The command line in this process (its exit status and what it printed), from ``cwd``."""
    from escmrac.cli import main

    out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main([str(a) for a in args])
            except SystemExit as exc:  # argparse
                rc = exc.code
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())


def repack(src: Path, dest: Path, edit=None, replace=None, compress=None) -> Path:
    """A copy of the archive ``src``: SystemStructure.ssd through ``edit(text)``, members replaced
    by ``replace`` {name: bytes or a Path}, each stored with ``compress`` {name: method}."""
    replace, compress = replace or {}, compress or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        names = list(dict.fromkeys([*zin.namelist(), *replace]))
        for name in names:
            data = replace.get(name)
            data = data.read_bytes() if isinstance(data, Path) else data
            if data is None:
                data = zin.read(name)
            if name == SSD_FILE and edit is not None:
                data = edit(data.decode()).encode()
            zout.writestr(name, data, compress_type=compress.get(name, zipfile.ZIP_STORED))
    return dest


def one_error_line(p: subprocess.CompletedProcess, *needles: str) -> str:
    assert p.returncode == 1, (p.returncode, p.stderr[-3000:])
    assert "Traceback" not in p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("escmrac run: error:"), p.stderr[-3000:]
    for needle in needles:
        assert needle in p.stderr, p.stderr[-3000:]
    return p.stderr
