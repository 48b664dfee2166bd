"""Copies of the session's FMU files, for tests that need them side by side in a folder of their own."""

from __future__ import annotations

from pathlib import Path


def copy_fmus(paths, folder: Path) -> dict[str, Path]:
    """Copies of the FMU files ``paths`` in ``folder`` (made if missing): {file stem: copy}. For
    tests that need the session's FMUs side by side in one folder of their own."""
    import shutil

    folder.mkdir(parents=True, exist_ok=True)
    return {Path(p).stem: Path(shutil.copy(p, folder / Path(p).name)) for p in paths}
