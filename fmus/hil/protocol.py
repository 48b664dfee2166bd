"""ThrustTube HIL protocol, versions 2 (authenticated, the default) and 1: UDP datagrams between
the adapter FMU and the device.

The normative description (with the byte tables) is docs/hil.md; this module is the reference
implementation of both ends. It uses the standard library only, because it is bundled as a
resource into the ThrustTubeAdapter FMU, which must run without this project installed.

One exchange per control step::

    adapter --COMMAND(session, seq, t, u1, u2, flags)--> device
    adapter <--STATE(session, seq echoed, device time, x1, v1, x2, v2, f1, f2, status)-- device

Every datagram is a fixed little-endian layout: a 16-byte header (magic, version, type, length,
session, sequence number), a type-specific body and a CRC-32 (zlib / IEEE 802.3) of all bytes
before it. A receiver validates in this order and drops, without acting on it, any datagram that
fails a check, counting the reason in :class:`Counters`:

``truncated``, ``bad_magic`` (too short or not ours), ``bad_version``, ``bad_length``,
``bad_checksum``, ``bad_type``, ``non_finite`` (malformed), then the sequence checks of the end
(``session``, ``duplicate``, ``out_of_order``, ``stale``; see :class:`CommandFilter` and
:class:`DeviceLink.exchange`).

Version 2 is version 1 with the CRC-32 replaced by an HMAC-SHA-256 tag, truncated to 16 bytes,
over all bytes before it, under a pre-shared key that both ends read from a file
(:func:`load_key`). A datagram whose tag does not verify is ``bad_mac`` and never acted on, so
only a holder of the key can open a session, command force or take over an idle device from
another address. Replays: within a session the sequence numbers only grow (a replayed command is
``duplicate`` or ``out_of_order``), and a version-2 device never reopens a session id it has seen
(a replayed HELLO is ``session``). An end speaks one version: ``key=None`` is version 1, which the
device program and the adapter use only when asked explicitly (``--insecure-v1``,
``protocol_version = 1``).
"""

from __future__ import annotations

import functools
import hmac
import math
import os
import select
import socket
import stat
import struct
import time
import zlib

MAGIC = b"TTHL"  # ThrustTube HIL
VERSION = 1  # unauthenticated (CRC-32)
VERSION_AUTH = 2  # HMAC-SHA-256 (truncated to TAG_SIZE) under a pre-shared key
TAG_SIZE = 16
MIN_KEY_BYTES = 32
MAX_KEY_BYTES = 4096  # a key file's bytes read at most
#: Read by both ends when no key file is given (the device program's --key-file, the adapter's key_file).
KEY_ENV = "ESCMRAC_HIL_KEY_FILE"
TYPE_COMMAND = 1
TYPE_STATE = 2

DEFAULT_PORT = 50210

# header: magic, version, type, length (whole datagram, bytes), session id, sequence number
HEADER = struct.Struct("<4sBBHII")
# command body: t [s] (simulation time of the step), u1 [N], u2 [N], flags
COMMAND_BODY = struct.Struct("<dddI")
# state body: device time [s], x1 [m], v1 [m/s], x2, v2, f1 [N], f2 [N], status, rejected count
STATE_BODY = struct.Struct("<7dII")
CRC = struct.Struct("<I")
COMMAND_SIZE = HEADER.size + COMMAND_BODY.size + CRC.size  # 48
STATE_SIZE = HEADER.size + STATE_BODY.size + CRC.size  # 84
_COMMAND = struct.Struct("<4sBBHIIdddI")
_STATE = struct.Struct("<4sBBHII7dII")
_SIZES = {TYPE_COMMAND: COMMAND_SIZE, TYPE_STATE: STATE_SIZE}
COMMAND_SIZE_V2 = HEADER.size + COMMAND_BODY.size + TAG_SIZE  # 60
STATE_SIZE_V2 = HEADER.size + STATE_BODY.size + TAG_SIZE  # 96
_SIZES_V2 = {TYPE_COMMAND: COMMAND_SIZE_V2, TYPE_STATE: STATE_SIZE_V2}

# Command flags.
FLAG_ENABLE = 1  # apply u; when clear the device outputs zero force
FLAG_HELLO = 2  # first command of a session (opens it on an idle device)
FLAG_FAULT = 4  # the adapter declared a fault: zero force
FLAG_FINAL = 8  # last command of the session: zero force, close the session
FLAG_RETRY = 16  # re-send of the step's command under a new sequence number (informative)

# Status bits. Bits 0-7 are set by the device (state packets); bits 8-15 by the adapter
# (its `status` output = device bits | adapter bits).
STATUS_LIMIT_1 = 1  # axis 1 at a travel limit switch
STATUS_LIMIT_2 = 2  # axis 2 at a travel limit switch
STATUS_FAULT = 4  # device fault (drive, sensor): force output disabled
STATUS_ESTOP = 8  # emergency stop pressed: force output disabled
STATUS_WATCHDOG = 16  # the watchdog tripped (commands stopped) since the last command
STATUS_ENABLED = 32  # force output active with the last command's u
STATUS_DEVICE_CLAMPED = 64  # the device clamped the commanded force to its own limit
ADAPTER_LINK_LOST = 256  # no valid state within the receive timeout
ADAPTER_FORCE_CLAMPED = 512  # u clamped to the adapter's force limits this step
ADAPTER_POSITION_LIMIT = 1024  # a measured position left the adapter's position limits
ADAPTER_DEVICE_FAULT = 2048  # the device reported fault or e-stop
ADAPTER_BAD_INPUT = 4096  # non-finite u (zero force commanded) or bad adapter parameters
ADAPTER_FAULT_MASK = ADAPTER_LINK_LOST | ADAPTER_POSITION_LIMIT | ADAPTER_DEVICE_FAULT | ADAPTER_BAD_INPUT

MALFORMED_REASONS = (
    "truncated",
    "bad_magic",
    "bad_version",
    "bad_length",
    "bad_checksum",
    "bad_type",
    "non_finite",
    "bad_mac",
)
SEQUENCE_REASONS = ("session", "duplicate", "out_of_order", "stale")
REASONS = MALFORMED_REASONS + SEQUENCE_REASONS


class ProtocolError(ValueError):
    """A datagram failed validation; ``reason`` is one of REASONS."""

    def __init__(self, reason: str, detail: str = ""):
        self.reason = reason
        super().__init__(f"{reason}: {detail}" if detail else reason)


class Command:
    __slots__ = ("session", "seq", "t", "u1", "u2", "flags")

    def __init__(self, session: int, seq: int, t: float, u1: float, u2: float, flags: int):
        self.session, self.seq, self.t, self.u1, self.u2, self.flags = session, seq, t, u1, u2, flags

    def __repr__(self):
        return (
            f"Command(session={self.session:#x}, seq={self.seq}, t={self.t!r}, u=({self.u1!r}, "
            f"{self.u2!r}), flags={self.flags:#x})"
        )


class State:
    __slots__ = ("session", "seq", "device_time", "x1", "v1", "x2", "v2", "f1", "f2", "status", "rejected")

    def __init__(self, session, seq, device_time, x1, v1, x2, v2, f1, f2, status, rejected):
        self.session, self.seq, self.device_time = session, seq, device_time
        self.x1, self.v1, self.x2, self.v2, self.f1, self.f2 = x1, v1, x2, v2, f1, f2
        self.status, self.rejected = status, rejected

    def values(self) -> tuple[float, float, float, float, float, float]:
        return self.x1, self.v1, self.x2, self.v2, self.f1, self.f2

    def __repr__(self):
        return (
            f"State(session={self.session:#x}, seq={self.seq}, device_time={self.device_time!r}, "
            f"x=({self.x1!r}, {self.v1!r}, {self.x2!r}, {self.v2!r}), f=({self.f1!r}, {self.f2!r}), "
            f"status={self.status:#x}, rejected={self.rejected})"
        )


def _file_kind(mode: int) -> str:
    kinds = (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((what for test, what in kinds if test(mode)), "not a regular file")


def load_key(path) -> bytes:
    """The pre-shared key in the file ``path`` (its bytes, surrounding white space removed; at
    least MIN_KEY_BYTES, e.g. 64 hex digits from :func:`make_key`). Refused (ValueError) when the
    file is missing, not a regular file (a FIFO, a directory, a device: checked before it is opened,
    and opened without blocking, so nothing hangs), too short, or readable by group or others (a key
    anyone can read is none). Messages name the file, never the key."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"HIL key file {path}: {_file_kind(st.st_mode)}, not a regular file")
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
        with os.fdopen(fd, "rb") as f:
            st = os.fstat(f.fileno())  # what was opened (it may have been swapped since the stat)
            if not stat.S_ISREG(st.st_mode):
                raise ValueError(f"HIL key file {path}: {_file_kind(st.st_mode)}, not a regular file")
            key = f.read(MAX_KEY_BYTES).strip()
    except OSError as exc:
        raise ValueError(f"HIL key file {path}: {exc.strerror or exc}") from None
    if os.name == "posix" and st.st_mode & 0o077:
        raise ValueError(
            f"HIL key file {path}: readable by others (mode {st.st_mode & 0o777:o}); chmod 600 it"
        )
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"HIL key file {path}: {len(key)} bytes, at least {MIN_KEY_BYTES} needed")
    return key


def make_key(path) -> str:
    """Write a new random key (64 hex digits) to the new file ``path``, mode 600; returns the path."""
    path = os.fspath(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(os.urandom(32).hex() + "\n")
    return path


@functools.lru_cache(maxsize=8)
def _keyed(key: bytes):
    """HMAC-SHA-256 with ``key`` set up once: copying it costs a third of keying a new one per datagram."""
    return hmac.new(key, digestmod="sha256")


def _tag(key: bytes, body: bytes) -> bytes:
    mac = _keyed(key).copy()
    mac.update(body)
    return mac.digest()[:TAG_SIZE]


def _seal(body: bytes, key: bytes | None) -> bytes:
    if key is None:
        return body + CRC.pack(zlib.crc32(body))
    return body + _tag(key, body)


def pack_command(c: Command, key: bytes | None = None) -> bytes:
    """Version 2 under ``key``, version 1 (unauthenticated) with ``key=None``."""
    version, size = (VERSION, COMMAND_SIZE) if key is None else (VERSION_AUTH, COMMAND_SIZE_V2)
    return _seal(
        _COMMAND.pack(MAGIC, version, TYPE_COMMAND, size, c.session, c.seq, c.t, c.u1, c.u2, c.flags), key
    )


def pack_state(s: State, key: bytes | None = None) -> bytes:
    version, size = (VERSION, STATE_SIZE) if key is None else (VERSION_AUTH, STATE_SIZE_V2)
    return _seal(
        _STATE.pack(
            MAGIC,
            version,
            TYPE_STATE,
            size,
            s.session,
            s.seq,
            s.device_time,
            s.x1,
            s.v1,
            s.x2,
            s.v2,
            s.f1,
            s.f2,
            s.status,
            s.rejected,
        ),
        key,
    )


def parse(data: bytes, expected_type: int, key: bytes | None = None):
    """Validate one datagram and return a Command or State; raise ProtocolError otherwise.

    Order: size of the header, magic, version (2 with a ``key``, else 1), length field =
    datagram size = size of the type, CRC-32 (version 1) or HMAC tag (version 2, ``bad_mac``),
    type expected by this end, finite values.
    """
    n = len(data)
    if n < HEADER.size:
        raise ProtocolError(
            "truncated" if data[:4] == MAGIC[: min(n, 4)] and n else "bad_magic", f"{n} bytes"
        )
    magic, version, ptype, length, _session, _seq = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError("bad_magic", repr(magic))
    speaks, sizes = (VERSION, _SIZES) if key is None else (VERSION_AUTH, _SIZES_V2)
    if version != speaks:
        raise ProtocolError("bad_version", f"version {version}, this end speaks {speaks}")
    if length != n:
        raise ProtocolError(
            "truncated" if n < length else "bad_length", f"length field {length}, datagram {n}"
        )
    if sizes.get(ptype) != n:
        raise ProtocolError("bad_length" if ptype in sizes else "bad_type", f"type {ptype} with {n} bytes")
    if key is None:
        (crc,) = CRC.unpack_from(data, n - CRC.size)
        if zlib.crc32(data[: n - CRC.size]) != crc:
            raise ProtocolError("bad_checksum")
    elif not hmac.compare_digest(_tag(key, data[: n - TAG_SIZE]), data[n - TAG_SIZE :]):
        raise ProtocolError("bad_mac")
    if ptype != expected_type:
        raise ProtocolError("bad_type", f"type {ptype}, expected {expected_type}")
    if ptype == TYPE_COMMAND:
        f = _COMMAND.unpack_from(data)
        packet = Command(f[4], f[5], f[6], f[7], f[8], f[9])
        values = (packet.t, packet.u1, packet.u2)
    else:
        f = _STATE.unpack_from(data)
        packet = State(*f[4:15])
        values = (packet.device_time,) + packet.values()
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError("non_finite")
    return packet


class Counters:
    """Datagrams accepted and rejected (per reason) by one end, plus retries and gaps."""

    def __init__(self):
        self.accepted = 0
        self.retries = 0  # adapter: command re-sent under a new sequence number
        self.gaps = 0  # device: sequence numbers skipped (commands lost on the way)
        self.rejected = dict.fromkeys(REASONS, 0)

    def reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    @property
    def total_rejected(self) -> int:
        return sum(self.rejected.values())

    def as_dict(self) -> dict:
        return {
            "accepted": self.accepted,
            "rejected": self.total_rejected,
            "retries": self.retries,
            "gaps": self.gaps,
            **{f"rejected_{k}": v for k, v in self.rejected.items()},
        }


class CommandFilter:
    """The device's acceptance rules for commands (sessions and sequence numbers).

    A session is opened by a HELLO command while the device is idle (no session, or the
    watchdog has tripped). Within the session, from the peer address that opened it, a command
    is accepted only with a sequence number above the last accepted one (equal: ``duplicate``,
    below: ``out_of_order``) and a time not before the last accepted command's (``stale``;
    retries re-send the same time). Other sessions or peers: ``session``.
    """

    def __init__(self, refuse_seen_sessions: bool = False):
        self.session: int | None = None
        self.peer = None
        self.last_seq = 0
        self.last_t = -math.inf
        # version 2: a session id is opened once (a replayed HELLO of an old session is refused)
        self.seen: set[int] | None = set() if refuse_seen_sessions else None

    def check(self, cmd: Command, peer, idle: bool) -> str | None:
        """None if the command is to be acted on, else the rejection reason."""
        if cmd.session != self.session or peer != self.peer:
            if not (cmd.flags & FLAG_HELLO and (self.session is None or idle)):
                return "session"
            if self.seen is not None:
                if cmd.session in self.seen:
                    return "session"
                self.seen.add(cmd.session)
            self.session, self.peer, self.last_seq, self.last_t = cmd.session, peer, cmd.seq, cmd.t
            return None
        if cmd.seq == self.last_seq:
            return "duplicate"
        if cmd.seq < self.last_seq:
            return "out_of_order"
        if cmd.t < self.last_t:
            return "stale"
        self.last_seq, self.last_t = cmd.seq, cmd.t
        return None

    def close(self) -> None:
        self.session, self.peer = None, None


class LinkLost(RuntimeError):
    """No valid state arrived within the receive timeout."""


class DeviceLink:
    """The adapter's end: one connected UDP socket to the device and the exchange of a step.

    ``exchange`` sends the command and waits for the state answering it, never longer than
    ``receive_timeout`` [s]. If no answer came after ``retry_interval`` [s] it re-sends the same
    command under a new sequence number (the device acts on each at most once). The first answer
    to any of the step's sequence numbers is accepted (they carry the same command); answers to
    an earlier step's commands are ``stale``, repeats of the accepted one ``duplicate``, anything
    older than the last accepted or never sent ``out_of_order``. A connected socket only receives
    datagrams from the device's address and port (the kernel drops others).
    """

    def __init__(
        self,
        address: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        local_port: int = 0,
        receive_timeout: float = 0.02,
        retry_interval: float = 0.002,
        session: int | None = None,
        key: bytes | None = None,
    ):
        if not receive_timeout > 0:
            raise ValueError(f"receive_timeout must be > 0 s, got {receive_timeout!r}")
        if not 0 <= port <= 65535 or not 0 <= local_port <= 65535:
            raise ValueError(f"port numbers must be 0..65535, got {port}, {local_port}")
        self.address = (str(address), int(port))
        self.key = key  # None: version 1
        self.receive_timeout = float(receive_timeout)
        self.retry_interval = float(retry_interval) if retry_interval > 0 else math.inf
        self.session = session if session is not None else int.from_bytes(os.urandom(4), "little") or 1
        self.counters = Counters()
        self.seq = 0  # last sequence number sent
        self.last_accepted = 0
        self.refused = 0  # ICMP port unreachable seen (nothing listening at the device address)
        self.last_rtt = math.nan
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(
                (
                    "0.0.0.0" if self.address[0] not in ("127.0.0.1", "localhost") else "127.0.0.1",
                    int(local_port),
                )
            )
            self.sock.connect(self.address)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)

    @property
    def local_address(self):
        return self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    def send(self, t: float, u1: float, u2: float, flags: int) -> int:
        self.seq += 1
        try:
            self.sock.send(pack_command(Command(self.session, self.seq, t, u1, u2, flags), self.key))
        except ConnectionRefusedError:  # ICMP from an earlier datagram: nothing listening
            self.refused += 1
        return self.seq

    def exchange(self, t: float, u1: float, u2: float, flags: int, refused_is_lost: bool = True) -> State:
        """Send the step's command; return the matching state or raise LinkLost.

        LinkLost at the timeout, or at once when the device's host answers "port unreachable"
        (ICMP: nothing listens there any more, the device program has stopped) unless
        ``refused_is_lost`` is false (while connecting, the program may still be starting).
        """
        start = time.monotonic()
        deadline = start + self.receive_timeout
        refused = self.refused
        awaited = first = self.send(t, u1, u2, flags)
        next_retry = start + self.retry_interval
        while True:
            if refused_is_lost and self.refused > refused:
                raise LinkLost(
                    f"nothing listening at {self.address[0]}:{self.address[1]} any more (ICMP port "
                    f"unreachable {1e3 * (time.monotonic() - start):.1f} ms after sequence number "
                    f"{first}): the device program has stopped"
                )
            now = time.monotonic()
            if now >= deadline:
                raise LinkLost(
                    f"no valid state from {self.address[0]}:{self.address[1]} within "
                    f"{self.receive_timeout * 1e3:g} ms (last sequence number {awaited}"
                    + (
                        f"; nothing listening there: {self.refused} ICMP port unreachable"
                        if self.refused
                        else ""
                    )
                    + ")"
                )
            if now >= next_retry:
                awaited = self.send(t, u1, u2, flags | FLAG_RETRY)
                self.counters.retries += 1
                next_retry = now + self.retry_interval
                continue
            ready, _, _ = select.select([self.sock], [], [], max(0.0, min(deadline, next_retry) - now))
            if not ready:
                continue
            while True:
                try:
                    data = self.sock.recv(2048)
                except BlockingIOError:
                    break
                except ConnectionRefusedError:
                    self.refused += 1
                    break
                state = self._accept(data, first, awaited)
                if state is not None:
                    self.last_rtt = time.monotonic() - start
                    return state

    def _accept(self, data: bytes, first: int, awaited: int) -> State | None:
        """The state if it answers this step's commands (sequence numbers first..awaited)."""
        try:
            s = parse(data, TYPE_STATE, self.key)
        except ProtocolError as exc:
            self.counters.reject(exc.reason)
            return None
        if s.session != self.session:
            reason = "session"
        elif s.seq == self.last_accepted:
            reason = "duplicate"
        elif s.seq < self.last_accepted or s.seq > awaited:
            reason = "out_of_order"
        elif s.seq < first:
            reason = "stale"  # answers an earlier step's (superseded) command
        else:
            self.last_accepted = s.seq
            self.counters.accepted += 1
            return s
        self.counters.reject(reason)
        return None

    def send_final(self, t: float, flags: int = 0) -> None:
        """Best effort, no wait: zero force and close the device session."""
        self.send(t, 0.0, 0.0, FLAG_FINAL | flags)
