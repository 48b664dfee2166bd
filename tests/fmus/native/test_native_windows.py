"""The Windows DLLs of the native FMUs run in a Windows host and give the Linux binaries' results
(issue 21): one small C host (tests/helpers/win_host/win_host.c), built for x86_64-windows with the
build's zig and run under wine, and built for Linux with cc, steps every native FMU but the
ThrustTubeAdapter (it needs a device) through FMI 2.0 (win64) and FMI 3.0 (x86_64-windows)."""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path, PureWindowsPath

import pytest
from fmpy import read_model_description

from escmrac.fmus.toolchain import native_build
from escmrac.fmus.toolchain.native_codegen import MODELS, NATIVE_DIR

HOST = Path(__file__).resolve().parents[2] / "helpers" / "win_host" / "win_host.c"
STEPS, H = 2000, 1e-3
GOAL = 1e-12  # |windows - linux| <= GOAL * max(1, |linux|), every output at every step
NAMES = [name for name in MODELS if name != "ThrustTubeAdapter"]


def wine() -> str:
    """Debian 12's wine64 package installs /usr/lib/wine/wine64 (the package wine adds /usr/bin/wine)."""
    for candidate in (shutil.which("wine64"), shutil.which("wine"), "/usr/lib/wine/wine64"):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    pytest.skip("wine is not installed (Debian: apt-get install wine64; .ci/run installs it)")


def _compile(command: list[str], cwd: Path) -> None:
    cache = str(native_build._cache_root() / "zig")  # the build's: its Windows C library is built already
    env = {**os.environ, "ZIG_GLOBAL_CACHE_DIR": cache, "ZIG_LOCAL_CACHE_DIR": cache}
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    assert result.returncode == 0, f"{' '.join(command)}\n{result.stdout}{result.stderr}"


def _plan(fmus, windows: bool) -> str:
    """The host's plan: each FMU with nonzero inputs (computed from its modelDescription) and all of
    its Real/Integer outputs."""
    lines = []
    for label, version, folder, md in fmus:
        ident = md.coSimulation.modelIdentifier
        if windows:
            binary = (
                PureWindowsPath("Z:" + str(folder)) / "binaries" / {2: "win64", 3: "x86_64-windows"}[version]
            )
            dll, resources = binary / f"{ident}.dll", PureWindowsPath("Z:" + str(folder)) / "resources"
            uri = "file:///" + resources.as_posix()
            path = str(resources) + "\\"
        else:
            binary = folder / "binaries" / {2: "linux64", 3: "x86_64-linux"}[version]
            dll, uri, path = binary / f"{ident}.so", (folder / "resources").as_uri(), f"{folder}/resources/"
        lines += [
            f"fmu {version} {label} {md.guid}",
            f"dll {dll}",
            f"resources {uri if version == 2 else path}",
        ]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        for i, v in enumerate(inputs):  # small, distinct, both signs, ramped by the host
            lines.append(f"input {v.valueReference} {0.01 * (i + 1) * (-1) ** i!r}")
        for v in md.modelVariables:
            if v.causality == "output":
                kind = "real" if v.type in ("Real", "Float64") else "int"
                lines.append(f"{kind} {v.valueReference}")
        lines.append(f"run {STEPS} {H!r}")
    return "\n".join(lines) + "\n"


def _rows(stdout: str) -> dict[str, list[list[float]]]:
    rows: dict[str, list[list[float]]] = {}
    for line in stdout.splitlines():
        label, k, *values = line.split()
        rows.setdefault(label, []).append([float(x) for x in values])
        assert len(rows[label]) == int(k) + 1, line
    return rows


@pytest.mark.slow
@pytest.mark.serial  # wine starts a wineserver and a prefix: one wine test at a time
def test_the_windows_dlls_give_the_linux_binaries_results_in_a_windows_host(native_fmus, tmp_path):
    if native_build.zig_command() is None:
        pytest.skip("ziglang not installed: no Windows DLLs and no Windows host")
    wine_cmd = wine()
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no cc to build the Linux host")
    include = str(NATIVE_DIR / "include")
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-I", include]
    _compile([*native_build.zig_command(), "cc", "-target", "x86_64-windows-gnu", *flags, "-o",
              "win_host.exe", str(HOST)], tmp_path)  # fmt: skip
    _compile([cc, *flags, "-o", "linux_host", str(HOST), "-ldl"], tmp_path)
    fmus = []
    for name in NAMES:
        for version in (2, 3):
            folder = tmp_path / f"{name}-fmi{version}"
            with zipfile.ZipFile(native_fmus[(name, version)]) as zf:
                zf.extractall(folder)
            md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
            fmus.append((f"{name}-fmi{version}", version, folder, md))
    (tmp_path / "windows.plan").write_text(_plan(fmus, windows=True))
    (tmp_path / "linux.plan").write_text(_plan(fmus, windows=False))

    linux = subprocess.run(
        [str(tmp_path / "linux_host"), "linux.plan"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert linux.returncode == 0, linux.stderr[-4000:]
    # a private prefix (made at the first start, ~10 s), no debug output, no Mono/Gecko installers
    env = {
        **os.environ,
        "WINEDEBUG": "-all",
        "WINEPREFIX": str(tmp_path / "wineprefix"),
        "WINEDLLOVERRIDES": "mscoree,mshtml=",
    }
    try:
        windows = subprocess.run(
            [wine_cmd, "win_host.exe", "windows.plan"], cwd=tmp_path, capture_output=True, text=True,
            timeout=600, env=env,
        )  # fmt: skip
    finally:  # the prefix's wineserver would linger a few seconds: end it now
        server = shutil.which("wineserver") or str(Path(wine_cmd).with_name("wineserver"))
        if os.access(server, os.X_OK):
            subprocess.run([server, "-k"], env=env, capture_output=True, timeout=60)
    assert windows.returncode == 0, windows.stderr[-4000:]

    a, b = _rows(windows.stdout), _rows(linux.stdout)
    assert set(a) == set(b) == {label for label, *_ in fmus}, (sorted(a), sorted(b))
    worst = {}
    for label in b:
        assert len(a[label]) == len(b[label]) == STEPS + 1, label
        # the inputs make each FMU move: some output changes over the run (not a trivial comparison)
        # (each row is t and the outputs)
        assert any(row[1:] != b[label][0][1:] for row in b[label]), f"{label}: no output changed"
        worst[label] = max(
            abs(x - y) / max(1.0, abs(y)) for ra, rb in zip(a[label], b[label]) for x, y in zip(ra, rb)
        )
    print("max |windows - linux| / max(1, |linux|):", worst)
    assert all(d <= GOAL for d in worst.values()), {k: d for k, d in worst.items() if d > GOAL}
