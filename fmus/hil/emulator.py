"""ThrustTube device emulator: plays the 2-DoF haptic device of the paper's experiment (Sec. IV-B).

`escmrac thrusttube-emulator --bind 127.0.0.1:PORT` runs it as a separate process speaking the
HIL protocol (`escmrac.fmus.hil.protocol`, docs/hil.md). The device model is the one of the
ThrustTubeDevice FMU, `escmrac.fmus.hil.device.ThrustTubeDevice` (two axes with mass, viscous and
Stribeck friction with stiction, drive force limits, travel limits, encoder, seeded noise, engraving
plasticine), so simulation and HIL are the same physics. It advances in wall-clock time between
datagrams with the last command's force held (zero while disabled).

Each new session starts at home: when a HELLO opens one, the device is homed (axes at rest at
``DeviceParameters.x0``, the tool tip on the surface; a fresh plasticine block), so a second run
against the same emulator starts where the system's start values say, as on a real bench.

Safety modelled as on the real device: a watchdog zeroes the force when valid commands stop
(zero force at most ``watchdog_ms`` after the last one, logged with CLOCK_MONOTONIC time stamps so
another process can measure it), FAULT/FINAL commands zero it at once, e-stop and drive faults
(injectable) latch it off. Fault injection for tests: drop, delay, duplicate and corrupt
datagrams at given rates.

`simulate_device_loop` runs the same device model in one process with the controller, stepped
synchronously without any transport: the pure simulation the HIL runs are compared against.
"""

from __future__ import annotations

import tempfile

import subprocess

import os

import collections
import heapq
import json
import random
import select
import socket
import sys
import time
from dataclasses import dataclass

import numpy as np

from . import protocol as proto
from .device import DeviceParameters, ThrustTubeDevice  # noqa: F401  (the one device model; re-exported)


@dataclass
class FaultInjection:
    """Rates (probabilities per datagram) of injected link faults; seeded."""

    drop: float = 0.0  # state datagram not sent
    drop_commands: float = 0.0  # command datagram ignored on arrival (lost)
    duplicate: float = 0.0  # state datagram sent twice
    corrupt: float = 0.0  # one byte of the state datagram flipped
    delay: float = 0.0  # state datagram held back delay_ms
    delay_ms: float = 5.0
    estop_at: float | None = None  # device time [s] at which the e-stop is pressed (latched)
    fault_at: float | None = None  # device time [s] of a drive fault (latched)

    def __post_init__(self):
        for name in ("drop", "drop_commands", "duplicate", "corrupt", "delay"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"fault rate {name} must be in [0, 1], got {v!r}")
        if self.delay_ms < 0:
            raise ValueError("delay_ms must be ≥ 0")


#: Commands further apart than this [s of the master's time] are no period to expect the next by.
MAX_PERIOD = 0.1


class Emulator:
    """The device process: UDP server, device model, watchdog, fault injection, log."""

    def __init__(
        self,
        bind=("127.0.0.1", proto.DEFAULT_PORT),
        params: DeviceParameters | None = None,
        seed: int = 0,
        watchdog_ms: float = 5.0,
        watchdog_lead_ms: float = 1.0,
        faults: FaultInjection | None = None,
        log=None,
        key: bytes | None = None,
        catch_up_ms: float = 0.25,
        spin_ms: float = 0.0,
        verbose: bool = False,
    ):
        if not watchdog_ms > 0 or not 0 <= watchdog_lead_ms < watchdog_ms:
            raise ValueError(
                f"need watchdog_ms > 0 and 0 ≤ watchdog_lead_ms < watchdog_ms, got "
                f"{watchdog_ms!r}, {watchdog_lead_ms!r}"
            )
        if not (0 <= catch_up_ms and 0 <= spin_ms):
            raise ValueError(f"need catch_up_ms ≥ 0 and spin_ms ≥ 0, got {catch_up_ms!r}, {spin_ms!r}")
        # Answering fast: catch_up_ms before the next command is due (the last one's arrival plus
        # the master's step, from the commands' t), the device is integrated up to that moment, so
        # the answer integrates at most that much; for spin_ms after that moment the socket is
        # polled instead of slept on (no wake-up latency; costs a core). 0 turns either off.
        self.catch_up = catch_up_ms / 1e3
        self.spin = spin_ms / 1e3
        self._due = None  # monotonic time the next command is expected
        self._caught_up = True
        self._last_t = None  # the last accepted command's t
        self.catch_ups = 0
        self.device = ThrustTubeDevice(params, seed)
        self.faults = faults or FaultInjection()
        self.fault_rng = random.Random(seed + 1)
        self.watchdog = watchdog_ms / 1e3
        self.watchdog_wake = (watchdog_ms - watchdog_lead_ms) / 1e3
        self.key = key  # None: protocol version 1 (unauthenticated)
        self.filter = proto.CommandFilter(refuse_seen_sessions=key is not None)
        self.counters = proto.Counters()
        self.log_file = log if log is not None else sys.stderr
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise OSError(f"cannot listen on UDP {bind[0]}:{bind[1]}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.t0 = time.monotonic()
        self.last_command = None  # monotonic time of the last valid command
        self.tripped = False  # watchdog tripped since the last command
        self.watchdog_seen = False  # ... before the command being answered
        self.enabled = False
        self.latched = 0  # STATUS_FAULT | STATUS_ESTOP once they occurred
        self.trips = 0
        self.verbose = verbose  # every watchdog trip in the log; else the first of a session and a count
        self._session_trips = 0
        self._pending = []  # (send time, n, datagram, peer) for delayed replies
        self._n = 0
        self._logged = dict.fromkeys(proto.REASONS, 0)

    def log(self, message: str, now: float | None = None) -> None:
        stamp = time.monotonic() if now is None else now
        print(f"{stamp:.6f} {message}", file=self.log_file, flush=True)

    def _device_time(self, now: float) -> float:
        return now - self.t0

    def _advance_to(self, now: float) -> None:
        self.device.advance(self._device_time(now) - self.device.time)
        f = self.faults
        for attr, bit, what in (
            ("estop_at", proto.STATUS_ESTOP, "e-stop pressed"),
            ("fault_at", proto.STATUS_FAULT, "drive fault"),
        ):
            at = getattr(f, attr)
            if at is not None and not self.latched & bit and self.device.time >= at:
                self.latched |= bit
                self.device.disable()
                self.enabled = False
                self.log(
                    f"injected {what} at device time {self.device.time:.6f}: force disabled (latched)", now
                )

    def _watchdog(self, now: float) -> None:
        if self.last_command is None or self.tripped or now < self.last_command + self.watchdog_wake:
            return
        self._advance_to(now)  # held force acted until now
        self.device.disable()
        self.enabled = False
        self.tripped = True
        self.trips += 1
        self._session_trips += 1
        if not self.verbose and self._session_trips > 1:
            return  # counted; said when the session ends (end_session_log)
        gap = now - self.last_command
        more = "" if self.verbose else " (later trips of this session are counted; --verbose logs each)"
        self.log(
            f"watchdog_trip last_command={self.last_command:.6f} zeroed={now:.6f} gap_ms={gap * 1e3:.3f}"
            f" limit_ms={self.watchdog * 1e3:g}: no command, force zeroed{more}",
            now,
        )

    def end_session_log(self, session: int | None, now: float | None = None) -> None:
        """The count of ``session``'s watchdog trips, where the log did not show each of them."""
        if self._session_trips > 1 and not self.verbose and session is not None:
            self.log(
                f"session {session:#010x}: watchdog tripped {self._session_trips} times "
                "(--verbose logs each)",
                now,
            )
        self._session_trips = 0

    def _reject(self, reason: str, peer, now: float) -> None:
        self.counters.reject(reason)
        self._logged[reason] += 1
        if self._logged[reason] <= 3:  # the counters carry the rest
            self.log(f"rejected datagram from {peer[0]}:{peer[1]}: {reason}", now)

    def _handle(self, data: bytes, peer, now: float) -> None:
        try:
            cmd = proto.parse(data, proto.TYPE_COMMAND, self.key)
        except proto.ProtocolError as exc:
            self._reject(exc.reason, peer, now)
            return
        idle = self.last_command is None or self.tripped or self.filter.session is None
        old_session, old_seq = self.filter.session, self.filter.last_seq
        reason = self.filter.check(cmd, peer, idle)
        if reason is not None:
            self._reject(reason, peer, now)
            return
        if cmd.session != old_session:
            self.end_session_log(old_session, now)  # the previous session's trips, if it never closed
            self._advance_to(now)
            x1, _, x2, _ = self.device.state
            self.device.home()  # a new session starts where the system's start values say
            self.log(
                f"session {cmd.session:#010x} opened by {peer[0]}:{peer[1]}: device homed from "
                f"x1 = {x1 * 1e3:.4g} mm, x2 = {x2 * 1e3:.4g} mm to x0",
                now,
            )
        elif cmd.seq > old_seq + 1:
            self.counters.gaps += cmd.seq - old_seq - 1
        if self.faults.drop_commands and self.fault_rng.random() < self.faults.drop_commands:
            return  # lost on the way in (after the filter: the sequence number is spent)
        self.counters.accepted += 1
        self._advance_to(now)
        self.last_command = now
        period = None if self._last_t is None else cmd.t - self._last_t
        self._due = now + period if period is not None and 0.0 < period <= MAX_PERIOD else None
        self._caught_up, self._last_t = False, cmd.t
        self.watchdog_seen, self.tripped = self.tripped, False
        stop = cmd.flags & (proto.FLAG_FAULT | proto.FLAG_FINAL)
        if stop or not cmd.flags & proto.FLAG_ENABLE or self.latched:
            self.device.disable()
            self.enabled = False
            if stop:
                self.log(
                    f"{'final' if cmd.flags & proto.FLAG_FINAL else 'fault'} command seq {cmd.seq} "
                    f"t={cmd.t:.6f}: force zeroed",
                    now,
                )
        else:
            self.device.set_force(cmd.u1, cmd.u2)
            self.enabled = True
        self._reply(cmd, peer, now)
        if cmd.flags & proto.FLAG_FINAL:
            self.end_session_log(cmd.session, now)
            self.filter.close()
            self.last_command = self._due = self._last_t = None
            self.log(f"session {cmd.session:#010x} closed", now)

    def _reply(self, cmd: proto.Command, peer, now: float) -> None:
        d = self.device
        status = d.limits | self.latched
        if self.watchdog_seen:
            status |= proto.STATUS_WATCHDOG
        if self.enabled:
            status |= proto.STATUS_ENABLED
        if d.clamped and self.enabled:
            status |= proto.STATUS_DEVICE_CLAMPED
        state = proto.State(cmd.session, cmd.seq, d.time, *d.measure(), status, self.counters.total_rejected)
        data = proto.pack_state(state, self.key)
        f, rnd = self.faults, self.fault_rng.random
        if f.drop and rnd() < f.drop:
            return
        if f.corrupt and rnd() < f.corrupt:
            i = self.fault_rng.randrange(len(data))
            data = data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1 :]
        copies = 2 if f.duplicate and rnd() < f.duplicate else 1
        when = now + f.delay_ms / 1e3 if f.delay and rnd() < f.delay else None
        for _ in range(copies):
            if when is None:
                self._send(data, peer)
            else:
                self._n += 1
                heapq.heappush(self._pending, (when, self._n, data, peer))

    def _send(self, data: bytes, peer) -> None:
        try:
            self.sock.sendto(data, peer)
        except OSError:
            pass  # the adapter went away; its watchdog-free end is its own problem

    def serve(self, duration: float | None = None) -> None:
        """Serve until `duration` [s] elapsed (None: forever) or SIGTERM/SIGINT."""
        end = None if duration is None else time.monotonic() + duration
        while True:
            now = time.monotonic()
            wake = [t for t in (end,) if t is not None]
            if self.last_command is not None and not self.tripped:
                wake.append(self.last_command + self.watchdog_wake)
            if self._pending:
                wake.append(self._pending[0][0])
            catch_up = (
                self.catch_up > 0 and self._due is not None and not self._caught_up and not self.tripped
            )
            if catch_up:
                wake.append(self._due - self.catch_up)
            timeout = None if not wake else max(0.0, min(wake) - now)
            ready, _, _ = select.select([self.sock], [], [], timeout)
            now = time.monotonic()
            if not ready and catch_up and now >= self._due - self.catch_up:
                self._advance_to(now)  # the held force up to now: the answer has little left to integrate
                self._caught_up = True
                self.catch_ups += 1
                ready = self._poll(self._due + self.spin)
            while self._pending and self._pending[0][0] <= now:
                self._send(*heapq.heappop(self._pending)[2:])
            if ready:
                while True:
                    try:
                        data, peer = self.sock.recvfrom(2048)
                    except BlockingIOError:
                        break
                    except OSError:
                        continue
                    self._handle(data, peer, time.monotonic())
            self._watchdog(time.monotonic())
            if end is not None and time.monotonic() >= end:
                return

    def _poll(self, until: float) -> bool:
        """Poll the socket without sleeping until a datagram is there or ``until`` (monotonic) passed."""
        while time.monotonic() < until:
            if select.select([self.sock], [], [], 0)[0]:
                return True
        return False

    def summary(self) -> dict:
        return {
            "address": f"{self.address[0]}:{self.address[1]}",
            "watchdog_trips": self.trips,
            "device_time": self.device.time,
            "catch_ups": self.catch_ups,
            **self.counters.as_dict(),
        }

    def close(self) -> None:
        self.sock.close()


def simulate_device_loop(
    settings,
    stop_time: float,
    step_size: float = 1e-3,
    params: DeviceParameters | None = None,
    seed: int = 0,
    signal_fn=None,
    a_star=None,
    b_star=None,
    prefilter: bool = True,
    delay_steps: int = 0,
) -> dict:
    """Pure simulation: controller + reference model + this device model in one loop, no transport.

    Same sampled-data semantics as `escmrac.masters.monolithic.simulate` with the device in place
    of Plant + ContactEnvironment: at tick k the controller reads the device's sensors y_k
    (quantised, noisy), u_k is held by the device over [t_k, t_k + h). ``delay_steps`` = d > 0
    models a sensor and transport delay: the controller reads y_{k−d} (y_0 before t = d h).
    Returns arrays ``time``, ``state`` (measured at t_k, undelayed), ``ref_state``, ``u``, ``f``
    (measured force).
    """
    from ...controllers import presets  # start-up time (the device program)
    from ...controllers.escmrac import EscMracController  # start-up time (the device program)
    from ..models.reference import EngravingDemonstration, ReferenceModel  # start-up (the device program)

    settings.h = step_size
    ctrl = EscMracController(settings)
    dev = ThrustTubeDevice(params, seed)
    ref = ReferenceModel(
        presets.A_STAR_PAPER if a_star is None else a_star,
        presets.B_STAR_PAPER if b_star is None else b_star,
        prefilter,
    )
    sig = signal_fn or EngravingDemonstration()
    n = int(round(stop_time / step_size))
    out = {
        "time": np.arange(n + 1) * step_size,
        "state": np.zeros((n + 1, 4)),
        "ref_state": np.zeros((n + 1, 4)),
        "u": np.zeros((n + 1, 2)),
        "f": np.zeros((n + 1, 2)),
    }
    if delay_steps < 0 or int(delay_steps) != delay_steps:
        raise ValueError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
    delayed = collections.deque(maxlen=int(delay_steps) + 1)
    ref.r = sig(0.0)
    for k in range(n + 1):
        r_k = sig(k * step_size)
        y = dev.measure()
        delayed.append(y)
        acc = ref.derivative()[[1, 3]]
        c = ctrl.step(np.array(delayed[0][:4]), ref.state, acc)
        out["state"][k] = y[:4]
        out["f"][k] = y[4:]
        out["ref_state"][k] = ref.state
        out["u"][k] = c.u
        if k < n:
            dev.set_force(*c.u)
            dev.advance(step_size)
            ref.step(r_k, step_size)
    return out


# ---------------------------------------------------------------------------------------------
# helpers for tests, benchmarks and users


#: The command that starts the emulator on a free loopback port (it prints the port it listens on).
LOOPBACK_EMULATOR = (sys.executable, "-m", "escmrac.cli", "thrusttube-emulator", "--bind", "127.0.0.1:0")


class EmulatorProcess:
    """`escmrac thrusttube-emulator` started as a separate process on a free loopback port.

    ``args``: extra command-line options; the event log goes to ``log_path``. The constructor
    returns once the emulator prints that it listens (``.port``). Without ``--key-file`` in
    ``args`` or a key file in ``$ESCMRAC_HIL_KEY_FILE`` it passes ``--insecure-v1`` (protocol
    version 1, for tests of that version).
    """

    def __init__(self, *args: str, log_path=None, timeout: float = 20.0):

        self.log_path = log_path or tempfile.mkstemp(prefix="thrusttube-", suffix=".log")[1]
        if not {"--key-file", "--insecure-v1"} & set(args) and not os.environ.get(proto.KEY_ENV):
            args = (*args, "--insecure-v1")  # no key anywhere: the helper speaks version 1, explicitly
        cmd = [*LOOPBACK_EMULATOR, "--log", str(self.log_path), *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if ready else ""
        if not line.startswith("listening on "):
            self.proc.kill()
            err = self.proc.communicate()[1]
            raise RuntimeError(f"emulator did not start: {line!r} {err[-2000:]}")
        self.port = int(line.rsplit(":", 1)[1])
        self.pid = self.proc.pid

    def log(self) -> str:
        with open(self.log_path) as f:
            return f.read()

    def stop(self) -> dict | None:
        """SIGTERM, wait, return the emulator's summary (None if it was killed)."""
        if self.proc.poll() is None:
            self.proc.terminate()
        out, _ = self.proc.communicate(timeout=10)
        for line in reversed(out.splitlines()):
            if line.startswith("{"):
                return json.loads(line)
        return None

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=10)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
