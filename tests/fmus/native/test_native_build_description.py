"""The FMI 3.0 FMUs' sources/buildDescription.xml: valid against the FMI 3.0 schema fmpy ships, one
BuildConfiguration per platform (an importer links every library of the configuration it picks,
so Winsock is listed for Windows only), and on Linux the sources compile and link with the
description's own instructions into a library that exports the FMI functions."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
import pytest
from lxml import etree

from escmrac.fmus.toolchain.native_build import PLATFORMS, build_description
from escmrac.fmus.toolchain.native_codegen import MODELS

SCHEMA = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"


@pytest.mark.parametrize("name", list(MODELS))
def test_build_description_validates_against_the_fmi3_schema(name):
    schema = etree.XMLSchema(etree.parse(str(SCHEMA)))
    document = etree.fromstring(build_description(name))
    assert schema.validate(document), schema.error_log


@pytest.mark.parametrize("name", list(MODELS))
def test_one_configuration_per_platform_with_its_own_libraries(name):
    root = ET.fromstring(build_description(name))
    configurations = {c.get("platform"): c for c in root.iter("BuildConfiguration")}
    assert sorted(configurations) == sorted(p.folder[3] for p in PLATFORMS)
    for platform, configuration in configurations.items():
        libraries = {lib.get("name") for lib in configuration.iter("Library")}
        os_name = platform.split("-")[1]
        expected = ({"m"} if os_name == "linux" else set()) | set(MODELS[name].libraries.get(os_name, ()))
        assert libraries == expected, platform
    assert "ws2_32" not in str(ET.tostring(configurations["x86_64-linux"]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ThrustTubeAdapter", *[n for n in MODELS if n != "ThrustTubeAdapter"]])
def test_sources_compile_on_linux_with_the_descriptions_own_instructions(name, native_fmus, tmp_path):
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler (cc) on this machine")
    with zipfile.ZipFile(native_fmus[(name, 3)]) as z:
        z.extractall(tmp_path)
    sources = tmp_path / "sources"
    root = ET.parse(sources / "buildDescription.xml").getroot()
    (linux,) = [c for c in root.iter("BuildConfiguration") if c.get("platform") == "x86_64-linux"]
    command = [cc, "-shared", "-fPIC", "-I", str(sources), "-o", str(tmp_path / f"{name}.so")]
    for file_set in linux.iter("SourceFileSet"):
        command += {"C99": ["-std=c99"]}.get(file_set.get("language"), [])
        command += file_set.get("compilerOptions", "").split()
        command += [str(sources / f.get("name")) for f in file_set.iter("SourceFile")]
    command += [f"-l{lib.get('name')}" for lib in linux.iter("Library")]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, " ".join(command) + "\n" + result.stderr
    library = ctypes.CDLL(str(tmp_path / f"{name}.so"))
    assert library.fmi3InstantiateCoSimulation and library.fmi3DoStep
