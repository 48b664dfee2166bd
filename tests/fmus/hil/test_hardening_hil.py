"""The authenticated HIL link, protocol version 2 (issue 13): HMAC-SHA-256 (truncated to 16 bytes)
over each datagram under a pre-shared key file given to both ends; sequence numbers and
once-only session ids stop replays; only a key holder can open a session or take over an idle
device from another address; version 1 only behind an explicit flag. Real UDP sockets on
loopback against the emulator process; the tag is recomputed here with hashlib/hmac."""

from __future__ import annotations

import errno
import hashlib
import hmac
import os
import re
import socket
import stat
import struct
import subprocess
import threading
import time

import pytest

from escmrac.fmus.hil import protocol as proto
from escmrac.fmus.hil.emulator import LOOPBACK_EMULATOR, EmulatorProcess

# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = pytest.mark.serial


@pytest.fixture
def key_file(tmp_path):
    return proto.make_key(tmp_path / "hil.key")


@pytest.fixture
def key(key_file):
    return proto.load_key(key_file)


def command(key, seq, session, u1=0.0, flags=proto.FLAG_ENABLE, t=None):
    return proto.pack_command(
        proto.Command(session, seq, seq * 1e-3 if t is None else t, u1, 0.0, flags), key
    )


def test_version_2_layout_and_tag(key):
    c = command(key, 5, 0xA0B0C0D0, u1=-1.5, flags=proto.FLAG_HELLO)
    assert len(c) == proto.COMMAND_SIZE_V2 == 60 and c[0:4] == b"TTHL" and c[4] == 2
    assert int.from_bytes(c[6:8], "little") == 60 and int.from_bytes(c[8:12], "little") == 0xA0B0C0D0
    assert struct.unpack("<d", c[24:32])[0] == -1.5
    assert c[44:60] == hmac.new(key, c[:44], hashlib.sha256).digest()[:16]
    s = proto.pack_state(proto.State(7, 5, 1.0, 1e-3, 0.0, 0.0, 0.0, 0.5, 0.0, 32, 0), key)
    assert len(s) == proto.STATE_SIZE_V2 == 96 and s[4] == 2
    assert s[80:96] == hmac.new(key, s[:80], hashlib.sha256).digest()[:16]
    back = proto.parse(s, proto.TYPE_STATE, key)
    assert (back.session, back.seq, back.x1, back.f1, back.status) == (7, 5, 1e-3, 0.5, 32)


def test_wrong_key_tampering_and_the_other_version_are_rejected(key):
    c = command(key, 1, 9)
    other = os.urandom(32).hex().encode()
    with pytest.raises(proto.ProtocolError) as e:
        proto.parse(c, proto.TYPE_COMMAND, other)
    assert e.value.reason == "bad_mac"
    flipped = c[:30] + bytes([c[30] ^ 1]) + c[31:]  # one bit of u1
    with pytest.raises(proto.ProtocolError) as e:
        proto.parse(flipped, proto.TYPE_COMMAND, key)
    assert e.value.reason == "bad_mac"
    for data, k in ((command(None, 1, 9), key), (c, None)):  # a v1 datagram at a v2 end, and back
        with pytest.raises(proto.ProtocolError) as e:
            proto.parse(data, proto.TYPE_COMMAND, k)
        assert e.value.reason == "bad_version"


def test_key_files_must_be_private_and_long_enough(tmp_path):
    loose = tmp_path / "loose.key"
    loose.write_text(os.urandom(32).hex())
    loose.chmod(0o644)
    with pytest.raises(ValueError, match="readable by others"):
        proto.load_key(loose)
    short = tmp_path / "short.key"
    short.write_text("secret")
    short.chmod(0o600)
    with pytest.raises(ValueError, match="at least 32"):
        proto.load_key(short)
    with pytest.raises(ValueError, match="No such file"):
        proto.load_key(tmp_path / "missing.key")


# the key file's edges (mutation testing, issue 25)


def test_make_key_writes_64_hex_digits_mode_600_and_never_overwrites(tmp_path):
    # docs/hil.md: "--make-key FILE writes 64 random hex digits with mode 600"
    path = tmp_path / "hil.key"
    assert proto.make_key(path) == str(path)
    text = path.read_text()
    assert re.fullmatch(r"[0-9a-f]{64}\n", text) and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert proto.make_key(tmp_path / "other.key") and (tmp_path / "other.key").read_text() != text
    with pytest.raises(FileExistsError):
        proto.make_key(path)
    assert path.read_text() == text


def _key_file(tmp_path, data: bytes, mode=0o600):
    path = tmp_path / "hil.key"
    path.write_bytes(data)
    path.chmod(mode)
    return path


def test_a_key_is_its_bytes_without_surrounding_white_space_at_least_32(tmp_path):
    assert proto.load_key(_key_file(tmp_path, b" \t" + b"k" * 32 + b"\r\n")) == b"k" * 32
    path = _key_file(tmp_path, b"\n" + b"k" * 31 + b"\n")
    with pytest.raises(ValueError) as exc:
        proto.load_key(path)
    assert str(exc.value) == f"HIL key file {path}: 31 bytes, at least 32 needed"


def test_at_most_the_first_4096_bytes_of_a_key_file_are_read(tmp_path):
    # docs/hil.md (and the C twin's HIL_MAX_KEY_BYTES): the key is what the first 4096 bytes hold
    data = bytes(range(33, 127)) * 60  # 5640 bytes, no white space
    assert proto.load_key(_key_file(tmp_path, data)) == data[:4096]


@pytest.mark.parametrize("mode", [0o640, 0o604], ids=["640", "604"])
def test_a_key_file_group_or_others_may_read_is_refused_naming_its_mode(tmp_path, mode):
    path = _key_file(tmp_path, b"k" * 32, mode)
    with pytest.raises(ValueError) as exc:
        proto.load_key(path)
    assert str(exc.value) == f"HIL key file {path}: readable by others (mode {mode:o}); chmod 600 it"


def test_a_missing_key_file_is_named_with_the_systems_reason(tmp_path):
    path = tmp_path / "missing.key"
    with pytest.raises(ValueError) as exc:
        proto.load_key(path)
    assert str(exc.value) == f"HIL key file {path}: {os.strerror(errno.ENOENT)}"


def test_a_key_file_swapped_for_a_fifo_after_its_check_is_refused_not_waited_on(tmp_path, monkeypatch):
    """docs/hil.md: the key file is checked before it is opened *and opened without blocking*: a
    FIFO put in its place between the check and the open is refused at once (run in a thread: an
    open that blocks would wait for a writer for ever)."""
    regular = _key_file(tmp_path, b"k" * 32)
    fifo = tmp_path / "swapped.key"
    os.mkfifo(fifo, 0o600)

    class SwappedAfterTheStat:  # os, whose stat() still sees the regular file that was there
        def __getattr__(self, name):
            return getattr(os, name)

        @staticmethod
        def stat(path):
            return os.stat(regular)

    monkeypatch.setattr(proto, "os", SwappedAfterTheStat())
    outcome = []

    def load():
        try:
            proto.load_key(fifo)
        except ValueError as exc:
            outcome.append(str(exc))

    thread = threading.Thread(target=load, daemon=True)
    thread.start()
    thread.join(5.0)
    if thread.is_alive():  # unblock the open with a writer, then fail
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail("load_key waited on a FIFO")
    assert outcome == [f"HIL key file {fifo}: a FIFO (named pipe), not a regular file"]


def test_emulator_needs_a_key_or_the_explicit_v1_flag(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != proto.KEY_ENV}
    p = subprocess.run(
        [*LOOPBACK_EMULATOR, "--duration", "0.1"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert p.returncode == 1 and "no key: give --key-file FILE" in p.stderr and "--insecure-v1" in p.stderr
    with EmulatorProcess("--insecure-v1") as emu:  # version 1 still works, when asked for
        link = proto.DeviceLink("127.0.0.1", emu.port, receive_timeout=0.5)
        assert link.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO).session == link.session
        link.close()
        assert "UNAUTHENTICATED" in emu.log()


@pytest.mark.slow
def test_authenticated_link_runs_against_the_emulator(key_file, key):
    with EmulatorProcess("--key-file", str(key_file)) as emu:
        link = proto.DeviceLink("127.0.0.1", emu.port, receive_timeout=0.5, retry_interval=0.0, key=key)
        link.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO)
        for k in range(1, 50):
            state = link.exchange(k * 1e-3, 1.0, 0.0, proto.FLAG_ENABLE)
            assert state.status & proto.STATUS_ENABLED
        assert link.counters.accepted == 50 and link.counters.total_rejected == 0
        link.send_final(0.05)
        link.close()
        time.sleep(0.2)  # the final command reaches the device before it is stopped
        summary = emu.stop()
    assert summary["accepted"] == 51 and summary["rejected"] == 0  # 50 commands and the final one
    assert "protocol version 2 (authenticated)" in emu.log()


def _stranger(port):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.connect(("127.0.0.1", port))
    s.settimeout(0.2)
    return s


def _answer(sock, key):
    try:
        return proto.parse(sock.recv(2048), proto.TYPE_STATE, key)
    except (socket.timeout, proto.ProtocolError):
        return None


@pytest.mark.slow
def test_a_stranger_without_the_key_cannot_take_over_after_the_watchdog(key_file, key):
    with EmulatorProcess("--key-file", str(key_file), "--watchdog-ms", "5") as emu:
        link = proto.DeviceLink("127.0.0.1", emu.port, receive_timeout=0.5, key=key)
        link.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO)
        link.exchange(1e-3, 1.0, 0.0, proto.FLAG_ENABLE)
        time.sleep(0.05)  # the adapter falls silent: the watchdog trips, the device is idle
        stranger = _stranger(emu.port)
        forged_key = os.urandom(32).hex().encode()
        for data in (
            command(None, 1, 0xBAD, u1=5.0, flags=proto.FLAG_HELLO | proto.FLAG_ENABLE),  # v1
            command(forged_key, 1, 0xBAD, u1=5.0, flags=proto.FLAG_HELLO | proto.FLAG_ENABLE),
        ):
            stranger.send(data)
            assert _answer(stranger, key) is None and _answer(stranger, None) is None  # no answer at all
        stranger.close()
        log = emu.log()
        assert "session 0x00000bad opened" not in log
        assert "bad_version" in log and "bad_mac" in log
        link.close()


def test_takeover_from_another_address_works_with_the_key(key_file, key):
    with EmulatorProcess("--key-file", str(key_file), "--watchdog-ms", "5") as emu:
        first = proto.DeviceLink("127.0.0.1", emu.port, receive_timeout=0.5, key=key)
        first.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO)
        time.sleep(0.05)
        second = proto.DeviceLink("127.0.0.1", emu.port, receive_timeout=0.5, key=key)
        assert second.local_address != first.local_address
        state = second.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO)
        assert state.session == second.session
        assert second.exchange(1e-3, 2.0, 0.0, proto.FLAG_ENABLE).status & proto.STATUS_ENABLED
        first.close()
        second.close()
        assert f"session {second.session:#010x} opened" in emu.log()


@pytest.mark.slow
def test_replayed_datagrams_are_refused(key_file, key):
    with EmulatorProcess("--key-file", str(key_file), "--watchdog-ms", "5") as emu:
        sock = _stranger(emu.port)  # an authorised adapter whose datagrams an attacker records
        session = 0x51
        hello, cmd = command(key, 1, session, flags=proto.FLAG_HELLO), command(key, 2, session, u1=3.0)
        sock.send(hello)
        assert _answer(sock, key).seq == 1
        sock.send(cmd)
        assert _answer(sock, key).seq == 2
        sock.send(cmd)  # replay within the session: duplicate sequence number
        assert _answer(sock, key) is None
        time.sleep(0.05)  # watchdog trips, the device is idle
        attacker = _stranger(emu.port)
        for data in (hello, cmd):  # the recorded session replayed from elsewhere ...
            attacker.send(data)
            assert _answer(attacker, key) is None
        sock.send(command(key, 3, session, flags=proto.FLAG_FINAL))  # the adapter closes its session
        assert _answer(sock, key).seq == 3
        sock.send(hello)  # ... and the HELLO replayed from its own address: a session id opens once
        assert _answer(sock, key) is None
        sock.close()
        attacker.close()
        time.sleep(0.1)
        summary = emu.stop()
    assert summary["accepted"] == 3 and summary["rejected_duplicate"] == 1
    assert summary["rejected_session"] == 3  # the HELLO twice (a session id seen before), the command once
    log = emu.log()
    assert log.count(f"session {session:#010x} opened") == 1
    assert "duplicate" in log and "session" in log.split(f"session {session:#010x} opened", 1)[1]


@pytest.fixture(scope="module")
def adapter_fmu(tmp_path_factory):
    from escmrac.fmus.toolchain.build import build_fmu

    return build_fmu("escmrac.fmus.slaves.escmrac_thrusttube_adapter", tmp_path_factory.mktemp("adapter"))


def _adapter_messages(adapter_fmu, port, monkeypatch, steps=1, **parameters):
    """(the last doStep's status, the log messages, fmi2Discard) of ``steps`` doSteps of 1 ms."""
    from hardening_fmu import DISCARD, OK, RawFmu

    f = RawFmu(adapter_fmu, "adapter")
    try:
        assert (f.setup(), f.enter()) == (OK, OK)
        vrs = f.vr
        import ctypes

        def set_value(name, value):
            vr = (ctypes.c_uint * 1)(vrs[name])
            if isinstance(value, str):
                val = (ctypes.c_char_p * 1)(value.encode())
                return f.fn("fmi2SetString", ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)(vr, 1, val)
            if isinstance(value, float):
                val = (ctypes.c_double * 1)(value)
                return f.fn("fmi2SetReal", ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)(vr, 1, val)
            val = (ctypes.c_int * 1)(value)
            return f.fn("fmi2SetInteger", ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)(vr, 1, val)

        assert set_value("port", port) == OK
        for name, value in parameters.items():
            assert set_value(name, value) == OK
        assert f.exit() == OK
        for k in range(steps):
            status = f.do_step(k * 1e-3, 1e-3)
        return status, [m for _, m in f.messages], DISCARD
    finally:
        f.close()


def test_adapter_without_a_key_refuses_with_a_clear_message(adapter_fmu, monkeypatch):
    monkeypatch.delenv(proto.KEY_ENV, raising=False)
    status, messages, discard = _adapter_messages(adapter_fmu, 9, monkeypatch)
    assert status == discard and any("no HIL key: set key_file" in m for m in messages), messages
    # the first step is refused with the same reason (the message the master shows)
    assert any("step refused, adapter in fault: no HIL key: set key_file" in m for m in messages), messages


def test_adapter_with_the_key_file_runs_against_the_emulator(adapter_fmu, key_file, monkeypatch):
    monkeypatch.delenv(proto.KEY_ENV, raising=False)
    with EmulatorProcess("--key-file", str(key_file)) as emu:
        status, messages, _ = _adapter_messages(adapter_fmu, emu.port, monkeypatch, key_file=str(key_file))
        assert status == 0, messages
        assert "protocol version 2" in emu.log() and "opened by" in emu.log()


@pytest.mark.parametrize(
    "bad, reason",
    [
        (
            {"x1": 0.0101},
            "measured x1 = 0.0101 m outside [position_min[1], position_max[1]] = [-0.01, 0.01] m",
        ),
        (
            {"x2": -0.0201},
            "measured x2 = -0.0201 m outside [position_min[2], position_max[2]] = [-0.02, 0.08] m",
        ),
        ({"status": proto.STATUS_ESTOP}, "device reports emergency stop (status 8)"),
        ({"status": proto.STATUS_FAULT}, "device reports fault (status 4)"),
    ],
)
def test_adapter_fault_messages_name_what_and_where_and_later_steps_repeat_them(
    adapter_fmu, monkeypatch, bad, reason
):
    # docs/hil.md: the reason is logged as an error; later steps are refused, saying why
    from hil_adapter import FakeDevice, scripted_state

    dev = FakeDevice(lambda cmd: [scripted_state(cmd, **(bad if cmd.seq >= 2 else {}))])  # seq 1: the HELLO
    try:
        status, messages, discard = _adapter_messages(
            adapter_fmu, dev.port, monkeypatch, steps=2, protocol_version=1
        )
    finally:
        dev.close()
    assert status == discard
    assert any(f"t = 0 s: {reason}; zero force commanded, run stopped" in m for m in messages), messages
    assert any(f"t = 0.001 s: step refused, adapter in fault: {reason}" in m for m in messages), messages


# key files that are no regular file: refused at once, never waited on (issue 23)


@pytest.fixture(params=["fifo", "directory", "device"])
def odd_key_file(request, tmp_path):
    """A FIFO (open() for reading would block until a writer comes), a directory, a device file."""
    if request.param == "fifo":
        path = tmp_path / "hil.key"
        os.mkfifo(path, 0o600)
        return str(path), "a FIFO (named pipe), not a regular file"
    if request.param == "directory":
        path = tmp_path / "keys"
        path.mkdir(mode=0o700)
        return str(path), "a directory, not a regular file"
    return "/dev/zero", "a character device, not a regular file"


def test_load_key_refuses_an_odd_file_within_1_s(odd_key_file):
    path, problem = odd_key_file
    start = time.monotonic()
    with pytest.raises(ValueError) as exc:
        proto.load_key(path)
    assert time.monotonic() - start < 1.0
    assert str(exc.value) == f"HIL key file {path}: {problem}"


@pytest.mark.one_case_quick
def test_emulator_refuses_an_odd_key_file_with_one_line(odd_key_file):
    path, problem = odd_key_file
    cmd = list(LOOPBACK_EMULATOR)
    start = time.monotonic()
    r = subprocess.run([*cmd, "--key-file", path], capture_output=True, text=True, timeout=30)
    took = time.monotonic() - start
    start = time.monotonic()
    subprocess.run([*cmd, "--help"], capture_output=True, timeout=30)  # the same start-up, no key file
    baseline = time.monotonic() - start
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert f"HIL key file {path}: {problem}" in r.stderr, r.stderr
    assert took < baseline + 1.0, (took, baseline)  # the key file itself costs less than a second


def test_adapter_refuses_an_odd_key_file_within_1_s(adapter_fmu, odd_key_file, monkeypatch):
    path, problem = odd_key_file
    start = time.monotonic()
    status, messages, discard = _adapter_messages(adapter_fmu, 9, monkeypatch, key_file=path)
    assert time.monotonic() - start < 1.0
    assert status == discard
    assert any(f"step refused, adapter in fault: HIL key file {path}: {problem}" in m for m in messages), (
        messages
    )


def test_adapter_under_a_wrong_key_names_the_key_file_never_the_key(
    adapter_fmu, key_file, tmp_path, monkeypatch
):
    other = proto.make_key(tmp_path / "other.key")
    with EmulatorProcess("--key-file", str(key_file)) as emu:
        status, messages, discard = _adapter_messages(
            adapter_fmu, emu.port, monkeypatch, key_file=str(other), connect_timeout=0.2
        )
        summary = emu.stop()
    assert summary["rejected_bad_mac"] >= 1, summary
    assert status == discard
    text = "\n".join(messages)
    assert "the device answered nothing valid" in text and "a wrong key looks like this" in text, text
    assert f"is the key file {other} the one the device program reads?" in text, text
    for secret in (proto.load_key(other), proto.load_key(key_file)):
        assert secret.decode() not in text
