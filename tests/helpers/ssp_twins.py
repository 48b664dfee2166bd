"""The SSP 1.0 twin of the shipped SSP 2.0 system: ``engraving_native_fmi3`` written as SSP 1.0
(ssc:Real/Integer, what ecos reads: it refuses 2.0) and packed with the same FMUs."""

from __future__ import annotations

from pathlib import Path

from escmrac.masters.structure import packer, shipped, writer


def fmi3_ssp1_twin(fmu_dir: Path, folder: Path) -> Path:
    """Pack ``writer.native_ssd(3, "1.0")`` with the FMI 3.0 FMUs of ``fmu_dir`` into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "resources").symlink_to(shipped.SYSTEM_DIR / "resources")  # the shared .ssv files
    ssd = folder / "engraving_native_fmi3.ssd"
    ssd.write_bytes(writer.native_ssd(3, "1.0"))
    return packer.build_ssp(fmu_dir, folder / "engraving_native_fmi3-ssp1.ssp", ssd)
