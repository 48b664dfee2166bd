"""``escmrac validate FILE...``: check SSP systems and FMUs without running anything.

* ``.ssp`` / ``.ssd``: read with :func:`escmrac.masters.structure.reader.open_system` (schema, safety and
  structure), then :func:`~escmrac.masters.structure.reader.check_system` against every FMU's
  modelDescription, then ``fmpy.validation.validate_fmu`` on each FMU the system uses.
* ``.fmu``: ``fmpy.validation.validate_fmu`` (after a hardened parse of its modelDescription.xml).

Every problem is printed on its own line (``<file>: <element>: <problem>``). Exit status 0 if
there are none, 1 if there are any (2 for usage errors, from argparse).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import SspError
from .check import check_fmu_xml
from .reader import check_system, open_system


def fmu_problems(path: Path, label: str | None = None) -> list[str]:
    """fmpy's validate_fmu problems of one FMU, each prefixed with ``label`` (default: the path)."""
    from fmpy.validation import validate_fmu  # start-up time (fmpy: ~0.3 s)

    label = label or str(path)
    if not path.is_file():
        return [f"{label}: no such file"]
    try:
        check_fmu_xml(path, label)  # refuses unsafe XML before fmpy parses it
    except SspError as exc:
        return [str(exc)]
    return [f"{label}: {p.strip()}" for p in validate_fmu(str(path)) if p.strip()]


def system_problems(path: Path, parameter_set: str | None = None) -> tuple[list[str], str]:
    """(problems, one-line summary) of an .ssp/.ssd; FMU problems included."""
    try:
        with open_system(path, parameter_set) as system:
            problems = check_system(system)
            for comp in system.components.values():
                if comp.fmu_path.is_file():
                    problems += fmu_problems(
                        comp.fmu_path, f"{system.label}: ssd:Component {comp.name!r}: {comp.source}"
                    )
            summary = (
                f"{path}: {len(system.components)} components, {len(system.connections)} connections, "
                f"parameter sets: {', '.join(system.parameter_sets) or 'none'}"
            )
    except SspError as exc:
        return [str(exc)], str(path)
    return problems, summary


def check_file(path: Path, parameter_set: str | None = None) -> tuple[list[str], str]:
    """(every problem of one file, a one-line summary); see the module docstring."""
    suffix = path.suffix.lower()
    if suffix == ".fmu":
        return fmu_problems(path), f"{path}: FMU"
    if suffix in (".ssp", ".ssd") or path.is_dir():
        return system_problems(path, parameter_set)
    return [f"{path}: not an .ssp, .ssd or .fmu file"], str(path)
