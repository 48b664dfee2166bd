"""Packing the shipped systems into ``.ssp`` archives with their FMUs (and building the FMUs
the alternative and HIL systems need beyond the five of `escmrac.fmus.toolchain.build`).

An archive holds ``SystemStructure.ssd``, the FMUs it references and its parameter files; it is
checked before it replaces any previous archive (:func:`build_ssp`).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from .reader import NS, SSD_FILE, SspError, check_system, open_system
from .safety import read_xml
from .shipped import SYSTEM_DIR
from .systems import HIL_SSD, NATIVE_DEVICE_SYSTEM, NATIVE_SYSTEMS, SYSTEMS, VARIANT_FMUS
from .writer import modelica_ssd_path, native_ssd_path
from ...fmus import components as registry
from ...fmus.atomic import write_atomic
from ...fmus.toolchain.build import FMUS, build_fmu, build_fmus


def build_ssp(fmu_dir, output_path, ssd=None) -> Path:
    """Pack ``ssd`` (default ``ssp/engraving.ssd``) with its FMUs from ``fmu_dir`` into an ``.ssp``.

    The archive holds ``SystemStructure.ssd``, ``resources/*.fmu`` (the FMUs the .ssd references,
    taken from ``fmu_dir`` by file name) and ``resources/*.ssv`` (the parameter files it
    references, from beside the .ssd). It is written to a temporary file in the output folder,
    checked with :func:`open_system` + :func:`check_system`, and only then renamed onto
    ``output_path`` (atomic: a reader never sees a half-written archive, and a failed build leaves
    any previous archive untouched). Raises :class:`SspError` if an FMU is missing or the packed
    system has problems.
    """
    fmu_dir = Path(fmu_dir)
    output_path = Path(output_path)
    ssd = Path(ssd) if ssd is not None else SYSTEM_DIR / "engraving.ssd"
    members: dict[str, Path] = {}
    tree = read_xml(ssd, str(ssd))
    for el in tree.getroot().iterfind(".//ssd:Component", NS):
        fmu = fmu_dir / Path(el.get("source")).name
        if not fmu.is_file():
            raise SspError(
                f"{ssd}: ssd:Component {el.get('name')!r}: FMU {fmu} not found (build the FMUs first)"
            )
        members[el.get("source")] = fmu
    for el in tree.getroot().iterfind(".//ssd:ParameterBinding[@source]", NS):
        members[el.get("source")] = ssd.parent / el.get("source")

    def pack(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(SSD_FILE, ssd.read_bytes())
            for rel in sorted(members):
                # FMUs are zip files already: store them, deflating again gains nothing.
                method = zipfile.ZIP_STORED if rel.endswith(".fmu") else zipfile.ZIP_DEFLATED
                zf.write(members[rel], rel, compress_type=method)
        with open_system(tmp) as packed:
            problems = check_system(packed)
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise SspError(f"{output_path}: the packed system has problems: {problems[0]}{more}")

    write_atomic(output_path, pack, suffix=".ssp")  # the reader knows an archive by its suffix
    return output_path


def build_variant_fmus(output_dir) -> dict[str, Path]:
    """Build the :data:`VARIANT_FMUS` into ``output_dir`` (with escmrac.fmus.toolchain.build.build_fmu)."""
    return {name: build_fmu(module, output_dir) for name, module in VARIANT_FMUS.items()}


def build_all_ssp(fmu_dir, output_dir) -> dict[str, Path]:
    """:func:`build_ssp` for every system of ``ssp/`` (``<stem>.ssp`` in ``output_dir``).

    The variant FMUs (:data:`VARIANT_FMUS`) are built into ``fmu_dir`` first.
    """
    build_variant_fmus(fmu_dir)
    return pack_all_ssp(fmu_dir, output_dir)


def pack_all_ssp(fmu_dir, output_dir) -> dict[str, Path]:
    """:func:`build_ssp` for every system of ``ssp/`` from the FMUs already in ``fmu_dir``."""
    return {
        name: build_ssp(fmu_dir, Path(output_dir) / f"{name}.ssp", SYSTEM_DIR / f"{name}.ssd")
        for name in (*SYSTEMS, "engraving_device")  # engraving_hil: build_hil_ssp (needs the adapter FMU)
    }


ADAPTER_MODULE = registry.COMPONENTS["ThrustTubeAdapter"].slave_module


def build_hil_ssp(fmu_dir, output_path):
    """Build the ThrustTubeAdapter FMU (and the five components if missing) into `fmu_dir` and
    pack ``ssp/engraving_hil.ssd`` with its parameter sets into `output_path` (.ssp)."""
    fmu_dir = Path(fmu_dir)
    missing = [
        n
        for n in ("ReferenceSignal", "ReferenceModel", "EscMracController")
        if not (fmu_dir / f"{n}.fmu").is_file()
    ]
    if missing:
        build_fmus(fmu_dir, [n for n in missing if n in FMUS])
    build_fmu(ADAPTER_MODULE, fmu_dir)
    return pack_hil_ssp(fmu_dir, output_path)


def pack_hil_ssp(fmu_dir, output_path) -> Path:
    """Pack ``ssp/engraving_hil.ssd`` from the FMUs already in ``fmu_dir``."""
    return build_ssp(fmu_dir, output_path, SYSTEM_DIR / HIL_SSD)


def build_modelica_ssp(fmu_dir: str | os.PathLike, output_path: str | os.PathLike) -> Path:
    """Pack ``ssp/engraving_modelica.ssd`` with the FMUs of ``fmu_dir`` (Python and Modelica ones)."""
    return build_ssp(fmu_dir, output_path, modelica_ssd_path())


def build_native_ssp(fmu_dir: str | os.PathLike, output_dir: str | os.PathLike) -> dict[str, Path]:
    """Pack both native systems with the FMUs of ``fmu_dir/native/fmi<v>/``
    (escmrac.fmus.toolchain.native_build) and :data:`NATIVE_DEVICE_SYSTEM` (FMI 2.0) into
    ``output_dir/<system>.ssp``; returns {system name: path}."""
    built = {
        name: build_ssp(
            Path(fmu_dir) / "native" / f"fmi{v}", Path(output_dir) / f"{name}.ssp", native_ssd_path(v)
        )
        for v, name in NATIVE_SYSTEMS.items()
    }
    name = NATIVE_DEVICE_SYSTEM
    built[name] = build_ssp(
        Path(fmu_dir) / "native" / "fmi2", Path(output_dir) / f"{name}.ssp", SYSTEM_DIR / f"{name}.ssd"
    )
    return built
