"""The native HIL protocol (versions 1 and 2) and link (fmus/native/src/hil_protocol.c, hil_link.c)
against the Python reference (fmus/hil/protocol.py): byte-identical datagrams, the same rejection
reasons, and the link's retry/stale/timeout rules over real loopback UDP (hand-made device)."""

from __future__ import annotations

import ctypes
import hashlib
import hmac
import os
import math
import random
import socket
import time

import hil_adapter as reference
import pytest
from hil_adapter import MALFORMED, FakeDevice, answer
from native_core_harness import (
    REASONS,
    HilCommand,
    HilState,
    LinkLost,
    NativeLink,
    c_compiler,
    c_hmac,
    c_load_key,
    load_hil,
)
from realtime_helpers import realtime_bound

from escmrac.fmus.hil import protocol as proto

# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = [
    pytest.mark.skipif(c_compiler() is None, reason="no C compiler (cc) and no ziglang package"),
    pytest.mark.serial,
]


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return load_hil(tmp_path_factory.mktemp("hil"))


def test_reasons_are_the_reference_reasons(lib):
    assert REASONS == proto.REASONS
    assert [lib.hil_reason_name(i).decode() for i in range(len(REASONS))] == list(proto.REASONS)


def test_crc_and_packing_are_byte_identical(lib):
    assert lib.hil_crc32(b"123456789", 9) == 0xCBF43926
    rng = random.Random(3)
    for _ in range(200):
        c = proto.Command(
            rng.getrandbits(32),
            rng.getrandbits(32),
            rng.uniform(-1e3, 1e3),
            rng.gauss(0, 1e6),
            rng.choice([0.0, -0.0, 1e-300, math.pi]),
            rng.getrandbits(32),
        )
        out = (ctypes.c_ubyte * proto.COMMAND_SIZE)()
        lib.hil_pack_command(ctypes.byref(HilCommand(c.session, c.seq, c.t, c.u1, c.u2, c.flags)), out)
        assert bytes(out) == proto.pack_command(c)
        s = proto.State(
            rng.getrandbits(32),
            rng.getrandbits(32),
            *[rng.gauss(0, 1) for _ in range(7)],
            rng.getrandbits(32),
            rng.getrandbits(32),
        )
        out = (ctypes.c_ubyte * proto.STATE_SIZE)()
        lib.hil_pack_state(
            ctypes.byref(HilState(s.session, s.seq, s.device_time, *s.values(), s.status, s.rejected)), out
        )
        assert bytes(out) == proto.pack_state(s)
        parsed = HilState()
        assert lib.hil_parse(bytes(out), len(out), proto.TYPE_STATE, None, ctypes.byref(parsed)) == -1
        assert (parsed.seq, parsed.x1, parsed.f2, parsed.status) == (s.seq, s.x1, s.f2, s.status)


def c_reason(lib, data, expected):
    r = lib.hil_parse(data, len(data), expected, ctypes.byref(HilCommand()), ctypes.byref(HilState()))
    return None if r == -1 else REASONS[r]


@pytest.mark.parametrize("data, reason", MALFORMED)  # the reference's table (test_hil_protocol.py)
def test_malformed_datagrams_get_the_reference_reason(lib, data, reason):
    assert c_reason(lib, data, proto.TYPE_COMMAND) == reason


def test_every_corruption_gets_the_reference_verdict(lib):
    """Random truncations, bit flips and length fields: C and Python agree on each one."""
    rng = random.Random(5)
    good = [reference.command(7, t=1e-3, u1=0.5), reference.state(7)]
    for _ in range(3000):
        d = bytearray(rng.choice(good))
        op = rng.randrange(4)
        if op == 0:
            d = d[: rng.randrange(len(d) + 1)]
        elif op == 1 and d:
            d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
        elif op == 2:
            d[6:8] = rng.choice([48, 84, 0, 65535, len(d) + 1]).to_bytes(2, "little")
        else:
            d += bytes(rng.randrange(5))
        for expected in (proto.TYPE_COMMAND, proto.TYPE_STATE):
            try:
                proto.parse(bytes(d), expected)
                want = None
            except proto.ProtocolError as exc:
                want = exc.reason
            assert c_reason(lib, bytes(d), expected) == want, (bytes(d), expected)


def test_link_retries_accepts_any_answer_of_the_step_and_rejects_stale_ones(lib):
    """The reference's scenario (test_hil_protocol) with the C link."""
    held = []

    def script(cmd):
        if cmd.t == 0.0:
            return [answer(cmd)]
        if cmd.t == 1e-3:
            if not cmd.flags & proto.FLAG_RETRY:
                held.append(answer(cmd))
                return []
            late = held.pop()
            held.append(answer(cmd))
            return [late]
        return [held.pop(), answer(cmd)]

    dev = FakeDevice(script)
    # the retry 50 ms after the first command: only a longer stall of the machine sends a second one
    link = NativeLink(lib, port=dev.port, receive_timeout=0.5, retry_interval=0.05, session=7)
    try:
        link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        s1 = link.exchange(1e-3, 1.0, 0, proto.FLAG_ENABLE)
        assert s1.seq == 2 and link.counters["retries"] == 1
        s2 = link.exchange(2e-3, 1.0, 0, proto.FLAG_ENABLE)
        assert s2.seq == 4 and link.counters["stale"] == 1
        assert link.counters["accepted"] == 3 and sum(link.counters[r] for r in REASONS) == 1
    finally:
        link.close()
        dev.close()
    assert [c.seq for c in dev.commands[:4]] == [1, 2, 3, 4] and all(c.session == 7 for c in dev.commands)


def test_link_rejects_a_state_from_the_future_as_out_of_order_and_a_repeat_as_duplicate(lib):
    """docs/hil.md's link rules: a state numbered beyond the last command sent is out of order (never
    accepted), the accepted state repeated in the next step is a duplicate (not merely stale)."""
    sent = {}

    def script(cmd):
        sent[cmd.seq] = answer(cmd)
        if cmd.seq == 2:
            return [answer(cmd, seq=3), sent[2]]  # a number not sent yet, then the right answer
        if cmd.seq == 3:
            return [sent[2], sent[3]]  # the state accepted last step again, then this step's
        return [sent[cmd.seq]]

    dev = FakeDevice(script)
    link = NativeLink(lib, port=dev.port, receive_timeout=0.5, retry_interval=0.2, session=7)
    try:
        link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        assert link.exchange(1e-3, 1.0, 0, proto.FLAG_ENABLE).seq == 2
        assert link.counters["out_of_order"] == 1
        assert link.exchange(2e-3, 1.0, 0, proto.FLAG_ENABLE).seq == 3
        assert link.counters["duplicate"] == 1 and link.counters["stale"] == 0
        assert link.counters["accepted"] == 3 and link.counters["retries"] == 0
    finally:
        link.close()
        dev.close()


def test_every_byte_of_the_v2_tag_is_checked(lib):
    """hil_protocol.c compares the whole 16-byte tag: a flip in any byte of it is bad_mac, as in Python."""
    key = b"k" * 32
    for data in (
        proto.pack_command(proto.Command(7, 3, 1e-3, 0.5, 0.0, proto.FLAG_ENABLE), key),
        proto.pack_state(proto.State(7, 3, 1e-3, 0.001, 0, 0, 0, 0, 0, proto.STATUS_ENABLED, 0), key),
    ):
        kind = proto.TYPE_COMMAND if len(data) == proto.COMMAND_SIZE_V2 else proto.TYPE_STATE
        assert c_reason_v2(lib, data, kind, key) is None
        for i in range(len(data) - proto.TAG_SIZE, len(data)):
            for bit in (0, 7):
                bad = bytearray(data)
                bad[i] ^= 1 << bit
                assert c_reason_v2(lib, bytes(bad), kind, key) == "bad_mac", (i, bit)
                with pytest.raises(proto.ProtocolError) as ref:
                    proto.parse(bytes(bad), kind, key)
                assert ref.value.reason == "bad_mac"


@pytest.mark.realtime
def test_link_times_out_no_later_than_its_timeout(lib):
    dev = FakeDevice(lambda cmd: [])
    link = NativeLink(lib, port=dev.port, receive_timeout=0.03, retry_interval=0.005)
    try:
        t0 = time.monotonic()
        with pytest.raises(LinkLost, match="no valid state from 127.0.0.1:.* within 30 ms"):
            link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        waited = time.monotonic() - t0
        assert 0.03 <= waited, waited
        realtime_bound(waited, 0.03 + 0.05, "exchange() with receive_timeout 30 ms waited")
        time.sleep(0.02)
        assert 1 <= link.counters["retries"] <= 5
    finally:
        link.close()
        dev.close()
    assert len(dev.commands) == link.counters["retries"] + 1
    assert dev.commands[0].session != 0  # a random session id, never 0


def test_link_reports_a_stopped_device_program_at_once(lib):
    dev = FakeDevice(lambda cmd: [answer(cmd)])
    link = NativeLink(lib, port=dev.port, receive_timeout=0.5, retry_interval=0.0)
    try:
        link.exchange(0.0, 0, 0, proto.FLAG_HELLO)
        dev.close()  # nothing listens there any more: the kernel answers "port unreachable"
        t0 = time.monotonic()
        with pytest.raises(LinkLost, match="nothing listening at 127.0.0.1:.* any more"):
            for k in range(1, 4):
                link.exchange(k * 1e-3, 0, 0, proto.FLAG_ENABLE)
        assert time.monotonic() - t0 < 0.5  # at once, not at the timeout
    finally:
        link.close()


def test_open_refuses_bad_arguments(lib):
    with pytest.raises(OSError, match="receive_timeout"):
        NativeLink(lib, receive_timeout=0.0)
    with pytest.raises(OSError, match="0..65535"):
        NativeLink(lib, port=70000)
    with pytest.raises(OSError, match="resolve"):
        NativeLink(lib, address="no-such-host.invalid")
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(OSError, match="bind"):
            NativeLink(lib, local_port=probe.getsockname()[1])
    finally:
        probe.close()


def test_link_works_with_a_descriptor_above_fd_setsize(lib):
    """A host process may hold over 1024 files: select()'s fd_set would overflow (a crash seen in a
    long test session); the link polls instead."""
    import os
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY and hard < 1200:
        pytest.skip(f"the hard limit on open files ({hard}) is below FD_SETSIZE + 176")
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, 1200), hard))
    held = [os.open(os.devnull, os.O_RDONLY) for _ in range(1100)]
    dev = FakeDevice(lambda cmd: [answer(cmd)])
    try:
        link = NativeLink(lib, port=dev.port, receive_timeout=0.5)
        try:
            for k in range(20):
                # a retry (a stalled machine) takes the next sequence number: the answer is to one of
                # this step's commands, the first (k + 1 + earlier retries) or a retry of it
                before = link.counters["retries"]
                state = link.exchange(k * 1e-3, 0.0, 0.0, proto.FLAG_HELLO if k == 0 else proto.FLAG_ENABLE)
                assert state.device_time == k * 1e-3
                assert k + 1 + before <= state.seq <= k + 1 + link.counters["retries"], (
                    k,
                    state.seq,
                    link.counters,
                )
        finally:
            link.close()
    finally:
        dev.close()
        for fd in held:
            os.close(fd)
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


# ---------------------------------------------------------------------------------------------
# version 2: SHA-256, HMAC-SHA-256, the key file, tagged datagrams

# RFC 4231 section 4 (test cases 1-7; case 5 is truncated to 128 bits there)
RFC4231 = [
    (b"\x0b" * 20, b"Hi There", "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"),
    (
        b"Jefe",
        b"what do ya want for nothing?",
        "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843",
    ),
    (b"\xaa" * 20, b"\xdd" * 50, "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe"),
    (bytes(range(1, 26)), b"\xcd" * 50, "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b"),
    (b"\x0c" * 20, b"Test With Truncation", "a3b6167473100ee06e0c796c2955552b"),
    (
        b"\xaa" * 131,
        b"Test Using Larger Than Block-Size Key - Hash Key First",
        "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54",
    ),
    (
        b"\xaa" * 131,
        b"This is a test using a larger than block-size key and a larger than block-size data. The key "
        b"needs to be hashed before being used by the HMAC algorithm.",
        "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2",
    ),
]


@pytest.mark.parametrize("key, data, tag", RFC4231)
def test_hmac_sha256_meets_rfc4231(lib, key, data, tag):
    assert c_hmac(lib, key, data).hex().startswith(tag)


def test_sha256_meets_fips_180_examples(lib):
    out = (ctypes.c_ubyte * 32)()
    for data, digest in (
        (b"abc", "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"),
        (b"", "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"),
        (
            b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq",
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1",
        ),
    ):
        lib.hil_sha256(data, len(data), out)
        assert bytes(out).hex() == digest


def test_hmac_equals_python_hmac_on_random_inputs(lib):
    rng = random.Random(11)
    for _ in range(500):  # lengths across the 55/56/64-byte padding and block-size key boundaries
        key = rng.randbytes(rng.randrange(0, 200))
        data = rng.randbytes(rng.choice([rng.randrange(0, 300), 55, 56, 63, 64, 65, 119, 120, 128]))
        assert c_hmac(lib, key, data) == hmac.new(key, data, hashlib.sha256).digest(), (key, data)


def c_pack_v2(lib, packet, key):
    out = (ctypes.c_ubyte * 96)()
    if isinstance(packet, proto.Command):
        c = packet
        n = lib.hil_pack_command_key(
            ctypes.byref(HilCommand(c.session, c.seq, c.t, c.u1, c.u2, c.flags)), key, len(key), out
        )
    else:
        s = packet
        n = lib.hil_pack_state_key(
            ctypes.byref(HilState(s.session, s.seq, s.device_time, *s.values(), s.status, s.rejected)),
            key,
            len(key),
            out,
        )
    return bytes(out[:n])


def c_reason_v2(lib, data, expected, key):
    r = lib.hil_parse_key(
        data, len(data), expected, key, len(key), ctypes.byref(HilCommand()), ctypes.byref(HilState())
    )
    return None if r == -1 else REASONS[r]


def test_v2_packing_is_byte_identical(lib):
    rng = random.Random(13)
    for _ in range(200):
        key = rng.randbytes(rng.choice([32, 64, 100]))
        c = proto.Command(
            rng.getrandbits(32),
            rng.getrandbits(32),
            rng.uniform(-1e3, 1e3),
            rng.gauss(0, 1e6),
            rng.choice([0.0, -0.0, math.pi]),
            rng.getrandbits(32),
        )
        s = proto.State(
            rng.getrandbits(32),
            rng.getrandbits(32),
            *[rng.gauss(0, 1) for _ in range(7)],
            rng.getrandbits(32),
            rng.getrandbits(32),
        )
        assert c_pack_v2(lib, c, key) == proto.pack_command(c, key)
        assert c_pack_v2(lib, s, key) == proto.pack_state(s, key)
        assert c_reason_v2(lib, proto.pack_state(s, key), proto.TYPE_STATE, key) is None


def test_v2_every_corruption_and_wrong_key_gets_the_reference_verdict(lib):
    """Random truncations, bit flips, length fields, a v1 datagram, another key: C = Python."""
    rng = random.Random(17)
    key, other = b"k" * 64, b"K" * 64
    c = proto.Command(7, 3, 1e-3, 0.5, 0.0, proto.FLAG_ENABLE)
    s = proto.State(7, 3, 1e-3, 0.001, 0, 0, 0, 0, 0, proto.STATUS_ENABLED, 0)
    good = [
        proto.pack_command(c, key),
        proto.pack_state(s, key),
        proto.pack_command(c, other),
        proto.pack_state(s),
        proto.pack_command(c),
    ]
    seen = set()
    for _ in range(3000):
        d = bytearray(rng.choice(good))
        op = rng.randrange(5)
        if op == 0:
            d = d[: rng.randrange(len(d) + 1)]
        elif op == 1 and d:
            d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
        elif op == 2:
            d[6:8] = rng.choice([60, 96, 48, 84, 0, len(d) + 1]).to_bytes(2, "little")
        elif op == 3:
            d += bytes(rng.randrange(5))
        for expected in (proto.TYPE_COMMAND, proto.TYPE_STATE):
            try:
                proto.parse(bytes(d), expected, key)
                want = None
            except proto.ProtocolError as exc:
                want = exc.reason
            seen.add(want)
            assert c_reason_v2(lib, bytes(d), expected, key) == want, (bytes(d), expected)
    assert {"bad_mac", "bad_version", "bad_type", "truncated", None} <= seen


def test_key_file_is_read_like_the_reference(lib, tmp_path):
    good = proto.make_key(tmp_path / "good.key")
    assert c_load_key(lib, good) == proto.load_key(good)
    padded = tmp_path / "padded.key"
    padded.write_bytes(b" \t" + b"x" * 40 + b"\r\n\n")
    os.chmod(padded, 0o600)
    assert c_load_key(lib, padded) == proto.load_key(padded) == b"x" * 40
    short = tmp_path / "short.key"
    short.write_bytes(b"y" * 31 + b"\n")
    os.chmod(short, 0o600)
    shared = tmp_path / "shared.key"
    shared.write_bytes(b"z" * 64)
    os.chmod(shared, 0o644)
    for bad in (short, shared, tmp_path / "missing.key"):
        with pytest.raises(ValueError) as ref:
            proto.load_key(bad)
        with pytest.raises(ValueError) as native:
            c_load_key(lib, bad)
        assert str(native.value) == str(ref.value)


def test_v2_link_against_a_v2_device(lib):
    """The C link under a key against a hand-made v2 device: tagged commands, a forged answer dropped."""
    key = os.urandom(32).hex().encode()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(1.0)
    link = NativeLink(lib, port=sock.getsockname()[1], receive_timeout=0.5, retry_interval=0.0, key=key)
    import threading

    got = []

    def device():
        for _ in range(2):
            data, peer = sock.recvfrom(2048)
            cmd = proto.parse(data, proto.TYPE_COMMAND, key)  # raises on a bad tag
            got.append(cmd)
            st = proto.State(
                cmd.session, cmd.seq, cmd.t, 0.001 * cmd.seq, 0, 0, 0, 0, 0, proto.STATUS_ENABLED, 0
            )
            sock.sendto(proto.pack_state(st, b"w" * 64), peer)  # forged: another key
            sock.sendto(proto.pack_state(st), peer)  # version 1
            sock.sendto(proto.pack_state(st, key), peer)

    thread = threading.Thread(target=device, daemon=True)
    thread.start()
    try:
        assert link.exchange(0.0, 0, 0, proto.FLAG_HELLO).seq == 1
        s = link.exchange(1e-3, 0.5, 0, proto.FLAG_ENABLE)
        assert s.seq == 2 and s.x1 == 0.002
        assert (
            link.counters["bad_mac"] == 2
            and link.counters["bad_version"] == 2
            and link.counters["accepted"] == 2
        )
    finally:
        thread.join(2)
        link.close()
        sock.close()
    assert [c.seq for c in got] == [1, 2] and got[1].u1 == 0.5
