"""libcosim, which caches FMUs by GUID, runs a system holding both Plant twins (the Python FMU and
the native FMI 2.0 one) with each its own code: two extractions of ``Plant.so`` are mapped in its
process. With the Python twin's GUID set to the native one's (what the build wrote before the
GUIDs were fingerprints), libcosim maps only one: the check sees the fault it is for."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile

import pytest

from escmrac.masters.structure import packer, systems, writer

PROBE = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(sys.argv[1], step_size=1_000_000)
assert ex.simulate_until(10_000_000)
print(len({line.split()[-1] for line in open("/proc/self/maps") if line.rstrip().endswith("/Plant.so")}))
"""


def _guid(fmu) -> str:
    with zipfile.ZipFile(fmu) as z:
        return re.search(rb'guid="([^"]+)"', z.read("modelDescription.xml")).group(1).decode()


def _with_guid(fmu, guid: str, out):
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'guid="[^"]+"', f'guid="{guid}"'.encode(), data, count=1)
            elif item.filename == "resources/guid.txt":  # what the Python FMU's guard checks
                data = guid.encode()
            dst.writestr(item, data)


def _plants_mapped(tmp_path, python_fmu, native_fmu) -> int:
    shutil.copy(python_fmu, tmp_path / "PlantPython.fmu")
    shutil.copy(native_fmu, tmp_path / "PlantNative.fmu")
    ins, outs = systems.COMPONENTS["Plant"]
    ssd = tmp_path / "both.ssd"
    components = {name: (name, ins, outs) for name in ("PlantPython", "PlantNative")}
    ssd.write_bytes(writer.system_document("both", "both Plant twins", components, {}, []))
    ssp = packer.build_ssp(tmp_path, tmp_path / "both.ssp", ssd)
    out = subprocess.run([sys.executable, "-c", PROBE, str(ssp)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_libcosim_runs_both_plant_twins_each_with_its_own_code(tmp_path, built_fmus, native_fmus):
    pytest.importorskip("libcosimpy")
    python_fmu, native_fmu = built_fmus["Plant"], native_fmus[("Plant", 2)]
    assert _guid(python_fmu) != _guid(native_fmu)
    (tmp_path / "own").mkdir()
    assert _plants_mapped(tmp_path / "own", python_fmu, native_fmu) == 2
    (tmp_path / "shared").mkdir()
    same = tmp_path / "shared" / "python-with-native-guid.fmu"
    _with_guid(python_fmu, _guid(native_fmu), same)
    assert _plants_mapped(tmp_path / "shared", same, native_fmu) == 1
