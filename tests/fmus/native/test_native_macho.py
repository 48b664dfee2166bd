"""The macOS binaries of every native FMU load on the Macs they are meant for (issue 21): read from
their Mach-O load commands (tests/helpers/native_helpers.py: no macOS tool needed). The Python FMUs
carry no macOS binary (checked too), so these are all the darwin binaries the build writes."""

from __future__ import annotations

import zipfile

from native_helpers import macho_load_commands

#: The oldest macOS each architecture must load on: 11 (the first on Apple silicon) and 10.13.
MINIMUM = {"aarch64": "11.0", "x86_64": "10.13"}
#: binaries folder -> architecture (FMI 2.0 darwin64 is the x86_64 build)
FOLDERS = {"darwin64": "x86_64", "x86_64-darwin": "x86_64", "aarch64-darwin": "aarch64"}


def test_every_macos_binary_targets_the_oldest_macos_with_a_relocatable_install_name(native_fmus):
    seen = set()
    for (name, version), path in native_fmus.items():
        with zipfile.ZipFile(path) as zf:
            dylibs = [n for n in zf.namelist() if n.startswith("binaries/") and n.endswith(".dylib")]
            assert {n.split("/")[1] for n in dylibs} == (
                {"darwin64"} if version == 2 else set(FOLDERS) - {"darwin64"}
            ), (path, dylibs)
            for arc in dylibs:
                facts = macho_load_commands(zf.read(arc))
                where = f"{path.name} (FMI {version}) {arc}: {facts}"
                assert facts["arch"] == FOLDERS[arc.split("/")[1]], where
                assert facts["platform"] == 1, where  # PLATFORM_MACOS
                assert facts["minos"] == MINIMUM[facts["arch"]], where
                # not the build's temporary folder: @rpath/<id>.dylib (or the bare name) is what a
                # host that loads the FMU from anywhere can resolve
                assert facts["install_name"] in (f"@rpath/{name}.dylib", f"{name}.dylib"), where
                if facts["arch"] == "aarch64":  # macOS refuses an unsigned arm64 binary
                    assert facts["signed"], where
                seen.add((name, version, arc.split("/")[1]))
    assert len(seen) == 3 * len({n for n, _ in native_fmus}), seen


def test_the_python_fmus_carry_no_macos_binary(built_fmus):
    for path in built_fmus.values():
        with zipfile.ZipFile(path) as zf:
            assert not [n for n in zf.namelist() if n.endswith(".dylib") or "darwin" in n], path
