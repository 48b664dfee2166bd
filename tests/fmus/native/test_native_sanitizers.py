"""Each native model's FMI 2.0 and FMI 3.0 sources, linked with tests/helpers/native_misuse_driver.c
and built with AddressSanitizer + UndefinedBehaviorSanitizer (leak checking on): a normal run, the
FMU state functions and every misuse return what docs/fmus.md says, with no memory error, undefined
behaviour or leak."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from escmrac.fmus.toolchain.native_build import source_files
from escmrac.fmus.toolchain.native_codegen import MODELS
from native_helpers import device_for

# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = pytest.mark.serial

DRIVER = Path(__file__).resolve().parents[2] / "helpers" / "native_misuse_driver.c"


def _sanitizers_work(cc: str, tmp: Path) -> bool:
    probe = tmp / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    result = subprocess.run(
        [cc, "-fsanitize=address,undefined", str(probe), "-o", str(tmp / "probe")], capture_output=True
    )
    return result.returncode == 0 and subprocess.run([str(tmp / "probe")]).returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="sanitizer build with the system cc on Linux"
)
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", list(MODELS))
def test_misuse_driver_under_sanitizers(name, version, tmp_path):
    cc = shutil.which("cc")
    if cc is None or not _sanitizers_work(cc, tmp_path):
        pytest.skip("no system cc with AddressSanitizer/UndefinedBehaviorSanitizer")
    for fname, data in source_files(name, version).items():
        (tmp_path / fname).write_bytes(data)
    exe = tmp_path / "driver"
    sources = [str(tmp_path / f) for f in source_files(name, version) if f.endswith(".c")]
    subprocess.run(
        [
            cc,
            "-std=c99",
            "-g",
            "-O1",
            "-fsanitize=address,undefined",
            "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer",
            f"-DFMI_VERSION={version}",
            f"-I{tmp_path}",
            str(DRIVER),
            *sources,
            "-o",
            str(exe),
            "-lm",
        ],
        check=True,
        capture_output=True,
    )
    # the driver's instances use the start values; its second instance's session is refused (busy)
    with device_for(name, default_port=True, clean=False):
        # inside: device_for puts the v2 key in $ESCMRAC_HIL_KEY_FILE for the driver
        env = {
            **os.environ,
            "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
            "UBSAN_OPTIONS": "print_stacktrace=1",
        }
        result = subprocess.run(
            [str(exe)], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120
        )
    assert result.returncode == 0 and result.stderr == "", result.stderr[-4000:]
