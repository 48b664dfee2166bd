"""Helpers of the native-FMU tests: the shared C hosts and running an FMU through fmpy."""

from __future__ import annotations

import contextlib
import os
import subprocess
import socket
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu


def shared_tool(*parts: str) -> Path:
    """A tool of ../shared/tools (ESCMRAC_SHARED_TOOLS overrides the folder); skips where it is absent."""
    root = Path(
        os.environ.get("ESCMRAC_SHARED_TOOLS") or Path(__file__).resolve().parents[3] / "shared" / "tools"
    )
    path = root.joinpath(*parts)
    if not path.is_file():
        pytest.skip(f"{path} not found: ../shared/tools is only on the developers' and CI machines")
    return path


def run_fmusim(
    fmu, options, out, stop_time: float = 2.0, step: float = 1e-3, timeout: float = 120, interface: str = "cs"
):
    """Reference-FMUs fmusim on ``fmu`` (co-simulation, or ``interface="me"``; ``options``
    before the FMU, output to ``out``)."""
    fmusim = shared_tool("fmusim", "fmusim")
    return subprocess.run(
        [
            str(fmusim),
            "--interface-type",
            interface,
            *options,
            "--stop-time",
            repr(stop_time),
            "--output-interval",
            repr(step),
            "--output-file",
            str(out),
            str(fmu),
        ],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def random_inputs(names, stop_time: float, step: float, seed: int = 0, scale=1.0) -> np.ndarray | None:
    """A structured array (time + one column per input) of random values at every communication point."""
    if not names:
        return None
    n = int(round(stop_time / step)) + 1
    rng = np.random.default_rng(seed)
    dtype = [("time", np.float64)] + [(name, np.float64) for name in names]
    signals = np.zeros(n, dtype=dtype)
    signals["time"] = np.arange(n) * step
    for name in names:
        signals[name] = rng.uniform(-1.0, 1.0, n) * (scale(name) if callable(scale) else scale)
    return signals


def simulate(path, outputs, *, stop_time: float, step: float = 1e-3, inputs=None, start_values=None):
    """fmpy.simulate_fmu in co-simulation at a fixed step; returns the result array."""
    return simulate_fmu(
        str(path),
        validate=False,
        fmi_type="CoSimulation",
        start_time=0.0,
        stop_time=stop_time,
        step_size=step,
        output_interval=step,
        input=inputs,
        output=list(outputs),
        start_values=dict(start_values or {}),
    )


# -- export tables (minimal ELF64 / PE32+ / Mach-O 64 readers) ---------------------------------
import re  # noqa: E402
import struct  # noqa: E402

from escmrac.fmus.toolchain.native_codegen import NATIVE_DIR  # noqa: E402

#: FMI 2.0 Model Exchange functions: a co-simulation-only FMU need not export them.
FMI2_MODEL_EXCHANGE = {
    "fmi2EnterEventMode",
    "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep",
    "fmi2SetTime",
    "fmi2SetContinuousStates",
    "fmi2GetDerivatives",
    "fmi2GetEventIndicators",
    "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
}


def fmi_functions(version: int) -> set[str]:
    """The functions the FMI header declares (FMI 2: without Model Exchange)."""
    text = (NATIVE_DIR / "include" / f"fmi{version}Functions.h").read_text()
    names = set(re.findall(rf"^\s*FMI{version}_Export\s+\w+TYPE\s+(fmi{version}\w+);", text, re.M))
    return names - FMI2_MODEL_EXCHANGE if version == 2 else names


def _elf_exports(data: bytes) -> tuple[str, set[str]]:
    assert data[4] == 2 and data[5] == 1, "64-bit little-endian ELF expected"
    machine = struct.unpack_from("<H", data, 0x12)[0]
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    names = set()
    for sec in sections:
        if sec[1] != 11:  # SHT_DYNSYM
            continue
        strtab = sections[sec[6]]
        for off in range(sec[4], sec[4] + sec[5], 24):
            st_name, st_info, st_other, st_shndx = struct.unpack_from("<IBBH", data, off)
            if st_shndx != 0 and st_info >> 4 in (1, 2) and st_other & 3 == 0:  # defined, global, default
                end = data.index(b"\0", strtab[4] + st_name)
                names.add(data[strtab[4] + st_name : end].decode())
    return {62: "x86_64"}.get(machine, hex(machine)), names


def _pe_exports(data: bytes) -> tuple[str, set[str]]:
    (pe,) = struct.unpack_from("<I", data, 0x3C)
    assert data[pe : pe + 4] == b"PE\0\0"
    machine, nsections = struct.unpack_from("<HH", data, pe + 4)
    (opt_size,) = struct.unpack_from("<H", data, pe + 20)
    opt = pe + 24
    assert struct.unpack_from("<H", data, opt)[0] == 0x20B, "PE32+ expected"
    export_rva, _ = struct.unpack_from("<II", data, opt + 112)
    table = opt + opt_size
    sections = [struct.unpack_from("<8sIIII", data, table + 40 * i) for i in range(nsections)]

    def offset(rva):
        for _, vsize, va, rawsize, raw in sections:
            if va <= rva < va + max(vsize, rawsize):
                return rva - va + raw
        raise ValueError(f"RVA {rva:#x} in no section")

    names = set()
    if export_rva:
        d = offset(export_rva)
        count, _, names_rva = (
            struct.unpack_from("<III", data, d + 24)[0],
            None,
            struct.unpack_from("<I", data, d + 32)[0],
        )
        for i in range(count):
            (name_rva,) = struct.unpack_from("<I", data, offset(names_rva) + 4 * i)
            start = offset(name_rva)
            names.add(data[start : data.index(b"\0", start)].decode())
    return {0x8664: "x86_64"}.get(machine, hex(machine)), names


def _macho_commands(data: bytes) -> tuple[str, list[tuple[int, int, int]]]:
    """(architecture, [(command, offset, size)]) of a 64-bit little-endian Mach-O: its load commands,
    which follow the 32-byte mach_header_64."""
    magic, cputype, _, _, ncmds, _, _, _ = struct.unpack_from("<IiiIIIII", data, 0)
    assert magic == 0xFEEDFACF, "64-bit Mach-O expected"
    off, commands = 32, []
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, off)
        commands.append((cmd, off, size))
        off += size
    return {0x01000007: "x86_64", 0x0100000C: "aarch64"}.get(cputype, hex(cputype)), commands


def _macho_exports(data: bytes) -> tuple[str, set[str]]:
    arch, commands = _macho_commands(data)
    names = set()
    for cmd, off, _ in commands:
        if cmd == 0x2:  # LC_SYMTAB
            symoff, nsyms, stroff, _ = struct.unpack_from("<IIII", data, off + 8)
            for i in range(nsyms):
                strx, ntype = struct.unpack_from("<IB", data, symoff + 16 * i)
                if ntype & 0xE0 == 0 and ntype & 0x01 and ntype & 0x0E == 0x0E and not ntype & 0x10:
                    start = stroff + strx
                    names.add(data[start : data.index(b"\0", start)].decode().removeprefix("_"))
    return arch, names


def _version(packed: int) -> str:
    """A Mach-O version (xxxx.yy.zz nibbles) as "11.0" or "10.13.2"."""
    major, minor, patch = packed >> 16, (packed >> 8) & 0xFF, packed & 0xFF
    return f"{major}.{minor}" + (f".{patch}" if patch else "")


def macho_load_commands(data: bytes) -> dict:
    """What a macOS loader checks of a dylib, read from its load commands: ``arch``; ``platform``
    and ``minos`` (LC_BUILD_VERSION 0x32, or LC_VERSION_MIN_MACOSX 0x24, which linkers write
    instead for a deployment target before 10.14); ``install_name`` (LC_ID_DYLIB 0xd) and
    ``signed`` (an LC_CODE_SIGNATURE 0x1d whose blob lies inside the file)."""
    arch, commands = _macho_commands(data)
    facts = {"arch": arch, "platform": None, "minos": None, "install_name": None, "signed": False}
    for cmd, off, size in commands:
        if cmd == 0x32:
            facts["platform"], minos = struct.unpack_from("<II", data, off + 8)
            facts["minos"] = _version(minos)
        elif cmd == 0x24:
            facts["platform"], facts["minos"] = 1, _version(struct.unpack_from("<I", data, off + 8)[0])
        elif cmd == 0xD:
            (name_off,) = struct.unpack_from("<I", data, off + 8)
            facts["install_name"] = data[off + name_off : off + size].split(b"\0")[0].decode()
        elif cmd == 0x1D:
            dataoff, datasize = struct.unpack_from("<II", data, off + 8)
            # a SuperBlob of code signatures starts with the magic 0xfade0cc0 (big-endian)
            facts["signed"] = datasize > 0 and data[dataoff : dataoff + 4] == b"\xfa\xde\x0c\xc0"
    return facts


def exported_functions(data: bytes) -> tuple[str, set[str]]:
    """(architecture, exported symbol names: functions and data) of a shared library (ELF, PE or Mach-O)."""
    if data[:4] == b"\x7fELF":
        return _elf_exports(data)
    if data[:2] == b"MZ":
        return _pe_exports(data)
    return _macho_exports(data)


@contextlib.contextmanager
def device_for(name: str, default_port: bool = False, clean: bool = True):
    """The ThrustTubeAdapter needs a device that answers: the emulator process, on a free port
    (the host sets it: the start-value options returned) or on the adapter's default port (for a
    host that cannot set parameters). Other models: nothing, no options. ``clean``: the emulator
    must have rejected no datagram (a host that opens two sessions at once gets one refused)."""
    if name != "ThrustTubeAdapter":
        yield []
        return
    if default_port:
        from escmrac.fmus.hil import protocol as proto

        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.bind(("127.0.0.1", proto.DEFAULT_PORT))
        except OSError:
            pytest.skip(f"the adapter's default port {proto.DEFAULT_PORT} is in use: no emulator there")
        finally:
            probe.close()
    from escmrac.fmus.hil import protocol as proto
    from escmrac.fmus.hil.emulator import EmulatorProcess

    import os
    import tempfile

    # protocol version 2, the adapter's default: both ends (the emulator, and the host process or its
    # children, which may not set parameters) read one fresh key from $ESCMRAC_HIL_KEY_FILE
    old = os.environ.get(proto.KEY_ENV)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ[proto.KEY_ENV] = proto.make_key(os.path.join(tmp, "hil.key"))
        try:
            with EmulatorProcess(
                *(("--bind", f"127.0.0.1:{proto.DEFAULT_PORT}") if default_port else ())
            ) as emu:
                yield ["--start-value", "port", str(emu.port)]
                summary = emu.stop()
        finally:
            if old is None:
                del os.environ[proto.KEY_ENV]
            else:
                os.environ[proto.KEY_ENV] = old
    assert not clean or summary["rejected"] == 0, summary
