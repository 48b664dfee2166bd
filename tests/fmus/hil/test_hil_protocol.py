"""HIL protocol v1: byte layout, validation, sequence rules, and both ends against hand-made senders.

Real UDP sockets on loopback throughout: the device end is the emulator process, the adapter end
is the ThrustTubeAdapter FMU loaded with fmpy (or its DeviceLink), the "network" a hand-made
sender that mixes garbage, truncated, replayed and wrong-version datagrams into the valid ones.
"""

from __future__ import annotations

import math
import re
import socket
import struct
import threading
import time
import zlib

import hil_adapter as scenarios
import pytest
from hil_adapter import (
    MALFORMED,
    Adapter,
    FakeDevice,
    answer,
    command,
    flipped,
    refused_at_the_first_step,
    scripted_state,
    state,
    with_version,
)
from realtime_helpers import realtime_bound

from escmrac.fmus.hil import protocol as proto
from escmrac.fmus.hil.emulator import EmulatorProcess

# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = pytest.mark.serial


# ---------------------------------------------------------------------------------------------
# layout and validation


def test_layout_matches_the_documented_tables():
    """docs/hil.md byte tables, rebuilt here field by field at their offsets."""
    c = command(
        0x01020304, t=0.25, u1=-1.5, u2=2.0, flags=proto.FLAG_ENABLE | proto.FLAG_RETRY, session=0xA0B0C0D0
    )
    assert len(c) == proto.COMMAND_SIZE == 48
    assert c[0:4] == b"TTHL" and c[4] == 1 and c[5] == proto.TYPE_COMMAND
    assert int.from_bytes(c[6:8], "little") == 48
    assert (
        int.from_bytes(c[8:12], "little") == 0xA0B0C0D0 and int.from_bytes(c[12:16], "little") == 0x01020304
    )
    assert struct.unpack("<d", c[16:24])[0] == 0.25
    assert struct.unpack("<d", c[24:32])[0] == -1.5 and struct.unpack("<d", c[32:40])[0] == 2.0
    assert int.from_bytes(c[40:44], "little") == 17
    assert int.from_bytes(c[44:48], "little") == zlib.crc32(c[:44])
    s = state(9, x1=1e-3, status=proto.STATUS_ENABLED | proto.STATUS_ESTOP, rejected=3)
    assert len(s) == proto.STATE_SIZE == 84 and s[5] == proto.TYPE_STATE
    assert [struct.unpack("<d", s[16 + 8 * i : 24 + 8 * i])[0] for i in range(7)] == [
        1.5,
        1e-3,
        2.0,
        3.0,
        4.0,
        5.0,
        6.0,
    ]
    assert int.from_bytes(s[72:76], "little") == 40 and int.from_bytes(s[76:80], "little") == 3
    assert int.from_bytes(s[80:84], "little") == zlib.crc32(s[:80])
    # the checksum is the standard CRC-32 (IEEE 802.3): check value of "123456789"
    assert zlib.crc32(b"123456789") == 0xCBF43926


def test_round_trip_is_exact():
    c = proto.parse(command(5, t=1e-3 * 7, u1=math.pi, u2=-1e-300, flags=3), proto.TYPE_COMMAND)
    assert (c.session, c.seq, c.t, c.u1, c.u2, c.flags) == (7, 5, 7e-3, math.pi, -1e-300, 3)
    s = proto.parse(state(6, x1=-2.5e-7, status=0x41, rejected=12), proto.TYPE_STATE)
    assert (s.seq, s.device_time, s.values(), s.status, s.rejected) == (
        6,
        1.5,
        (-2.5e-7, 2.0, 3.0, 4.0, 5.0, 6.0),
        0x41,
        12,
    )


@pytest.mark.parametrize("data, reason", MALFORMED)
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


# ---------------------------------------------------------------------------------------------
# the protocol's numbers and the validation order at its edges (mutation testing, issue 25)


def test_the_protocol_numbers_are_the_documented_ones():
    """docs/hil.md, typed in: type bytes, flags, the device's and the adapter's status bits, sizes."""
    assert (proto.MAGIC, proto.VERSION, proto.VERSION_AUTH, proto.TAG_SIZE) == (b"TTHL", 1, 2, 16)
    assert (proto.TYPE_COMMAND, proto.TYPE_STATE, proto.DEFAULT_PORT) == (1, 2, 50210)
    sizes = (proto.COMMAND_SIZE, proto.STATE_SIZE, proto.COMMAND_SIZE_V2, proto.STATE_SIZE_V2)
    assert sizes == (48, 84, 60, 96)
    flags = ("ENABLE", "HELLO", "FAULT", "FINAL", "RETRY")
    assert [getattr(proto, f"FLAG_{f}") for f in flags] == [1, 2, 4, 8, 16]
    device = ("LIMIT_1", "LIMIT_2", "FAULT", "ESTOP", "WATCHDOG", "ENABLED", "DEVICE_CLAMPED")
    assert [getattr(proto, f"STATUS_{b}") for b in device] == [1, 2, 4, 8, 16, 32, 64]
    adapter = ("LINK_LOST", "FORCE_CLAMPED", "POSITION_LIMIT", "DEVICE_FAULT", "BAD_INPUT")
    assert [getattr(proto, f"ADAPTER_{b}") for b in adapter] == [256, 512, 1024, 2048, 4096]
    # the bits that stop the run (docs/hil.md "Safety behaviour"); a clamp (512) does not
    assert proto.ADAPTER_FAULT_MASK == 256 + 1024 + 2048 + 4096
    assert state(3)[5] == 2 and command(3)[5] == 1  # the type byte on the wire


@pytest.mark.parametrize(
    "data, reason",
    [
        (with_version(command(1), 9)[:16], "bad_version"),  # a whole header: the version is checked first
        (b"\xff" * 15, "bad_magic"),  # shorter than a header, not starting like the magic
        (b"TTHL\x01", "truncated"),  # shorter than a header, starting like it
    ],
)
def test_a_datagram_of_a_header_or_less_is_judged_in_the_documented_order(data, reason):
    with pytest.raises(proto.ProtocolError) as err:
        proto.parse(data, proto.TYPE_COMMAND)
    assert err.value.reason == reason


def _resized(data: bytes, size: int, ptype: int) -> bytes:
    """``data``'s header with type byte ``ptype`` and length field ``size``, padded to it, CRC valid."""
    body = bytearray(data[:16]) + bytes(size - 20)
    body[5], body[6:8] = ptype, size.to_bytes(2, "little")
    return bytes(body) + zlib.crc32(bytes(body)).to_bytes(4, "little")


def test_a_consistent_length_of_the_wrong_size_is_bad_length_and_an_unknown_type_bad_type():
    # the length field agrees with the datagram's size, but that is not the size of its type
    # (bad_length), or the type is neither 1 nor 2 (bad_type): docs/hil.md's validation order
    for data, expected, reason in (
        (_resized(command(1), 84, 1), proto.TYPE_COMMAND, "bad_length"),  # a command of state size
        (_resized(state(1), 48, 2), proto.TYPE_STATE, "bad_length"),  # a state of command size
        (_resized(command(1), 48, 3), proto.TYPE_COMMAND, "bad_type"),
        (_resized(command(1), 84, 0), proto.TYPE_STATE, "bad_type"),
    ):
        with pytest.raises(proto.ProtocolError) as err:
            proto.parse(data, expected)
        assert err.value.reason == reason, (data[5], len(data))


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


def test_device_filter_opens_on_no_session_whatever_the_watchdog_and_reopens_an_id_only_in_version_1():
    """docs/hil.md: a HELLO opens a session while the device is idle — no session, or its watchdog
    tripped; a version-2 device (``refuse_seen_sessions``) opens each session id once, version 1
    (the default) again after the session closed."""
    hello = lambda session, seq=1: proto.Command(session, seq, 0.0, 0, 0, proto.FLAG_HELLO)  # noqa: E731
    peer = ("127.0.0.1", 1000)
    for v2, reopened in ((False, None), (True, "session")):
        f = proto.CommandFilter(refuse_seen_sessions=True) if v2 else proto.CommandFilter()
        assert f.check(hello(7), peer, idle=False) is None  # no session: idle, watchdog or not
        f.close()
        assert f.check(proto.Command(7, 2, 1e-3, 0, 0, proto.FLAG_ENABLE), peer, idle=False) == "session"
        assert f.check(hello(7, seq=5), peer, idle=False) == reopened, v2
        # version 1: 7 is open again, the device busy; version 2: still no session
        assert f.check(hello(8), peer, idle=False) == (None if v2 else "session")


def test_counters_start_at_zero_and_count_each_reason():
    reasons = "truncated bad_magic bad_version bad_length bad_checksum bad_type non_finite bad_mac"
    reasons = (reasons + " session duplicate out_of_order stale").split()  # docs/hil.md's reasons
    c = proto.Counters()
    assert c.as_dict() == {"accepted": 0, "rejected": 0, "retries": 0, "gaps": 0} | {
        f"rejected_{r}": 0 for r in reasons
    }
    for r in ("stale", "bad_mac", "stale"):
        c.reject(r)
    assert c.total_rejected == 3 and (c.rejected["stale"], c.rejected["bad_mac"]) == (2, 1)


# ---------------------------------------------------------------------------------------------
# the adapter end (DeviceLink) against a hand-made device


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
    # the retry 50 ms after the first command: only a longer stall of the machine sends a second one
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.5, retry_interval=0.05, session=7)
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


@pytest.mark.realtime
def test_link_times_out_no_later_than_its_timeout():
    dev = FakeDevice(lambda cmd: [])
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.03, retry_interval=0.005)
    try:
        t0 = time.monotonic()
        with pytest.raises(proto.LinkLost, match="within 30 ms"):
            link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        waited = time.monotonic() - t0
        assert 0.03 <= waited, waited
        realtime_bound(waited, 0.03 + 0.05, "exchange() with receive_timeout 30 ms waited")
        # retry_interval 5 ms within 30 ms: at most 5 retries (fewer when the thread is starved)
        assert 1 <= link.counters.retries <= 5
    finally:
        link.close()
        dev.close()  # joins the device thread and drains its socket: the last retry may still be there
    assert len(dev.commands) == link.counters.retries + 1


# ---------------------------------------------------------------------------------------------
# the adapter end's link alone: its parameters, its rules and its ways of giving up (issue 25)


def _free_port() -> int:
    """A loopback UDP port nothing listens on (bound, then closed): the kernel answers "port unreachable"."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return port


def test_link_defaults_are_the_documented_ones():
    # docs/hil.md: the emulator's port 50210 on loopback, receive_timeout 20 ms, retry_interval 2 ms,
    # any local port, a random session id (never 0); rtt NaN before the first exchange (hil_link.h)
    links = [proto.DeviceLink(), proto.DeviceLink()]  # nothing is sent: no device needed
    try:
        a, b = links
        assert a.address == ("127.0.0.1", 50210) and a.key is None
        assert (a.receive_timeout, a.retry_interval) == (0.02, 0.002)
        assert a.local_address == a.sock.getsockname() and a.local_address[0] == "127.0.0.1"
        assert a.local_address[1] != b.local_address[1]  # each its own ephemeral port
        assert 0 < a.session < 2**32 and a.session != b.session
        assert (a.seq, a.refused, a.counters.accepted, a.counters.total_rejected) == (0, 0, 0, 0)
        assert math.isnan(a.last_rtt)
    finally:
        for link in links:
            link.close()


@pytest.mark.parametrize(
    "arguments",
    [
        {"receive_timeout": 0.0},
        {"receive_timeout": -0.01},
        {"receive_timeout": math.nan},
        {"port": -1},
        {"port": 65536},
        {"local_port": -1},
        {"local_port": 65536},
    ],
)
def test_link_refuses_a_timeout_that_is_not_positive_and_ports_outside_0_to_65535(arguments):
    with pytest.raises(ValueError, match="receive_timeout must be > 0 s|port numbers must be 0..65535"):
        proto.DeviceLink(**arguments)


def test_link_accepts_the_edges_of_its_ranges():
    # ports 0 and 65535 (device and local), a receive timeout just above zero
    free = _free_port()
    for arguments in ({"port": 0, "local_port": free}, {"port": 65535, "receive_timeout": 1e-6}):
        link = proto.DeviceLink(**arguments)
        try:
            assert link.address[1] == arguments["port"]
        finally:
            link.close()
    link = proto.DeviceLink(local_port=65535)
    try:
        assert link.local_address[1] == 65535
    finally:
        link.close()


def test_link_to_a_device_beyond_loopback_is_not_bound_to_loopback():
    """A device on the network (docs/hil.md "Running against the real device"): the link's socket
    must be able to send there, so it is not bound to 127.0.0.1 (nothing is sent here)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(("203.0.113.1", 9))  # TEST-NET-3: needs only a route, sends nothing
        own = probe.getsockname()[0]
    except OSError:
        pytest.skip("no route off loopback on this machine")
    finally:
        probe.close()
    link = proto.DeviceLink("203.0.113.1", 9)
    try:
        assert link.local_address[0] == own != "127.0.0.1"
    finally:
        link.close()


def test_link_rejects_other_sessions_repeats_and_numbers_never_sent_and_counts_each():
    """docs/hil.md, sequence rules of the adapter: another session id is ``session``, the accepted
    state again ``duplicate``, a number beyond the last sent or below the last accepted
    ``out_of_order``; the right answer after them is still taken."""
    sent = {}

    def script(cmd):
        sent[cmd.seq] = answer(cmd)
        if cmd.seq == 2:  # another session, a number not sent yet, then the answer
            return [answer(cmd, session=cmd.session ^ 1, x1=1.0), answer(cmd, seq=3, x1=1.0), sent[2]]
        if cmd.seq == 3:  # the state accepted last step, an older one, then the answer
            return [sent[2], sent[1], sent[3]]
        return [sent[cmd.seq]]

    dev = FakeDevice(script)
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.5, retry_interval=0.4, session=7)
    try:
        assert link.exchange(0.0, 0, 0, proto.FLAG_HELLO).seq == 1
        s = link.exchange(1e-3, 1.0, 0, proto.FLAG_ENABLE)
        assert (s.seq, s.session, s.x1) == (2, 7, 2e-6)
        assert link.exchange(2e-3, 1.0, 0, proto.FLAG_ENABLE).seq == 3
        rejected = {k: v for k, v in link.counters.rejected.items() if v}
        assert rejected == {"session": 1, "out_of_order": 2, "duplicate": 1}
        assert link.counters.accepted == 3 and link.counters.retries == 0
        assert 0 < link.last_rtt < 0.5
    finally:
        link.close()
        dev.close()


def test_link_with_retry_interval_zero_never_retries():
    # docs/hil.md: the adapter's retry_interval 0 means no retries; a late answer is still taken
    dev = FakeDevice(lambda cmd: [0.05, answer(cmd)])
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.4, retry_interval=0.0, session=7)
    try:
        assert link.exchange(0.0, 0, 0, proto.FLAG_HELLO).seq == 1
        assert link.counters.retries == 0 and link.seq == 1
    finally:
        link.close()
        dev.close()
    assert [c.seq for c in dev.commands] == [1]


def test_link_gives_up_at_its_timeout_on_a_device_that_answers_only_garbage():
    """ "A step never waits longer than receive_timeout": also after a datagram that was not a state.
    (Run in a thread: a link that blocks on its socket would hang the test.)"""
    dev = FakeDevice(lambda cmd: [b"noise"])
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.05, retry_interval=0.0, session=7)
    outcome = []

    def run():
        try:
            link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        except proto.LinkLost as exc:
            outcome.append(str(exc))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(5.0)
    try:
        assert not thread.is_alive(), "exchange() still waiting 5 s after its 50 ms timeout"
        assert outcome == [f"no valid state from 127.0.0.1:{dev.port} within 50 ms (last sequence number 1)"]
        assert link.counters.rejected["bad_magic"] == 1
    finally:
        link.close()
        dev.close()


def test_link_counts_port_unreachable_and_gives_up_at_once_unless_told_to_wait():
    """docs/hil.md: "port unreachable" (nothing listens) is a lost link at once; while connecting
    (refused_is_lost false) the link waits its timeout and says how many such answers it got."""
    port = _free_port()
    link = proto.DeviceLink("127.0.0.1", port, receive_timeout=0.1, retry_interval=0.0, session=7)
    try:
        # on loopback the ICMP answer is there before send() returns: each next send reports it
        for n in range(4):
            assert link.send(n * 1e-3, 0.0, 0.0, 0) == n + 1
        assert link.refused == 2  # the 2nd and the 4th send found the 1st's and the 3rd's answer
        t0 = time.monotonic()
        with pytest.raises(proto.LinkLost) as lost:
            link.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO)
        took = 1e3 * (time.monotonic() - t0)
        message = str(lost.value)
        head, ms, tail = re.fullmatch(
            r"(nothing listening at 127\.0\.0\.1:(\d+) any more \(ICMP port unreachable )([0-9.]+)"
            r"( ms after sequence number 5\): the device program has stopped)",
            message,
        ).group(1, 3, 4)
        assert f":{port} " in head and 0 <= float(ms) <= took + 0.05, (message, took)
        with pytest.raises(proto.LinkLost) as lost:
            link.exchange(1e-3, 0.0, 0.0, proto.FLAG_HELLO, refused_is_lost=False)
        assert str(lost.value) == (
            f"no valid state from 127.0.0.1:{port} within 100 ms (last sequence number 6; "
            f"nothing listening there: 4 ICMP port unreachable)"
        )
        assert link.refused == 4  # one more answer per exchange (no retries)
    finally:
        link.close()


def test_send_final_commands_zero_force_and_closes_the_session_without_waiting():
    dev = FakeDevice(lambda cmd: [answer(cmd)])
    link = proto.DeviceLink("127.0.0.1", dev.port, receive_timeout=0.5, session=7)
    try:
        link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        link.send_final(2e-3, proto.FLAG_FAULT)
        link.send_final(3e-3)
        assert link.seq == 3 and link.counters.accepted == 1  # nothing awaited
    finally:
        link.close()
        time.sleep(0.05)
        dev.close()
    assert [(c.seq, c.t, c.u1, c.u2, c.flags) for c in dev.commands[1:]] == [
        (2, 2e-3, 0.0, 0.0, 8 | 4),  # FINAL | FAULT
        (3, 3e-3, 0.0, 0.0, 8),
    ]


# ---------------------------------------------------------------------------------------------
# the adapter FMU against a hand-made device that mixes bad datagrams into every answer

ADAPTER = "escmrac.fmus.slaves.escmrac_thrusttube_adapter"


@pytest.fixture(scope="module")
def adapter_fmu(tmp_path_factory):
    from escmrac.fmus.toolchain.build import build_fmu

    return build_fmu(ADAPTER, tmp_path_factory.mktemp("adapter"))


def test_adapter_fmu_validates_and_declares_end_of_step_outputs(adapter_fmu):
    scenarios.adapter_fmu_validates_and_declares_end_of_step_outputs(adapter_fmu)


def test_adapter_fmu_declares_the_documented_defaults_and_ports(adapter_fmu):
    # docs/hil.md, typed in: force_limit 10 N, receive_timeout 20 ms, retry_interval 2 ms,
    # connect_timeout 1 s, position limits [-10, 10] mm (normal) and [-20, 80] mm (parallel),
    # the emulator's default port 50210 on loopback, any local port; protocol v2, the key file
    # from $ESCMRAC_HIL_KEY_FILE when the parameter is empty
    from fmpy import read_model_description

    md = read_model_description(str(adapter_fmu))
    start = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    unit = {v.name: v.unit for v in md.modelVariables if v.type == "Real"}
    assert start["key_file"] in ("", None)
    assert {k: float(v) for k, v in start.items() if k not in ("address", "key_file")} == {
        "port": 50210.0,
        "local_port": 0.0,
        "protocol_version": 2.0,
        "receive_timeout": 0.02,
        "retry_interval": 0.002,
        "connect_timeout": 1.0,
        "force_limit[1]": 10.0,
        "force_limit[2]": 10.0,
        "position_min[1]": -0.01,
        "position_max[1]": 0.01,
        "position_min[2]": -0.02,
        "position_max[2]": 0.08,
    }
    assert start["address"] == "127.0.0.1"
    assert md.coSimulation.canHandleVariableCommunicationStepSize is True
    assert md.coSimulation.canGetAndSetFMUstate is False and md.coSimulation.canSerializeFMUstate is False
    inputs = {v.name: float(v.start) for v in md.modelVariables if v.causality == "input"}
    assert inputs == {"u1": 0.0, "u2": 0.0}  # before any command: zero force
    assert md.coSimulation.modelIdentifier == "ThrustTubeAdapter"
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert outputs == [
        "x1",
        "v1",
        "x2",
        "v2",
        "f1",
        "f2",
        "status",
        "rejected",
        "rejected_malformed",
        "rejected_version",
        "rejected_sequence",
        "retries",
        "device_rejected",
        "rtt",
    ]
    assert {
        n: unit[n]
        for n in (
            "u1",
            "u2",
            "x1",
            "v1",
            "x2",
            "v2",
            "f1",
            "f2",
            "rtt",
            "receive_timeout",
            "retry_interval",
            "connect_timeout",
            "force_limit[1]",
            "position_min[2]",
        )
    } == {
        "u1": "N",
        "u2": "N",
        "x1": "m",
        "v1": "m/s",
        "x2": "m",
        "v2": "m/s",
        "f1": "N",
        "f2": "N",
        "rtt": "s",
        "receive_timeout": "s",
        "retry_interval": "s",
        "connect_timeout": "s",
        "force_limit[1]": "N",
        "position_min[2]": "m",
    }
    types = {v.name: v.type for v in md.modelVariables}
    assert all(types[n] == "Integer" for n in outputs[6:13]) and types["rtt"] == "Real"


def test_adapter_fmu_acts_only_on_valid_states(adapter_fmu):
    scenarios.adapter_fmu_acts_only_on_valid_states(adapter_fmu)


@pytest.mark.realtime
def test_adapter_fmu_faults_on_device_estop_and_on_silence(adapter_fmu):
    scenarios.adapter_fmu_faults_on_device_estop_and_on_silence(adapter_fmu)


FAULT_AT = 4  # the step (k) at which the scripted device (or the input) turns bad


def bad_from(k, **bad):
    """Script: good states for steps before k (HELLO is seq 1, step k is seq k + 2), then ``bad``."""
    return lambda cmd: [scripted_state(cmd, **(bad if cmd.seq >= k + 2 else {}))]


SAFETY_FAULTS = {  # case: (device script, u at the faulting step, adapter bit, device bit in status)
    "limit switch 1": (
        bad_from(FAULT_AT, status=proto.STATUS_ENABLED | proto.STATUS_LIMIT_1),
        0.5,
        proto.ADAPTER_POSITION_LIMIT,
        proto.STATUS_LIMIT_1,
    ),
    "limit switch 2": (
        bad_from(FAULT_AT, status=proto.STATUS_ENABLED | proto.STATUS_LIMIT_2),
        0.5,
        proto.ADAPTER_POSITION_LIMIT,
        proto.STATUS_LIMIT_2,
    ),
    "x1 above position_max[1]": (bad_from(FAULT_AT, x1=0.0101), 0.5, proto.ADAPTER_POSITION_LIMIT, 0),
    "x1 below position_min[1]": (bad_from(FAULT_AT, x1=-0.0101), 0.5, proto.ADAPTER_POSITION_LIMIT, 0),
    "x2 above position_max[2]": (bad_from(FAULT_AT, x2=0.0801), 0.5, proto.ADAPTER_POSITION_LIMIT, 0),
    "x2 below position_min[2]": (bad_from(FAULT_AT, x2=-0.0201), 0.5, proto.ADAPTER_POSITION_LIMIT, 0),
    "device fault": (
        bad_from(FAULT_AT, status=proto.STATUS_FAULT),
        0.5,
        proto.ADAPTER_DEVICE_FAULT,
        proto.STATUS_FAULT,
    ),
    "NaN u": (bad_from(10**6), math.nan, proto.ADAPTER_BAD_INPUT, 0),
    "inf u": (bad_from(10**6), -math.inf, proto.ADAPTER_BAD_INPUT, 0),
}


@pytest.mark.parametrize("case", list(SAFETY_FAULTS))
def test_adapter_fmu_safety_faults_discard_set_the_bit_and_command_zero_force(adapter_fmu, case):
    # docs: "a device limit switch, a device fault, a measured position outside [position_min,
    # position_max], a non-finite u: a zero-force FAULT command is sent, the status gets the fault
    # bits, the step returns fmi2Discard; later steps are refused". Default envelope: x1 in
    # [-0.01, 0.01] m, x2 in [-0.02, 0.08] m; the good states sit inside it.
    script, bad_u, adapter_bit, device_bit = SAFETY_FAULTS[case]
    dev = FakeDevice(script)
    fmu = Adapter(adapter_fmu, port=dev.port, receive_timeout=0.5, retry_interval=0.0)
    try:
        fmu.fmu.exitInitializationMode()
        for k in range(FAULT_AT):
            fmu.set(u1=0.5, u2=-0.25)
            assert fmu.step(k * 1e-3) == 0, (case, k)
            assert fmu.get("status") & proto.ADAPTER_FAULT_MASK == 0
        fmu.set(u1=bad_u if case.endswith(" u") else 0.5, u2=-0.25)
        assert fmu.step(FAULT_AT * 1e-3) == 2  # fmi2Discard
        status = fmu.get("status")
        assert status & proto.ADAPTER_FAULT_MASK == adapter_bit, (case, status)
        assert status & device_bit == device_bit
        fmu.set(u1=0.5, u2=-0.25)
        assert fmu.step((FAULT_AT + 1) * 1e-3) == 2  # refused from now on
    finally:
        fmu.close(terminate=True)
        dev.close()
    enabled = [c for c in dev.commands if c.flags & proto.FLAG_ENABLE]
    # never a non-finite or non-zero force after the fault: the bad u never reached the device
    assert [c.u1 for c in enabled] == [0.5] * (FAULT_AT + (0 if case.endswith(" u") else 1))
    faulted = [c for c in dev.commands if c.flags & proto.FLAG_FAULT]
    assert faulted and faulted[0].t == FAULT_AT * 1e-3  # in the failing step itself
    after = dev.commands[dev.commands.index(faulted[0]) :]
    assert all(c.u1 == c.u2 == 0.0 and not c.flags & proto.FLAG_ENABLE for c in after)
    assert after[-1].flags == proto.FLAG_FINAL | proto.FLAG_FAULT  # terminate closes the session


def test_adapter_fmu_clamps_only_beyond_the_force_limit(adapter_fmu):
    # "u is clamped to ±force_limit[i] (status bit 512)": a force exactly at the limit is not clamped
    dev = FakeDevice(lambda cmd: [scripted_state(cmd)])
    fmu = Adapter(
        adapter_fmu, port=dev.port, receive_timeout=0.5, retry_interval=0.0, **{"force_limit[2]": 2.0}
    )
    try:
        fmu.fmu.exitInitializationMode()
        clamped = []
        for k, u2 in enumerate((2.0, -2.0, 2.0000001, -2.5)):
            fmu.set(u1=0.0, u2=u2)
            assert fmu.step(k * 1e-3) == 0
            clamped.append(bool(fmu.get("status") & proto.ADAPTER_FORCE_CLAMPED))
    finally:
        fmu.close()
        dev.close()
    assert clamped == [False, False, True, True]
    assert [c.u2 for c in dev.commands if c.flags & proto.FLAG_ENABLE] == [2.0, -2.0, 2.0, -2.0]


def test_adapter_fmu_freed_without_terminate_sends_final(adapter_fmu):
    dev = FakeDevice(lambda cmd: [scripted_state(cmd)])
    fmu = Adapter(adapter_fmu, port=dev.port, receive_timeout=0.5, retry_interval=0.0)
    try:
        fmu.fmu.exitInitializationMode()
        for k in range(3):
            fmu.set(u1=1.0, u2=1.0)
            assert fmu.step(k * 1e-3) == 0
    finally:
        fmu.close(terminate=False)  # fmi2FreeInstance only, as after a failed run
        time.sleep(0.05)
        dev.close()
    final = dev.commands[-1]
    assert final.flags & proto.FLAG_FINAL and final.u1 == final.u2 == 0.0, dev.commands[-2:]
    assert sum(1 for c in dev.commands if c.flags & proto.FLAG_FINAL) == 1


@pytest.mark.realtime
def test_adapter_fmu_reports_a_missing_device_at_initialization(adapter_fmu):
    scenarios.adapter_fmu_reports_a_missing_device_at_initialization(adapter_fmu)


def test_adapter_fmu_retries_and_reports_them(adapter_fmu):
    def script(cmd):  # the first step's first command goes unanswered: its retry is answered
        return [] if cmd.seq == 2 else [answer(cmd)]

    dev = FakeDevice(script)
    fmu = Adapter(
        adapter_fmu, port=dev.port, receive_timeout=0.5, retry_interval=0.05
    )  # one retry, even on a busy machine
    try:
        fmu.fmu.exitInitializationMode()
        assert fmu.get("retries") == 0
        for k in range(3):
            assert fmu.step(k * 1e-3) == 0
            assert fmu.get("retries") == 1 and fmu.get("x1") == (3 if k == 0 else k + 3) * 1e-6
    finally:
        fmu.close()
        dev.close()


def test_adapter_fmu_new_parameters_close_the_old_session_first(adapter_fmu):
    # reading an output in Initialization Mode connects (HELLO); a parameter set after that
    # reconnects: the old session must get FINAL (zero force, closed) before the new HELLO,
    # or a real device would keep it open and refuse the new one
    dev = FakeDevice(lambda cmd: [answer(cmd)])
    fmu = Adapter(adapter_fmu, port=dev.port, receive_timeout=0.5, retry_interval=0.0)
    try:
        assert fmu.get("x1") == 1e-6
        fmu.fmu.setReal([fmu.vr["receive_timeout"][0]], [0.4])
        assert fmu.get("x1") == 1e-6  # the new session's HELLO answered (seq 1 again)
        fmu.fmu.exitInitializationMode()
    finally:
        fmu.close()
        dev.close()
    flags = [(c.session, c.flags) for c in dev.commands[:3]]
    assert flags[0][1] == proto.FLAG_HELLO and flags[1] == (flags[0][0], proto.FLAG_FINAL)
    assert flags[2][1] == proto.FLAG_HELLO and flags[2][0] != flags[0][0]


def test_adapter_fmu_waits_for_a_device_program_that_is_still_starting(adapter_fmu):
    # while connecting, "port unreachable" means the program is not up yet: keep trying until
    # connect_timeout (docs/hil.md), do not give up at the first ICMP answer
    port = _free_port()
    started = {}

    def late_device():
        time.sleep(0.3)
        dev = FakeDevice(lambda cmd: [answer(cmd)], port=port)
        started["dev"] = dev

    thread = threading.Thread(target=late_device)
    thread.start()
    fmu = Adapter(adapter_fmu, port=port, connect_timeout=3.0, retry_interval=0.02)
    try:
        assert fmu.get("status") == proto.STATUS_ENABLED, fmu.get("status")
    finally:
        fmu.close()
        thread.join()
        started["dev"].close()


@pytest.mark.parametrize(
    "parameters",
    [
        {"receive_timeout": 0.0},
        {"connect_timeout": -1.0},
        {"position_min[2]": 1.0},
        {"position_min[1]": 0.01},
        {"position_max[2]": math.inf},
        {"position_min[1]": -math.inf},
        {"force_limit[1]": -1.0},
        {"force_limit[2]": math.inf},
        {"port": 65536},
        {"local_port": -1},
    ],
)
def test_adapter_fmu_refuses_each_bad_parameter_alone(adapter_fmu, parameters):
    refused_at_the_first_step(adapter_fmu, parameters)


def test_adapter_fmu_refuses_bad_parameters_at_the_first_step(adapter_fmu):
    # (also run on the native adapter by tests/fmus/hil/test_native_adapter_fmu.py)
    scenarios.adapter_fmu_refuses_bad_parameters_at_the_first_step(adapter_fmu)


def test_adapter_fmu_accepts_the_edges_of_its_parameter_ranges_and_envelope(adapter_fmu):
    # a zero force limit, the highest port, and measured positions exactly on the envelope's edges
    # ("outside [position_min, position_max]" faults: the closed interval is safe)
    edges = [(0.01, 0.0), (-0.01, 0.0), (0.0, 0.08), (0.0, -0.02)]
    seen = []

    def script(cmd):
        seen.append(cmd)
        x1, x2 = edges[(cmd.seq - 2) % 4] if cmd.seq > 1 else (0.0, 0.0)
        return [
            proto.pack_state(
                proto.State(cmd.session, cmd.seq, cmd.t, x1, 0.0, x2, 0.0, 0.0, 0.0, proto.STATUS_ENABLED, 7)
            )
        ]

    dev = FakeDevice(script)
    fmu = Adapter(
        adapter_fmu, port=dev.port, receive_timeout=0.5, retry_interval=0.0, **{"force_limit[1]": 0.0}
    )
    try:
        fmu.fmu.exitInitializationMode()
        for k in range(4):
            fmu.set(u1=1.0, u2=0.5)
            assert fmu.step(k * 1e-3) == 0, (k, fmu.get("status"))
            assert fmu.get("status") == proto.STATUS_ENABLED | proto.ADAPTER_FORCE_CLAMPED
            assert fmu.get("device_rejected") == 7  # the device's own count, passed through
    finally:
        fmu.close()
        dev.close()
    assert [c.u1 for c in seen[1:5]] == [0.0] * 4 and [c.u2 for c in seen[1:5]] == [0.5] * 4
    bad = Adapter(adapter_fmu, port=65535, connect_timeout=0.05)  # in range: no device there, not bad input
    try:
        assert bad.get("status") == proto.ADAPTER_LINK_LOST
    finally:
        bad.close(terminate=False)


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
    # a 2 s watchdog: the session stays active however long this (loaded) machine stalls between
    # datagrams, so the intruder is refused for the session rule alone and a force, once applied,
    # stays applied until the next accepted command
    with EmulatorProcess("--watchdog-ms", "2000") as emu:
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
            # while the session is active another one cannot open
            assert (
                exchange(
                    intruder,
                    command(1, flags=proto.FLAG_HELLO | proto.FLAG_ENABLE, u1=5.0, session=99),
                    timeout=0.02,
                )
                is None
            )
            bad = [
                b"\xff" * 7,
                b"",
                b"hello world" * 5,  # garbage
                push[:30],
                push[:47],  # truncated
                with_version(command(9, t=9.0, u1=5.0), 2),  # wrong version, valid checksum
                flipped(command(9, t=9.0, u1=5.0), 25),  # corrupted
                state(9),
            ]  # wrong type
            replays = [push, command(4, t=3e-3, u1=5.0)]  # out of order, duplicate
            for data in bad + replays:
                assert exchange(sock, data, timeout=0.02) is None  # no answer: dropped
            s = exchange(sock, command(5, t=4e-3, u1=0.0))
            assert s is not None and s.seq == 5
            assert s.rejected == len(bad) + len(replays) + 1  # the device reports its count too
            # a replayed or forged 5 N would have acted for >= 20 ms (one answer timeout): +0.03 m/s
            # at least (m = 1 kg, b = 3 N s/m); at zero force the axis only slows down
            assert s.v1 < v0 + 5e-3, (v0, s.v1)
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
