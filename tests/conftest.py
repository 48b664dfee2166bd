"""Shared pytest fixtures: the FMUs and SSP archives, built once per test session into a temp folder."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict[str, Path]:
    """{FMU name: path}: the five components (escmrac.fmus.build.build_fmus) and the variant FMUs."""
    from escmrac.fmus.build import build_fmus
    from escmrac.masters.ssp_write import build_variant_fmus

    out = tmp_path_factory.mktemp("fmus")
    fmus = dict(build_fmus(out))
    fmus.update(build_variant_fmus(out))
    return fmus


@pytest.fixture(scope="session")
def fmu_dir(built_fmus) -> Path:
    """The folder holding :func:`built_fmus`."""
    return next(iter(built_fmus.values())).parent


@pytest.fixture(scope="session")
def built_ssp(fmu_dir, tmp_path_factory) -> Path:
    """``engraving.ssp`` packed from :func:`built_fmus` (escmrac.masters.ssp_write.build_ssp)."""
    from escmrac.masters.ssp_write import build_ssp

    return build_ssp(fmu_dir, tmp_path_factory.mktemp("ssp") / "engraving.ssp")


@pytest.fixture(scope="session")
def built_ssp_unilateral(fmu_dir, tmp_path_factory) -> Path:
    """``engraving_unilateral.ssp``: the same system with the unilateral contact environment."""
    from escmrac.masters.ssp_write import SYSTEM_DIR, build_ssp

    out = tmp_path_factory.mktemp("ssp") / "engraving_unilateral.ssp"
    return build_ssp(fmu_dir, out, SYSTEM_DIR / "engraving_unilateral.ssd")


@pytest.fixture
def make_system(fmu_dir, tmp_path):
    """Factory: a system folder made from a committed .ssd, optionally edited, with its FMUs and .ssv.

    ``make_system(edit=None, name="engraving")`` writes ``<tmp>/system/SystemStructure.ssd`` (the
    text of ``ssp/<name>.ssd`` passed through ``edit(text) -> text``), ``resources/*.fmu`` (copies
    of the built FMUs) and ``resources/*.ssv``; returns the .ssd path (open it with open_system).
    """
    import shutil

    from escmrac.masters.ssp_write import SYSTEM_DIR

    def make(edit=None, name: str = "engraving") -> Path:
        folder = tmp_path / "system"
        if folder.exists():
            shutil.rmtree(folder)
        shutil.copytree(SYSTEM_DIR / "resources", folder / "resources")
        for fmu in fmu_dir.glob("*.fmu"):
            shutil.copy(fmu, folder / "resources" / fmu.name)
        text = (SYSTEM_DIR / f"{name}.ssd").read_text(encoding="utf-8")
        ssd = folder / "SystemStructure.ssd"
        ssd.write_text(edit(text) if edit else text, encoding="utf-8")
        return ssd

    return make
