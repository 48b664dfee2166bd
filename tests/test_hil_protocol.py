"""HIL protocol v1: byte layout, validation, sequence rules, and both ends against hand-made senders.

Real UDP sockets on loopback throughout: the device end is the emulator process, the adapter end
is the ThrustTubeAdapter FMU loaded with fmpy (or its DeviceLink), the "network" a hand-made
sender that mixes garbage, truncated, replayed and wrong-version datagrams into the valid ones.
"""

from __future__ import annotations

import math
import shutil
import socket
import struct
import threading
import time
import zlib

import pytest

from escmrac.fmus.models import hil_protocol as proto
from escmrac.masters.thrusttube_emulator import EmulatorProcess


def command(seq, t=0.0, u1=0.0, u2=0.0, flags=proto.FLAG_ENABLE, session=7):
    return proto.pack_command(proto.Command(session, seq, t, u1, u2, flags))


def state(seq, x1=0.0, session=7, status=0, rejected=0):
    return proto.pack_state(proto.State(session, seq, 1.5, x1, 2.0, 3.0, 4.0, 5.0, 6.0, status, rejected))


def with_version(data: bytes, version: int) -> bytes:
    """The same datagram claiming another version, with a *valid* checksum."""
    body = bytearray(data[:-4])
    body[4] = version
    return bytes(body) + struct.pack("<I", zlib.crc32(bytes(body)))


def flipped(data: bytes, i: int) -> bytes:
    return data[:i] + bytes([data[i] ^ 0x01]) + data[i + 1:]


# ---------------------------------------------------------------------------------------------
# layout and validation


def test_layout_matches_the_documented_tables():
    """docs/hil.md byte tables, rebuilt here field by field at their offsets."""
    c = command(0x01020304, t=0.25, u1=-1.5, u2=2.0, flags=proto.FLAG_ENABLE | proto.FLAG_RETRY, session=0xA0B0C0D0)
    assert len(c) == proto.COMMAND_SIZE == 48
    assert c[0:4] == b"TTHL" and c[4] == 1 and c[5] == proto.TYPE_COMMAND
    assert int.from_bytes(c[6:8], "little") == 48
    assert int.from_bytes(c[8:12], "little") == 0xA0B0C0D0 and int.from_bytes(c[12:16], "little") == 0x01020304
    assert struct.unpack("<d", c[16:24])[0] == 0.25
    assert struct.unpack("<d", c[24:32])[0] == -1.5 and struct.unpack("<d", c[32:40])[0] == 2.0
    assert int.from_bytes(c[40:44], "little") == 17
    assert int.from_bytes(c[44:48], "little") == zlib.crc32(c[:44])
    s = state(9, x1=1e-3, status=proto.STATUS_ENABLED | proto.STATUS_ESTOP, rejected=3)
    assert len(s) == proto.STATE_SIZE == 84 and s[5] == proto.TYPE_STATE
    assert [struct.unpack("<d", s[16 + 8 * i:24 + 8 * i])[0] for i in range(7)] == [1.5, 1e-3, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert int.from_bytes(s[72:76], "little") == 40 and int.from_bytes(s[76:80], "little") == 3
    assert int.from_bytes(s[80:84], "little") == zlib.crc32(s[:80])
    # the checksum is the standard CRC-32 (IEEE 802.3): check value of "123456789"
    assert zlib.crc32(b"123456789") == 0xCBF43926


def test_round_trip_is_exact():
    c = proto.parse(command(5, t=1e-3 * 7, u1=math.pi, u2=-1e-300, flags=3), proto.TYPE_COMMAND)
    assert (c.session, c.seq, c.t, c.u1, c.u2, c.flags) == (7, 5, 7e-3, math.pi, -1e-300, 3)
    s = proto.parse(state(6, x1=-2.5e-7, status=0x41, rejected=12), proto.TYPE_STATE)
    assert (s.seq, s.device_time, s.values(), s.status, s.rejected) == (6, 1.5, (-2.5e-7, 2.0, 3.0, 4.0, 5.0, 6.0),
                                                                         0x41, 12)


@pytest.mark.parametrize("data, reason", [
    (b"", "bad_magic"),
    (b"\x00" * 48, "bad_magic"),
    (b"TTH", "truncated"),
    (command(1)[:20], "truncated"),
    (command(1)[:47], "truncated"),
    (command(1) + b"\x00", "bad_length"),
    (with_version(command(1), 2), "bad_version"),
    (with_version(command(1), 0), "bad_version"),
    (flipped(command(1), 30), "bad_checksum"),
    (flipped(command(1), 47), "bad_checksum"),
    (state(1), "bad_type"),  # a state where a command is expected
    (command(1, u1=float("nan")), "non_finite"),
    (command(1, t=float("inf")), "non_finite"),
])
def test_malformed_datagrams_are_rejected_with_their_reason(data, reason):
    with pytest.raises(proto.ProtocolError) as err:
        proto.parse(data, proto.TYPE_COMMAND)
    assert err.value.reason == reason


def test_length_field_must_match_the_type():
    d = bytearray(command(1))
    d[6:8] = (84).to_bytes(2, "little")  # claims the state size
    d[44:48] = zlib.crc32(bytes(d[:44])).to_bytes(4, "little")
    with pytest.raises(proto.ProtocolError) as err:
        proto.parse(bytes(d), proto.TYPE_COMMAND)
    assert err.value.reason == "truncated"  # 48 bytes received where 84 are announced


def test_device_sequence_and_session_rules():
    f = proto.CommandFilter()
    c = lambda seq, t=0.0, flags=proto.FLAG_ENABLE, session=7: proto.Command(session, seq, t, 0, 0, flags)  # noqa: E731
    peer, other = ("127.0.0.1", 1000), ("127.0.0.1", 1001)
    assert f.check(c(1), peer, idle=True) == "session"  # no session yet: only HELLO opens one
    assert f.check(c(1, flags=proto.FLAG_HELLO), peer, idle=True) is None
    assert f.check(c(2, 1e-3), peer, idle=False) is None
    assert f.check(c(2, 1e-3), peer, idle=False) == "duplicate"
    assert f.check(c(1, 0.0), peer, idle=False) == "out_of_order"
    assert f.check(c(3, 1e-3), peer, idle=False) is None  # a retry: same time, new sequence number
    assert f.check(c(4, 0.5e-3), peer, idle=False) == "stale"  # time went backwards
    assert f.check(c(9, 2e-3), peer, idle=False) is None  # gaps are allowed (lost datagrams)
    assert f.check(c(10, 3e-3), other, idle=False) == "session"  # same session id, another peer
    assert f.check(c(1, flags=proto.FLAG_HELLO, session=8), other, idle=False) == "session"  # busy
    assert f.check(c(1, flags=proto.FLAG_HELLO, session=8), other, idle=True) is None  # idle: taken over
    assert f.check(c(10, 4e-3), peer, idle=False) == "session"  # the old session is gone


# ---------------------------------------------------------------------------------------------
# the adapter end (DeviceLink) against a hand-made device


class FakeDevice:
    """A UDP socket in a thread answering each command with `script(cmd) -> [datagrams]`."""

    def __init__(self, script):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.script = script
        self.commands: list[proto.Command] = []
        self._stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self._stop:
            try:
                data, peer = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            except OSError:
                return
            cmd = proto.parse(data, proto.TYPE_COMMAND)
            self.commands.append(cmd)
            for out in self.script(cmd):
                if isinstance(out, float):
                    time.sleep(out)
                else:
                    self.sock.sendto(out, peer)

    def close(self):
        self._stop = True
        self.thread.join(2)
        self.sock.setblocking(False)
        while True:  # what arrived after the last answer (e.g. the FINAL command)
            try:
                self.commands.append(proto.parse(self.sock.recv(2048), proto.TYPE_COMMAND))
            except (BlockingIOError, proto.ProtocolError):
                break
        self.sock.close()


def answer(cmd, x1=None, status=proto.STATUS_ENABLED, seq=None, session=None):
    return proto.pack_state(proto.State(cmd.session if session is None else session, cmd.seq if seq is None else seq,
                                        cmd.t, cmd.seq * 1e-6 if x1 is None else x1, 0.0, 0.0, 0.0, 0.0, 0.0,
                                        status, 0))


def test_link_retries_accepts_any_answer_of_the_step_and_rejects_stale_ones():
    held = []

    def script(cmd):
        if cmd.t == 0.0:
            return [answer(cmd)]
        if cmd.t == 1e-3:
            if not cmd.flags & proto.FLAG_RETRY:  # step 1: hold the answer back past the retry
                held.append(answer(cmd))
                return []
            late = held.pop()
            held.append(answer(cmd))
            return [late]  # the first command's answer, after its retry was sent
        return [held.pop(), answer(cmd)]  # step 2: step 1's retry answered late (stale), then this one

    dev = FakeDevice(script)
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.2, retry_interval=0.01, session=7)
    try:
        link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        s1 = link.exchange(1e-3, 1.0, 0, proto.FLAG_ENABLE)
        assert s1.seq == 2 and link.counters.retries == 1  # any of the step's commands may be answered
        s2 = link.exchange(2e-3, 1.0, 0, proto.FLAG_ENABLE)
        assert s2.seq == 4 and link.counters.rejected["stale"] == 1  # seq 3 answered during step 2
        assert link.counters.accepted == 3 and link.counters.total_rejected == 1
    finally:
        link.close()
        dev.close()


def test_link_times_out_no_later_than_its_timeout():
    dev = FakeDevice(lambda cmd: [])
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.03, retry_interval=0.005)
    try:
        t0 = time.monotonic()
        with pytest.raises(proto.LinkLost, match="within 30 ms"):
            link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        waited = time.monotonic() - t0
        assert 0.03 <= waited < 0.03 + 0.05  # + the scheduling slack of a loaded 2-core machine
        assert 1 <= link.counters.retries <= 5 and len(dev.commands) == link.counters.retries + 1
    finally:
        link.close()
        dev.close()


# ---------------------------------------------------------------------------------------------
# the adapter FMU against a hand-made device that mixes bad datagrams into every answer

ADAPTER = "escmrac.fmus.slaves.escmrac_thrusttube_adapter"


@pytest.fixture(scope="module")
def adapter_fmu(tmp_path_factory):
    from escmrac.fmus.build import build_fmu

    return build_fmu(ADAPTER, tmp_path_factory.mktemp("adapter"))


def test_adapter_fmu_validates_and_declares_end_of_step_outputs(adapter_fmu):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(adapter_fmu)) == []
    md = read_model_description(str(adapter_fmu))
    by = lambda c: [v.name for v in md.modelVariables if v.causality == c]  # noqa: E731
    assert by("input") == ["u1", "u2"]
    assert by("output")[:7] == ["x1", "v1", "x2", "v2", "f1", "f2", "status"]  # the contract's ports first
    assert all(not u.dependencies for u in md.outputs)  # no feedthrough: the master steps it after the controller
    assert md.coSimulation.canGetAndSetFMUstate is False  # hardware cannot be rolled back
    assert {"address", "port", "receive_timeout", "force_limit[1]", "force_limit[2]", "position_min[1]",
            "position_max[2]"} <= set(by("parameter"))


class Adapter:
    """The ThrustTubeAdapter FMU through fmpy, addressed by variable name."""

    def __init__(self, path, **parameters):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier="ThrustTubeAdapter",
                             instanceName="adapter")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in parameters.items():
            vr, typ = self.vr[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "String": self.fmu.setString}[typ]([vr], [value])
        self.fmu.enterInitializationMode()

    def get(self, name):
        vr, typ = self.vr[name]
        return (self.fmu.getReal if typ == "Real" else self.fmu.getInteger)([vr])[0]

    def set(self, **values):
        for name, value in values.items():
            self.fmu.setReal([self.vr[name][0]], [value])

    def step(self, t, h=1e-3) -> int:
        """fmi2DoStep's status (fmpy raises on discard/error; the status is what we test)."""
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.doStep(t, h)
            return 0
        except FMICallException as exc:
            return exc.status

    def close(self, terminate=True):
        if terminate:
            self.fmu.terminate()
        self.fmu.freeInstance()
        self.fmu.freeLibrary()
        shutil.rmtree(self.dir, ignore_errors=True)


def test_adapter_fmu_acts_only_on_valid_states(adapter_fmu):
    previous = {}
    rng_bytes = bytes(range(256)) * 2

    def script(cmd):
        good = answer(cmd)
        bad = [rng_bytes[cmd.seq % 200:cmd.seq % 200 + 50],  # garbage
               good[:60],  # truncated
               with_version(answer(cmd, x1=1.0), 2),  # wrong version, valid checksum, absurd value
               flipped(answer(cmd, x1=1.0), 20),  # corrupted
               answer(cmd, x1=1.0, session=cmd.session ^ 1),  # another session
               answer(cmd, x1=1.0, seq=cmd.seq + 5)]  # a sequence number never sent
        if "last" in previous:
            bad.append(previous["last"])  # replay of the previous answer
        previous["last"] = good
        return bad + [good]

    dev = FakeDevice(script)
    # no retries and a generous timeout: each answer must be the one for this step's single command
    fmu = Adapter(adapter_fmu, port=dev.port, receive_timeout=1.0, retry_interval=0.0, **{"force_limit[1]": 2.0})
    try:
        assert fmu.get("x1") == 1e-6  # the HELLO's answer (seq 1), not the absurd 1.0
        fmu.fmu.exitInitializationMode()
        for k in range(20):
            fmu.set(u1=5.0 if k % 2 else -0.5, u2=0.25)
            assert fmu.step(k * 1e-3) == 0
            assert fmu.get("x1") == (k + 2) * 1e-6  # exactly the valid answer of this step
            assert fmu.get("status") & proto.ADAPTER_FAULT_MASK == 0
        assert fmu.get("rejected_malformed") == 3 * 21
        assert fmu.get("rejected_version") == 21
        assert fmu.get("rejected_sequence") == 2 * 21 + 20  # session + never sent + replays
        assert fmu.get("rejected") == 3 * 21 + 21 + 2 * 21 + 20
        assert [c.u1 for c in dev.commands[1:]] == [-0.5, 2.0] * 10  # clamped to force_limit[1]
        assert all(c.u2 == 0.25 for c in dev.commands[1:])
        assert fmu.get("status") & proto.ADAPTER_FORCE_CLAMPED
    finally:
        fmu.close()
        dev.close()
    final = dev.commands[-1]
    assert final.flags & proto.FLAG_FINAL and final.u1 == final.u2 == 0.0  # terminate: zero force


def test_adapter_fmu_faults_on_device_estop_and_on_silence(adapter_fmu):
    estop_after = 3
    scripts = {  # state answers: the e-stop pressed at step 3 / no answer from step 14 on
        "estop": lambda cmd: [answer(cmd, status=proto.STATUS_ESTOP if cmd.seq >= estop_after + 2
                                     else proto.STATUS_ENABLED)],
        "silence": lambda cmd: [] if cmd.seq > 15 else [answer(cmd)],
    }
    for case, script in scripts.items():
        dev = FakeDevice(script)
        fmu = Adapter(adapter_fmu, port=dev.port, receive_timeout=0.03, retry_interval=0.0)
        try:
            fmu.fmu.exitInitializationMode()
            k, status = 0, 0
            for k in range(40):
                fmu.set(u1=0.5)
                t0 = time.monotonic()
                status = fmu.step(k * 1e-3)
                if status != 0:
                    break
            assert status == 2  # fmi2Discard: the master stops
            bits = fmu.get("status")
            if case == "estop":
                assert k == estop_after and bits & proto.ADAPTER_DEVICE_FAULT and bits & proto.STATUS_ESTOP
            else:
                assert k == 14 and bits & proto.ADAPTER_LINK_LOST
                assert time.monotonic() - t0 < 0.03 + 0.05  # the failing step waited its timeout only
            assert fmu.step((k + 1) * 1e-3) == 2  # refused from now on
        finally:
            fmu.close(terminate=False)
            dev.close()  # collects every datagram sent so far
        faulted = [c for c in dev.commands if c.flags & proto.FLAG_FAULT]
        assert faulted and faulted[0].t == k * 1e-3  # zero force commanded at once, in the failing step
        after = dev.commands[dev.commands.index(faulted[0]):]
        assert all(c.u1 == c.u2 == 0.0 and not c.flags & proto.FLAG_ENABLE for c in after)


def test_adapter_fmu_reports_a_missing_device_at_initialization(adapter_fmu):
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()  # nothing listens there now
    fmu = Adapter(adapter_fmu, port=port, connect_timeout=0.05)
    try:
        t0 = time.monotonic()
        assert fmu.get("status") & proto.ADAPTER_LINK_LOST  # no exception: that would be fmi2Fatal
        assert time.monotonic() - t0 < 0.05 + 0.05  # waited connect_timeout, no longer
        fmu.fmu.exitInitializationMode()
        assert fmu.step(0.0) == 2  # the first step refuses (fmi2Discard) with the logged reason
    finally:
        fmu.close(terminate=False)


def test_adapter_fmu_refuses_bad_parameters_at_the_first_step(adapter_fmu):
    fmu = Adapter(adapter_fmu, receive_timeout=0.0, **{"position_min[2]": 1.0})
    try:
        assert fmu.get("status") & proto.ADAPTER_BAD_INPUT  # no exception: that would be fmi2Fatal
        fmu.fmu.exitInitializationMode()
        assert fmu.step(0.0) == 2
    finally:
        fmu.close(terminate=False)


# ---------------------------------------------------------------------------------------------
# the device end: the emulator process against a hand-made sender


def exchange(sock, data, timeout=0.5):
    """Send one datagram; return the parsed answer or None if the device stays silent."""
    sock.send(data)
    sock.settimeout(timeout)
    try:
        return proto.parse(sock.recv(2048), proto.TYPE_STATE)
    except socket.timeout:
        return None


def test_emulator_rejects_and_counts_bad_commands_and_never_acts_on_them():
    with EmulatorProcess() as emu:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(("127.0.0.1", emu.port))
        intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        intruder.connect(("127.0.0.1", emu.port))
        try:
            assert exchange(sock, command(1, flags=proto.FLAG_HELLO)).seq == 1
            push = command(2, t=1e-3, u1=5.0)  # captured: a large force
            assert exchange(sock, push).seq == 2
            assert exchange(sock, command(3, t=2e-3, u1=0.0)).seq == 3  # back to zero force
            v0 = exchange(sock, command(4, t=3e-3, u1=0.0)).v1
            # while the session is active (well within the watchdog's 4 ms) another one cannot open
            assert exchange(intruder, command(1, flags=proto.FLAG_HELLO | proto.FLAG_ENABLE, u1=5.0,
                                              session=99), timeout=0.02) is None
            bad = [b"\xff" * 7, b"", b"hello world" * 5,  # garbage
                   push[:30], push[:47],  # truncated
                   with_version(command(9, t=9.0, u1=5.0), 2),  # wrong version, valid checksum
                   flipped(command(9, t=9.0, u1=5.0), 25),  # corrupted
                   state(9)]  # wrong type
            replays = [push, command(4, t=3e-3, u1=5.0)]  # out of order, duplicate
            for data in bad + replays:
                assert exchange(sock, data, timeout=0.02) is None  # no answer: dropped
            s = exchange(sock, command(5, t=4e-3, u1=0.0))
            assert s is not None and s.seq == 5
            assert s.rejected == len(bad) + len(replays) + 1  # the device reports its count too
            # 5 N acting even only until the watchdog (4 ms) would have added 0.02 m/s
            assert abs(s.v1 - v0) < 2e-3
            exchange(sock, command(6, t=5e-3, flags=proto.FLAG_FINAL))
        finally:
            sock.close()
            intruder.close()
        summary = emu.stop()
    assert summary["rejected_bad_magic"] == 3 and summary["rejected_truncated"] == 2
    assert summary["rejected_bad_version"] == 1 and summary["rejected_bad_checksum"] == 1
    assert summary["rejected_bad_type"] == 1
    assert summary["rejected_out_of_order"] == 1 and summary["rejected_duplicate"] == 1
    assert summary["rejected_session"] == 1
    assert summary["accepted"] == 6
