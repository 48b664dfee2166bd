"""HIL protocol v1 datagrams made by hand, a hand-made device (a UDP socket in a thread), the
ThrustTubeAdapter FMU through fmpy, and the adapter scenarios run on an adapter FMU: the Python
one's (tests/fmus/hil/test_hil_protocol.py) and the native one's (test_native_adapter_fmu.py)."""

from __future__ import annotations

import shutil
import socket
import struct
import threading
import time
import zlib

from realtime_helpers import realtime_bound

from escmrac.fmus.hil import protocol as proto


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
    return data[:i] + bytes([data[i] ^ 0x01]) + data[i + 1 :]


#: Malformed datagrams and the reason each is rejected with (the reference's table).
MALFORMED = [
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
]


class FakeDevice:
    """A UDP socket in a thread answering each command with `script(cmd) -> [datagrams]`."""

    def __init__(self, script, port=0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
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
    return proto.pack_state(
        proto.State(
            cmd.session if session is None else session,
            cmd.seq if seq is None else seq,
            cmd.t,
            cmd.seq * 1e-6 if x1 is None else x1,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            status,
            0,
        )
    )


class Adapter:
    """The ThrustTubeAdapter FMU through fmpy, addressed by variable name."""

    def __init__(self, path, **parameters):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=self.dir, modelIdentifier="ThrustTubeAdapter", instanceName="adapter"
        )
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        parameters = {"protocol_version": 1, **parameters}  # the hand-made device speaks version 1
        for name, value in parameters.items():
            vr, typ = self.vr[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "String": self.fmu.setString}[typ](
                [vr], [value]
            )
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


def scripted_state(cmd, x1=1e-3, x2=2e-2, status=proto.STATUS_ENABLED):
    return proto.pack_state(proto.State(cmd.session, cmd.seq, cmd.t, x1, 0.0, x2, 0.0, 0.0, 0.0, status, 0))


def refused_at_the_first_step(adapter_fmu, parameters):
    fmu = Adapter(adapter_fmu, **parameters)
    try:
        assert fmu.get("status") == proto.ADAPTER_BAD_INPUT  # no exception: that would be fmi2Fatal
        fmu.fmu.exitInitializationMode()
        assert fmu.step(0.0) == 2
    finally:
        fmu.close(terminate=True)  # terminate without a link: no error


def adapter_fmu_validates_and_declares_end_of_step_outputs(adapter_fmu):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(adapter_fmu)) == []
    md = read_model_description(str(adapter_fmu))
    by = lambda c: [v.name for v in md.modelVariables if v.causality == c]  # noqa: E731
    assert by("input") == ["u1", "u2"]
    assert by("output")[:7] == ["x1", "v1", "x2", "v2", "f1", "f2", "status"]  # the contract's ports first
    assert all(
        not u.dependencies for u in md.outputs
    )  # no feedthrough: the master steps it after the controller
    assert md.coSimulation.canGetAndSetFMUstate is False  # hardware cannot be rolled back
    assert {
        "address",
        "port",
        "receive_timeout",
        "force_limit[1]",
        "force_limit[2]",
        "position_min[1]",
        "position_max[2]",
    } <= set(by("parameter"))


def adapter_fmu_acts_only_on_valid_states(adapter_fmu):
    previous = {}
    rng_bytes = bytes(range(256)) * 2

    def script(cmd):
        good = answer(cmd)
        bad = [
            rng_bytes[cmd.seq % 200 : cmd.seq % 200 + 50],  # garbage
            good[:60],  # truncated
            with_version(answer(cmd, x1=1.0), 2),  # wrong version, valid checksum, absurd value
            flipped(answer(cmd, x1=1.0), 20),  # corrupted
            answer(cmd, x1=1.0, session=cmd.session ^ 1),  # another session
            answer(cmd, x1=1.0, seq=cmd.seq + 5),
        ]  # a sequence number never sent
        if "last" in previous:
            bad.append(previous["last"])  # replay of the previous answer
        previous["last"] = good
        return bad + [good]

    dev = FakeDevice(script)
    # no retries and a generous timeout: each answer must be the one for this step's single command
    fmu = Adapter(
        adapter_fmu, port=dev.port, receive_timeout=1.0, retry_interval=0.0, **{"force_limit[1]": 2.0}
    )
    try:
        assert fmu.get("x1") == 1e-6  # the HELLO's answer (seq 1), not the absurd 1.0
        assert fmu.get("status") == proto.STATUS_ENABLED  # the answer's bits, nothing added
        fmu.fmu.exitInitializationMode()
        for k in range(20):
            fmu.set(u1=5.0 if k % 2 else -0.5, u2=0.25)
            assert fmu.step(k * 1e-3) == 0
            assert fmu.get("x1") == (k + 2) * 1e-6  # exactly the valid answer of this step
            # the device's bits of this answer, plus the clamp bit on the steps that clamped
            assert fmu.get("status") == proto.STATUS_ENABLED | (proto.ADAPTER_FORCE_CLAMPED if k % 2 else 0)
            assert 0.0 < fmu.get("rtt") < 1.0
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
    assert final.flags == proto.FLAG_FINAL and final.u1 == final.u2 == 0.0  # terminate: zero force
    hello = dev.commands[0]  # initialization: HELLO at the start time, zero force, nothing else
    assert (hello.flags, hello.t, hello.u1, hello.u2) == (proto.FLAG_HELLO, 0.0, 0.0, 0.0)


def adapter_fmu_faults_on_device_estop_and_on_silence(adapter_fmu):
    estop_after = 3
    scripts = {  # state answers: the e-stop pressed at step 3 / no answer from step 14 on
        "estop": lambda cmd: [
            answer(cmd, status=proto.STATUS_ESTOP if cmd.seq >= estop_after + 2 else proto.STATUS_ENABLED)
        ],
        "silence": lambda cmd: [b"noise"] if cmd.seq > 15 else [answer(cmd)],  # garbage, no state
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
                assert fmu.get("rejected_malformed") == 1  # counted in the failing step too
                # the failing step waited its timeout only
                realtime_bound(
                    time.monotonic() - t0, 0.03 + 0.05, "failing step (receive_timeout 30 ms) took"
                )
            assert fmu.step((k + 1) * 1e-3) == 2  # refused from now on
        finally:
            fmu.close(terminate=False)
            dev.close()  # collects every datagram sent so far
        faulted = [c for c in dev.commands if c.flags & proto.FLAG_FAULT]
        assert faulted and faulted[0].t == k * 1e-3  # zero force commanded at once, in the failing step
        after = dev.commands[dev.commands.index(faulted[0]) :]
        assert all(c.u1 == c.u2 == 0.0 and not c.flags & proto.FLAG_ENABLE for c in after)


def adapter_fmu_reports_a_missing_device_at_initialization(adapter_fmu):
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()  # nothing listens there now
    fmu = Adapter(adapter_fmu, port=port, connect_timeout=0.05)
    try:
        t0 = time.monotonic()
        assert fmu.get("status") == proto.ADAPTER_LINK_LOST  # no exception: that would be fmi2Fatal
        realtime_bound(time.monotonic() - t0, 0.05 + 0.05, "initialization (connect_timeout 50 ms) took")
        fmu.fmu.exitInitializationMode()
        assert fmu.step(0.0) == 2  # the first step refuses (fmi2Discard) with the logged reason
    finally:
        fmu.close(terminate=False)


def adapter_fmu_refuses_bad_parameters_at_the_first_step(adapter_fmu):
    # (also run on the native adapter by tests/fmus/hil/test_native_adapter_fmu.py)
    refused_at_the_first_step(adapter_fmu, {"receive_timeout": 0.0, "position_min[2]": 1.0})
