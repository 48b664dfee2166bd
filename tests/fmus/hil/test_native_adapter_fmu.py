"""The native ThrustTubeAdapter FMU in the scenarios of the Python adapter's tests
(tests/fmus/hil/test_hil_protocol.py: a hand-made device mixing bad datagrams into every answer, e-stop,
silence, no device, bad parameters; protocol version 1, which the hand-made device speaks) and
against the device emulator over real loopback UDP: version 1 (`--insecure-v1`) and version 2
(a pre-shared key; another key is refused)."""

from __future__ import annotations

import time

import hil_adapter as scenarios
import pytest
from hil_adapter import Adapter

from escmrac.fmus.hil import protocol as proto
from escmrac.fmus.hil.emulator import EmulatorProcess

# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = pytest.mark.serial


@pytest.fixture(scope="module")
def adapter_fmu(native_fmus):
    return native_fmus[("ThrustTubeAdapter", 2)]


def test_validates_and_declares_end_of_step_outputs(adapter_fmu):
    scenarios.adapter_fmu_validates_and_declares_end_of_step_outputs(adapter_fmu)


def test_acts_only_on_valid_states(adapter_fmu):
    scenarios.adapter_fmu_acts_only_on_valid_states(adapter_fmu)


@pytest.mark.realtime  # the scenario has a wall-clock bound
def test_faults_on_device_estop_and_on_silence(adapter_fmu):
    scenarios.adapter_fmu_faults_on_device_estop_and_on_silence(adapter_fmu)


@pytest.mark.realtime  # the scenario has a wall-clock bound
def test_reports_a_missing_device_at_initialization(adapter_fmu):
    scenarios.adapter_fmu_reports_a_missing_device_at_initialization(adapter_fmu)


def test_refuses_bad_parameters_at_the_first_step(adapter_fmu):
    scenarios.adapter_fmu_refuses_bad_parameters_at_the_first_step(adapter_fmu)


def paced_steps(fmu, n, u1, u2=0.0):
    """n steps at 1 kHz wall clock (so the emulator's 5 ms watchdog never trips); the last status."""
    t_next = time.monotonic()
    for k in range(n):
        fmu.set(u1=u1, u2=u2)
        status = fmu.step(k * 1e-3)
        if status:
            return k, status
        t_next += 1e-3
        time.sleep(max(0.0, t_next - time.monotonic()))
    return n, 0


@pytest.mark.slow
def test_against_the_emulator_moves_the_tool_and_ends_with_final(adapter_fmu):
    """0.5 s at 1 kHz against the emulator process: a push above the breakaway force of axis 2
    (1.65 N, fmus/hil/device.py) moves the tool, no fault, the emulator rejects nothing, and
    closing the instance ends the session with FINAL."""
    with EmulatorProcess("--insecure-v1") as emu:  # the adapter helper sets protocol_version = 1
        fmu = Adapter(adapter_fmu, port=emu.port)
        try:
            x0 = fmu.get("x2")
            fmu.fmu.exitInitializationMode()
            assert paced_steps(fmu, 500, 0.0, 2.0) == (500, 0)
            status = fmu.get("status")
            assert status & proto.ADAPTER_FAULT_MASK == 0 and status & proto.STATUS_ENABLED
            assert fmu.get("x2") > x0 + 1e-3 and fmu.get("device_rejected") == 0
            assert 0 < fmu.get("rtt") < 0.02
        finally:
            fmu.close()
        time.sleep(0.1)
        log = emu.log()
        summary = emu.stop()
    assert summary["rejected"] == 0 and summary["accepted"] >= 501, summary
    assert "final command" in log, log[-2000:]


def test_leaving_the_position_limits_commands_zero_force_and_stops(adapter_fmu):
    with EmulatorProcess("--insecure-v1") as emu:  # the adapter helper sets protocol_version = 1
        fmu = Adapter(adapter_fmu, port=emu.port, **{"position_max[2]": 0.002})
        try:
            fmu.fmu.exitInitializationMode()
            k, status = paced_steps(fmu, 2000, 0.0, 3.0)  # above axis 2's breakaway force (1.65 N)
            assert status == 2 and 0 < k < 2000  # fmi2Discard: the master stops
            assert fmu.get("status") & proto.ADAPTER_POSITION_LIMIT and fmu.get("x2") > 0.002
            assert fmu.step((k + 1) * 1e-3) == 2  # refused from now on
        finally:
            fmu.close(terminate=False)
        time.sleep(0.1)
        log = emu.log()
        emu.stop()
    assert "fault command seq" in log and f"t={k * 1e-3:.6f}: force zeroed" in log, log[-2000:]


def test_free_without_terminate_still_sends_final(adapter_fmu):
    with EmulatorProcess("--insecure-v1") as emu:  # the adapter helper sets protocol_version = 1
        fmu = Adapter(adapter_fmu, port=emu.port)
        fmu.fmu.exitInitializationMode()
        assert fmu.step(0.0) == 0
        fmu.close(terminate=False)
        time.sleep(0.1)
        log = emu.log()
        emu.stop()
    assert "final command" in log, log[-2000:]


def test_terminate_sends_final_before_the_instance_is_freed(adapter_fmu):
    with EmulatorProcess("--insecure-v1") as emu:  # the adapter helper sets protocol_version = 1
        fmu = Adapter(adapter_fmu, port=emu.port)
        try:
            fmu.fmu.exitInitializationMode()
            assert fmu.step(0.0) == 0
            fmu.fmu.terminate()
            time.sleep(0.1)
            log = emu.log()  # the instance is still alive here
        finally:
            fmu.fmu.freeInstance()
            fmu.fmu.freeLibrary()
        emu.stop()
    assert "final command" in log and "closed" in log, log[-2000:]


# ---------------------------------------------------------------------------------------------
# protocol version 2 (the default): HMAC-SHA-256 under a pre-shared key


@pytest.fixture
def key_file(tmp_path):
    return proto.make_key(tmp_path / "hil.key")


@pytest.mark.slow
def test_v2_against_the_emulator_with_the_key(adapter_fmu, key_file):
    with EmulatorProcess("--key-file", key_file) as emu:
        fmu = Adapter(adapter_fmu, port=emu.port, protocol_version=2, key_file=key_file)
        try:
            x0 = fmu.get("x2")
            fmu.fmu.exitInitializationMode()
            assert paced_steps(fmu, 300, 0.0, 2.0) == (300, 0)
            assert fmu.get("status") & proto.ADAPTER_FAULT_MASK == 0 and fmu.get("x2") > x0 + 1e-4
            assert fmu.get("rejected_malformed") == 0 and fmu.get("device_rejected") == 0  # no bad tag either
            assert fmu.get("rejected") == fmu.get("rejected_sequence")  # at most late answers to retries
        finally:
            fmu.close()
        time.sleep(0.1)
        log = emu.log()
        summary = emu.stop()
    assert summary["rejected"] == 0 and summary["accepted"] >= 301, summary
    assert "final command" in log, log[-2000:]


def test_v2_is_the_default_and_reads_the_key_from_the_environment(adapter_fmu, key_file, monkeypatch):
    monkeypatch.setenv(proto.KEY_ENV, key_file)
    with EmulatorProcess() as emu:  # the emulator reads $ESCMRAC_HIL_KEY_FILE too
        from fmpy import read_model_description

        md = read_model_description(str(adapter_fmu))
        assert next(v.start for v in md.modelVariables if v.name == "protocol_version") == "2"
        fmu = Adapter(adapter_fmu, port=emu.port)
        fmu.fmu.setInteger(
            [fmu.vr["protocol_version"][0]], [2]
        )  # undo the helper's version 1 (still initializing)
        try:
            fmu.fmu.exitInitializationMode()
            assert paced_steps(fmu, 20, 0.0) == (20, 0)
        finally:
            fmu.close()
        summary = emu.stop()
    assert summary["rejected"] == 0 and summary["accepted"] >= 21, summary


def test_v2_with_another_key_is_refused(adapter_fmu, key_file, tmp_path, capfd):
    other = proto.make_key(tmp_path / "other.key")
    with EmulatorProcess("--key-file", key_file) as emu:
        fmu = Adapter(adapter_fmu, port=emu.port, protocol_version=2, key_file=other, connect_timeout=0.2)
        try:
            assert fmu.get("status") & proto.ADAPTER_LINK_LOST
            fmu.fmu.exitInitializationMode()
            assert fmu.step(0.0) == 2  # refused: the device never answered a command it could not verify
        finally:
            fmu.close()
        summary = emu.stop()
    assert summary["accepted"] == 0 and summary["rejected_bad_mac"] >= 1, summary
    out = capfd.readouterr().out  # fmpy's default logger prints the FMU's messages
    assert "the device answered nothing valid" in out and "a wrong key looks like this" in out, out[-2000:]
    assert f"is the key file {other} the one the device program reads?" in out, out[-2000:]
    assert proto.load_key(other).decode() not in out and proto.load_key(key_file).decode() not in out


def test_v2_against_a_v1_device_is_refused(adapter_fmu, key_file):
    with EmulatorProcess("--insecure-v1") as emu:
        fmu = Adapter(adapter_fmu, port=emu.port, protocol_version=2, key_file=key_file, connect_timeout=0.2)
        try:
            fmu.fmu.exitInitializationMode()
            assert fmu.step(0.0) == 2
        finally:
            fmu.close()
        summary = emu.stop()
    assert summary["accepted"] == 0 and summary["rejected_bad_version"] >= 1, summary


@pytest.mark.parametrize(
    "kind, problem",
    [
        ("mode 644", "readable by others"),
        ("missing", "No such file"),
        ("fifo", "a FIFO (named pipe), not a regular file"),  # open() for reading would wait for a writer
        ("directory", "a directory, not a regular file"),
        ("device", "a character device, not a regular file"),
    ],
)
def test_v2_refuses_an_unusable_key_file_at_the_first_step_within_1_s(
    adapter_fmu, key_file, kind, problem, tmp_path, capfd
):
    import os

    path = {"mode 644": key_file, "fifo": str(tmp_path / "fifo.key"), "device": "/dev/zero"}.get(
        kind, str(tmp_path / "missing.key")
    )
    if kind == "mode 644":
        os.chmod(path, 0o644)
    elif kind == "fifo":
        os.mkfifo(path, 0o600)
    elif kind == "directory":
        os.mkdir(path, 0o700)
    start = time.monotonic()
    fmu = Adapter(adapter_fmu, port=9, protocol_version=2, key_file=path)
    try:
        assert fmu.get("status") & proto.ADAPTER_BAD_INPUT
        fmu.fmu.exitInitializationMode()
        assert fmu.step(0.0) == 2
    finally:
        fmu.close()
    assert time.monotonic() - start < 1.0
    out = capfd.readouterr().out  # fmpy's default logger prints the FMU's messages
    assert f"HIL key file {path}: {problem}" in out and "step refused" in out, out[-2000:]


def test_v2_without_any_key_is_refused(adapter_fmu, monkeypatch, capfd):
    monkeypatch.delenv(proto.KEY_ENV, raising=False)
    fmu = Adapter(adapter_fmu, port=9, protocol_version=2)
    try:
        assert fmu.get("status") & proto.ADAPTER_BAD_INPUT
        fmu.fmu.exitInitializationMode()
        assert fmu.step(0.0) == 2
    finally:
        fmu.close()
    assert f"no HIL key: set key_file (or ${proto.KEY_ENV})" in capfd.readouterr().out


def test_an_unknown_protocol_version_fails_initialization(adapter_fmu, capfd):
    from fmpy.fmi1 import FMICallException

    fmu = Adapter(adapter_fmu, port=9, protocol_version=3)
    try:
        with pytest.raises(FMICallException):
            fmu.fmu.exitInitializationMode()
    finally:
        fmu.fmu.freeInstance()
        fmu.fmu.freeLibrary()
    out = capfd.readouterr().out
    assert out.count("protocol_version must be 1 or 2, got 3") == 1, out
