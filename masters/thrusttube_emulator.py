"""ThrustTube device emulator: plays the 2-DoF haptic device of the paper's experiment (Sec. IV-B).

`escmrac thrusttube-emulator --bind 127.0.0.1:PORT` runs it as a separate process speaking the
HIL protocol (`escmrac.fmus.models.hil_protocol`, docs/hil.md). The device model
(:class:`ThrustTubeDevice`) is

    m_i ẍ_i = F_i − b_i ẋ_i − F_c,i tanh(ẋ_i / v_c) − f_e,i(x, ẋ)          (i = 1, 2)

two independent axes with mass, viscous and (smoothed) Coulomb friction, driven by the commanded
force F (clamped to the drive's limit, zero while disabled) and loaded by the plasticine contact
f_e = `escmrac.fmus.models.environment.UnilateralContact` (unilateral, stiffer with depth). Travel
ends are hard stops with limit switches. Sensors: encoders quantised to ``encoder_resolution``,
velocity and force with seeded Gaussian noise. The model advances in wall-clock time between
datagrams (semi-implicit Euler, substeps ≤ ``substep``) with the last command's force held.

Safety modelled as on the real device: a watchdog zeroes the force when valid commands stop
(zero force at most ``watchdog_ms`` after the last one, logged with CLOCK_MONOTONIC time stamps so
another process can measure it), FAULT/FINAL commands zero it at once, e-stop and drive faults
(injectable) latch it off. Fault injection for tests: drop, delay, duplicate and corrupt
datagrams at given rates.

`simulate_device_loop` runs the same device model in one process with the controller, stepped
synchronously without any transport: the pure simulation the HIL runs are compared against.
"""

from __future__ import annotations

import heapq
import json
import math
import random
import select
import signal
import socket
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from escmrac.fmus.models import hil_protocol as proto
from escmrac.fmus.models.environment import UnilateralContact
from escmrac.masters.realtime import set_realtime_priority


@dataclass
class DeviceParameters:
    """Physical parameters of the emulated device (SI units), per axis (normal, parallel)."""

    mass: tuple = (1.0, 1.0)  # kg
    viscous: tuple = (3.0, 3.0)  # N s/m
    coulomb: tuple = (0.02, 0.02)  # N
    coulomb_velocity: float = 1e-4  # m/s, tanh smoothing of the Coulomb term
    k_e: float = 4.0  # plasticine, UnilateralContact [N/m]
    d_e: float = 1.0  # [N s/m]
    depth_scale: float = 2e-3  # [m] stiffness doubles at this depth
    encoder_resolution: float = 1e-6  # m
    velocity_noise: float = 1e-5  # m/s (standard deviation)
    force_noise: float = 1e-3  # N (standard deviation)
    travel: tuple = ((-0.02, 0.02), (-0.1, 0.1))  # m, hard stops with limit switches
    force_max: tuple = (20.0, 20.0)  # N, drive limit
    substep: float = 2.5e-4  # s, integration substep
    x0: tuple = (0.0, 0.0, 0.0, 0.0)  # x1, v1, x2, v2

    def __post_init__(self):
        for name in ("mass", "viscous", "coulomb", "force_max"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 2 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"device parameter {name} must be two finite numbers, got {v!r}")
            setattr(self, name, v)
        if min(self.mass) <= 0 or min(self.viscous) < 0 or min(self.coulomb) < 0 or min(self.force_max) <= 0:
            raise ValueError("device masses and force limits must be > 0, friction ≥ 0")
        for name in ("coulomb_velocity", "substep", "encoder_resolution"):
            if not getattr(self, name) > 0:
                raise ValueError(f"device parameter {name} must be > 0, got {getattr(self, name)!r}")
        if self.velocity_noise < 0 or self.force_noise < 0:
            raise ValueError("noise levels must be ≥ 0")


class ThrustTubeDevice:
    """The two-axis device model; time in s since construction of the model (device time)."""

    def __init__(self, params: DeviceParameters | None = None, seed: int = 0):
        self.p = params or DeviceParameters()
        self.contact = UnilateralContact(self.p.k_e, self.p.d_e, self.p.depth_scale)
        self.x = [float(self.p.x0[0]), float(self.p.x0[2])]
        self.v = [float(self.p.x0[1]), float(self.p.x0[3])]
        self.force = [0.0, 0.0]  # applied force, held between commands
        self.time = 0.0
        self.limits = 0
        self.clamped = False
        self.rng = random.Random(seed)

    def set_force(self, u1: float, u2: float) -> None:
        """Command the drives: clamped to ±force_max, zero pushing further into a hit end stop."""
        u = [u1, u2]
        self.clamped = False
        for i in range(2):
            fmax = self.p.force_max[i]
            if abs(u[i]) > fmax:
                u[i] = math.copysign(fmax, u[i])
                self.clamped = True
        self.force = u

    def disable(self) -> None:
        self.force = [0.0, 0.0]

    def contact_force(self) -> np.ndarray:
        return self.contact.force(self.x, self.v)

    def advance(self, dt: float) -> None:
        """Integrate dt [s] with the held force (semi-implicit Euler, substeps ≤ p.substep)."""
        if dt <= 0:
            return
        n = max(1, math.ceil(dt / self.p.substep - 1e-9))
        h = dt / n
        p, c = self.p, self.contact
        (m1, m2), (b1, b2), (c1, c2), vc = p.mass, p.viscous, p.coulomb, p.coulomb_velocity
        ke, de, ds = c.k_e, c.d_e, c.depth_scale
        (x1, x2), (v1, v2), (u1, u2) = self.x, self.v, self.force
        tanh = math.tanh
        for _ in range(n):
            # UnilateralContact.force in scalar form, 30x cheaper than the array call (the same
            # formula: tests/test_hil_device.py checks it against the model)
            if x1 > 0.0:
                fe1 = ke * x1 * (1.0 + x1 / ds) + de * v1
                fe2 = ke * x2 + de * v2
            else:
                fe1 = fe2 = 0.0
            v1 += h * (u1 - b1 * v1 - c1 * tanh(v1 / vc) - fe1) / m1
            v2 += h * (u2 - b2 * v2 - c2 * tanh(v2 / vc) - fe2) / m2
            x1 += h * v1
            x2 += h * v2
        x, v = self.x, self.v
        x[0], x[1], v[0], v[1] = x1, x2, v1, v2
        self.limits = 0
        for i in range(2):
            lo, hi = p.travel[i]
            if x[i] <= lo or x[i] >= hi:  # hard stop: inelastic, switch closed
                x[i] = min(max(x[i], lo), hi)
                if (x[i] == lo and v[i] < 0) or (x[i] == hi and v[i] > 0):
                    v[i] = 0.0
                self.limits |= proto.STATUS_LIMIT_1 if i == 0 else proto.STATUS_LIMIT_2
        self.time += dt

    def measure(self) -> tuple[float, float, float, float, float, float]:
        """Sensors: encoder-quantised x, noisy v and contact force f = (x1, v1, x2, v2, f1, f2)."""
        p, g = self.p, self.rng.gauss
        q = p.encoder_resolution
        fe = self.contact_force()
        return (round(self.x[0] / q) * q, self.v[0] + p.velocity_noise * g(0.0, 1.0),
                round(self.x[1] / q) * q, self.v[1] + p.velocity_noise * g(0.0, 1.0),
                float(fe[0]) + p.force_noise * g(0.0, 1.0), float(fe[1]) + p.force_noise * g(0.0, 1.0))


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


class Emulator:
    """The device process: UDP server, device model, watchdog, fault injection, log."""

    def __init__(self, bind=("127.0.0.1", proto.DEFAULT_PORT), params: DeviceParameters | None = None,
                 seed: int = 0, watchdog_ms: float = 5.0, watchdog_lead_ms: float = 1.0,
                 faults: FaultInjection | None = None, log=None):
        if not watchdog_ms > 0 or not 0 <= watchdog_lead_ms < watchdog_ms:
            raise ValueError(f"need watchdog_ms > 0 and 0 ≤ watchdog_lead_ms < watchdog_ms, got "
                             f"{watchdog_ms!r}, {watchdog_lead_ms!r}")
        self.device = ThrustTubeDevice(params, seed)
        self.faults = faults or FaultInjection()
        self.fault_rng = random.Random(seed + 1)
        self.watchdog = watchdog_ms / 1e3
        self.watchdog_wake = (watchdog_ms - watchdog_lead_ms) / 1e3
        self.filter = proto.CommandFilter()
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
        for attr, bit, what in (("estop_at", proto.STATUS_ESTOP, "e-stop pressed"),
                                ("fault_at", proto.STATUS_FAULT, "drive fault")):
            at = getattr(f, attr)
            if at is not None and not self.latched & bit and self.device.time >= at:
                self.latched |= bit
                self.device.disable()
                self.enabled = False
                self.log(f"injected {what} at device time {self.device.time:.6f}: force disabled (latched)", now)

    def _watchdog(self, now: float) -> None:
        if self.last_command is None or self.tripped or now < self.last_command + self.watchdog_wake:
            return
        self._advance_to(now)  # held force acted until now
        self.device.disable()
        self.enabled = False
        self.tripped = True
        self.trips += 1
        gap = now - self.last_command
        self.log(f"watchdog_trip last_command={self.last_command:.6f} zeroed={now:.6f} gap_ms={gap * 1e3:.3f}"
                 f" limit_ms={self.watchdog * 1e3:g}: no command, force zeroed", now)

    def _reject(self, reason: str, peer, now: float) -> None:
        self.counters.reject(reason)
        self._logged[reason] += 1
        if self._logged[reason] <= 3:  # the counters carry the rest
            self.log(f"rejected datagram from {peer[0]}:{peer[1]}: {reason}", now)

    def _handle(self, data: bytes, peer, now: float) -> None:
        try:
            cmd = proto.parse(data, proto.TYPE_COMMAND)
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
            self.log(f"session {cmd.session:#010x} opened by {peer[0]}:{peer[1]}", now)
        elif cmd.seq > old_seq + 1:
            self.counters.gaps += cmd.seq - old_seq - 1
        if self.faults.drop_commands and self.fault_rng.random() < self.faults.drop_commands:
            return  # lost on the way in (after the filter: the sequence number is spent)
        self.counters.accepted += 1
        self._advance_to(now)
        self.last_command = now
        self.watchdog_seen, self.tripped = self.tripped, False
        stop = cmd.flags & (proto.FLAG_FAULT | proto.FLAG_FINAL)
        if stop or not cmd.flags & proto.FLAG_ENABLE or self.latched:
            self.device.disable()
            self.enabled = False
            if stop:
                self.log(f"{'final' if cmd.flags & proto.FLAG_FINAL else 'fault'} command seq {cmd.seq} "
                         f"t={cmd.t:.6f}: force zeroed", now)
        else:
            self.device.set_force(cmd.u1, cmd.u2)
            self.enabled = True
        self._reply(cmd, peer, now)
        if cmd.flags & proto.FLAG_FINAL:
            self.filter.close()
            self.last_command = None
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
        data = proto.pack_state(state)
        f, rnd = self.faults, self.fault_rng.random
        if f.drop and rnd() < f.drop:
            return
        if f.corrupt and rnd() < f.corrupt:
            i = self.fault_rng.randrange(len(data))
            data = data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:]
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
            timeout = None if not wake else max(0.0, min(wake) - now)
            ready, _, _ = select.select([self.sock], [], [], timeout)
            now = time.monotonic()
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

    def summary(self) -> dict:
        return {"address": f"{self.address[0]}:{self.address[1]}", "watchdog_trips": self.trips,
                "device_time": self.device.time, **self.counters.as_dict()}

    def close(self) -> None:
        self.sock.close()


def simulate_device_loop(settings, stop_time: float, step_size: float = 1e-3,
                         params: DeviceParameters | None = None, seed: int = 0, signal_fn=None,
                         a_star=None, b_star=None, prefilter: bool = True) -> dict:
    """Pure simulation: controller + reference model + this device model in one loop, no transport.

    Same sampled-data semantics as `escmrac.masters.monolithic.simulate` with the device in place
    of Plant + ContactEnvironment: at tick k the controller reads the device's sensors y_k
    (quantised, noisy), u_k is held by the device over [t_k, t_k + h). Returns arrays ``time``,
    ``state`` (measured), ``ref_state``, ``u``, ``f`` (measured force).
    """
    from escmrac.controllers import presets
    from escmrac.controllers.escmrac import EscMracController
    from escmrac.fmus.models.reference import EngravingDemonstration, ReferenceModel

    settings.h = step_size
    ctrl = EscMracController(settings)
    dev = ThrustTubeDevice(params, seed)
    ref = ReferenceModel(presets.A_STAR_PAPER if a_star is None else a_star,
                         presets.B_STAR_PAPER if b_star is None else b_star, prefilter)
    sig = signal_fn or EngravingDemonstration()
    n = int(round(stop_time / step_size))
    out = {"time": np.arange(n + 1) * step_size, "state": np.zeros((n + 1, 4)), "ref_state": np.zeros((n + 1, 4)),
           "u": np.zeros((n + 1, 2)), "f": np.zeros((n + 1, 2))}
    ref.r = sig(0.0)
    for k in range(n + 1):
        r_k = sig(k * step_size)
        y = dev.measure()
        acc = ref.derivative()[[1, 3]]
        c = ctrl.step(np.array(y[:4]), ref.state, acc)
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

ADAPTER_MODULE = "escmrac.fmus.slaves.escmrac_thrusttube_adapter"
HIL_SSD = "engraving_hil.ssd"


def build_hil_ssp(fmu_dir, output_path):
    """Build the ThrustTubeAdapter FMU (and the five components if missing) into `fmu_dir` and
    pack ``ssp/engraving_hil.ssd`` with its parameter sets into `output_path` (.ssp)."""
    from pathlib import Path

    from escmrac.fmus.build import FMUS, build_fmu, build_fmus
    from escmrac.masters.ssp_write import SYSTEM_DIR, build_ssp

    fmu_dir = Path(fmu_dir)
    missing = [n for n in ("ReferenceSignal", "ReferenceModel", "EscMracController")
               if not (fmu_dir / f"{n}.fmu").is_file()]
    if missing:
        build_fmus(fmu_dir, [n for n in missing if n in FMUS])
    build_fmu(ADAPTER_MODULE, fmu_dir)
    return build_ssp(fmu_dir, output_path, SYSTEM_DIR / HIL_SSD)


class EmulatorProcess:
    """`escmrac thrusttube-emulator` started as a separate process on a free loopback port.

    ``args``: extra command-line options; the event log goes to ``log_path``. The constructor
    returns once the emulator prints that it listens (``.port``).
    """

    def __init__(self, *args: str, log_path=None, timeout: float = 20.0):
        import subprocess
        import tempfile

        self.log_path = log_path or tempfile.mkstemp(prefix="thrusttube-", suffix=".log")[1]
        cmd = [sys.executable, "-m", "escmrac.cli", "thrusttube-emulator", "--bind", "127.0.0.1:0",
               "--log", str(self.log_path), *args]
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


# ---------------------------------------------------------------------------------------------
# command line


def parse_address(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """'HOST:PORT' or 'PORT' -> (host, port); ValueError naming the problem."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = default_host, text
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"--bind {text!r}: port {port!r} is not a number") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"--bind {text!r}: port must be 0..65535")
    return host or default_host, number


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "thrusttube-emulator", help="emulate the ThrustTube device for HIL runs (UDP, loopback by default)",
        description="Play the 2-DoF ThrustTube haptic device of the HIL protocol (docs/hil.md): mass, viscous "
                    "and Coulomb friction per axis, plasticine contact, encoder quantisation, seeded sensor "
                    "noise, watchdog, fault injection. Prints 'listening on HOST:PORT' when ready.")
    p.add_argument("--bind", default=f"127.0.0.1:{proto.DEFAULT_PORT}", metavar="HOST:PORT",
                   help="address to listen on (default 127.0.0.1:%(default)s; port 0 picks a free one)")
    p.add_argument("--seed", type=int, default=0, help="seed of sensor noise and fault injection")
    p.add_argument("--watchdog-ms", type=float, default=5.0,
                   help="zero force at most this long after the last valid command (default 5)")
    p.add_argument("--watchdog-lead-ms", type=float, default=1.0,
                   help="arm the watchdog this much earlier to absorb the process's wake-up latency")
    p.add_argument("--duration", type=float, default=None, help="exit after this many seconds")
    p.add_argument("--log", default=None, help="append the event log here (default stderr)")
    p.add_argument("--rt-priority", type=int, default=0,
                   help="run with SCHED_FIFO at this priority (needs CAP_SYS_NICE; 0 = normal scheduling)")
    g = p.add_argument_group("device model")
    d = DeviceParameters()
    for name in ("mass", "viscous", "coulomb", "force_max"):
        g.add_argument(f"--{name.replace('_', '-')}", type=float, nargs=2, default=getattr(d, name),
                       metavar=("AXIS1", "AXIS2"), help=f"default {getattr(d, name)}")
    for name in ("k_e", "d_e", "depth_scale", "encoder_resolution", "velocity_noise", "force_noise",
                 "coulomb_velocity", "substep"):
        g.add_argument(f"--{name.replace('_', '-')}", type=float, default=getattr(d, name),
                       help=f"default {getattr(d, name)}")
    f = p.add_argument_group("fault injection (rates per datagram, 0..1)")
    for name in ("drop", "drop_commands", "duplicate", "corrupt", "delay"):
        f.add_argument(f"--{name.replace('_', '-')}", type=float, default=0.0)
    f.add_argument("--delay-ms", type=float, default=5.0, help="delay of delayed datagrams")
    f.add_argument("--estop-at", type=float, default=None, help="press the e-stop at this device time [s]")
    f.add_argument("--fault-at", type=float, default=None, help="drive fault at this device time [s]")
    p.set_defaults(func=run_cli)


def run_cli(args) -> int:
    host, port = parse_address(args.bind)
    params = DeviceParameters(
        mass=tuple(args.mass), viscous=tuple(args.viscous), coulomb=tuple(args.coulomb),
        force_max=tuple(args.force_max), k_e=args.k_e, d_e=args.d_e, depth_scale=args.depth_scale,
        encoder_resolution=args.encoder_resolution, velocity_noise=args.velocity_noise,
        force_noise=args.force_noise, coulomb_velocity=args.coulomb_velocity, substep=args.substep)
    faults = FaultInjection(drop=args.drop, drop_commands=args.drop_commands, duplicate=args.duplicate,
                            corrupt=args.corrupt, delay=args.delay, delay_ms=args.delay_ms,
                            estop_at=args.estop_at, fault_at=args.fault_at)
    log = open(args.log, "a", buffering=1) if args.log else None
    emu = Emulator((host, port), params, args.seed, args.watchdog_ms, args.watchdog_lead_ms, faults, log)
    sched = set_realtime_priority(args.rt_priority)

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    emu.log(f"listening on {emu.address[0]}:{emu.address[1]} ({sched}; watchdog {args.watchdog_ms:g} ms; "
            f"device {json.dumps(asdict(params))}; faults {json.dumps(asdict(faults))})")
    print(f"listening on {emu.address[0]}:{emu.address[1]}", flush=True)
    try:
        emu.serve(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        emu.log("stopped: " + json.dumps(emu.summary()))
        print(json.dumps(emu.summary()), flush=True)
        emu.close()
        if log:
            log.close()
    return 0
