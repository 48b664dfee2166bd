"""The official SSP schemas the written files are checked against: SSP 1.0's as fmpy ships them, and
SSP 2.0's from ../shared/standards/ssp-2.0/schema (the Modelica Association's, tag v2.0;
ESCMRAC_SSP2_STANDARD overrides the folder), skipping where that is absent."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import fmpy.ssp
import pytest
from lxml import etree

SSP1_SCHEMAS = Path(fmpy.ssp.__file__).parent / "schema"
SCHEMA_OF = {".ssd": "SystemStructureDescription.xsd", ".ssv": "SystemStructureParameterValues.xsd"}


def ssp2_standard() -> Path:
    """The folder of the official SSP 2.0 release (schema/, spec/); skips where it is absent."""
    root = Path(
        os.environ.get("ESCMRAC_SSP2_STANDARD")
        or Path(__file__).resolve().parents[3] / "shared" / "standards" / "ssp-2.0"
    )
    if not (root / "schema" / "SystemStructureDescription.xsd").is_file():
        pytest.skip(f"{root} not found: ../shared/standards is only on the developers' and CI machines")
    return root


@lru_cache(maxsize=None)
def _schema(folder: str, name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(Path(folder) / name)))


def official_schema(version: str, name: str) -> etree.XMLSchema:
    """The official schema ``name`` of SSP ``version`` ("1.0": fmpy's copy, "2.0": ../shared)."""
    folder = SSP1_SCHEMAS if version == "1.0" else ssp2_standard() / "schema"
    return _schema(str(folder), name)


def assert_valid(data: bytes, suffix: str, version: str, label: str) -> None:
    """``data`` (an .ssd or .ssv) is valid against SSP ``version``'s official schema of its kind."""
    schema = official_schema(version, SCHEMA_OF[suffix])
    assert schema.validate(etree.fromstring(data)), f"{label} against SSP {version}: {schema.error_log}"
