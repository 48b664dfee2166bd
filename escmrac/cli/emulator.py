"""``escmrac thrusttube-emulator``: the parser; the device program is `escmrac.fmus.hil.emulator`."""

from __future__ import annotations

import json
import os
import signal
from dataclasses import asdict

from ..fmus.hil import protocol as proto
from ..fmus.hil.emulator import DeviceParameters, Emulator, FaultInjection
from ..fmus.hil.scheduling import set_realtime_priority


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


#: Device-model options (escmrac.fmus.hil.device.DeviceParameters fields; plasticine: its defaults).
AXIS_PARAMETERS = ("mass", "viscous", "coulomb", "stiction", "stribeck_velocity", "force_max")
SCALAR_PARAMETERS = (
    "encoder_resolution",
    "velocity_noise",
    "force_noise",
    "substep",
    "cross_stiffness",
    "cross_damping",
    "gravity",
)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "thrusttube-emulator",
        help="emulate the ThrustTube device for HIL runs (UDP, loopback by default)",
        description="Play the 2-DoF ThrustTube haptic device of the HIL protocol (docs/hil.md): mass, "
        "viscous and Stribeck friction with stiction per axis, engraving plasticine, encoder quantisation, "
        "seeded sensor noise, watchdog, fault injection. Prints 'listening on HOST:PORT' when ready.",
    )
    p.add_argument(
        "--bind",
        default=f"127.0.0.1:{proto.DEFAULT_PORT}",
        metavar="HOST:PORT",
        help="address to listen on (default %(default)s; port 0 picks a free one)",
    )
    p.add_argument(
        "--key-file",
        metavar="FILE",
        help="pre-shared key of protocol version 2 (HMAC-SHA-256), the same file the adapter's "
        f"key_file names (default: ${proto.KEY_ENV}); see docs/hil.md",
    )
    p.add_argument(
        "--insecure-v1",
        action="store_true",
        help="speak the unauthenticated protocol version 1 instead (anyone who can send a datagram "
        "can command force): for device programs that speak only version 1",
    )
    p.add_argument("--make-key", metavar="FILE", help="write a new random key file (mode 600) and exit")
    p.add_argument("--seed", type=int, default=0, help="seed of sensor noise and fault injection")
    p.add_argument(
        "--watchdog-ms",
        type=float,
        default=5.0,
        help="zero force at most this long after the last valid command (default 5)",
    )
    p.add_argument(
        "--watchdog-lead-ms",
        type=float,
        default=1.0,
        help="arm the watchdog this much earlier to absorb the process's wake-up latency",
    )
    p.add_argument(
        "--catch-up-ms",
        type=float,
        default=0.25,
        help="integrate the device up to this long before the next command is due, so the answer "
        "is quick (default 0.25; 0 = integrate only on arrival)",
    )
    p.add_argument(
        "--spin-ms",
        type=float,
        default=0.0,
        help="after that, poll the socket without sleeping for up to this long past the due time "
        "(no wake-up latency; costs a core while it polls; default 0 = off)",
    )
    p.add_argument("--duration", type=float, default=None, help="exit after this many seconds")
    p.add_argument("--log", default=None, help="append the event log here (default stderr)")
    p.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="log every watchdog trip with its time stamps (default: the first of each session, "
        "then their count when the session ends)",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="run with SCHED_FIFO at this priority (needs CAP_SYS_NICE; 0 = normal scheduling)",
    )
    g = p.add_argument_group("device model")
    d = DeviceParameters()
    for name in AXIS_PARAMETERS:
        g.add_argument(
            f"--{name.replace('_', '-')}",
            type=float,
            nargs=2,
            default=getattr(d, name),
            metavar=("AXIS1", "AXIS2"),
            help=f"default {getattr(d, name)}",
        )
    for name in SCALAR_PARAMETERS:
        g.add_argument(
            f"--{name.replace('_', '-')}",
            type=float,
            default=getattr(d, name),
            help=f"default {getattr(d, name)}",
        )
    f = p.add_argument_group("fault injection (rates per datagram, 0..1)")
    for name in ("drop", "drop_commands", "duplicate", "corrupt", "delay"):
        f.add_argument(f"--{name.replace('_', '-')}", type=float, default=0.0)
    f.add_argument("--delay-ms", type=float, default=5.0, help="delay of delayed datagrams")
    f.add_argument("--estop-at", type=float, default=None, help="press the e-stop at this device time [s]")
    f.add_argument("--fault-at", type=float, default=None, help="drive fault at this device time [s]")
    p.set_defaults(func=_run)


def _key(args) -> bytes | None:
    """The key the emulator speaks version 2 with, or None for an explicit --insecure-v1."""
    path = args.key_file or os.environ.get(proto.KEY_ENV)
    if args.insecure_v1:
        if args.key_file:
            raise ValueError("--key-file and --insecure-v1 exclude each other")
        return None
    if not path:
        raise ValueError(
            f"no key: give --key-file FILE (or ${proto.KEY_ENV}; make one with --make-key FILE), "
            "or --insecure-v1 for the unauthenticated protocol version 1"
        )
    return proto.load_key(path)


def _run(args) -> int:
    if args.make_key:
        print(f"wrote {proto.make_key(args.make_key)}")
        return 0
    key = _key(args)
    host, port = parse_address(args.bind)
    params = DeviceParameters(
        **{n: tuple(getattr(args, n)) for n in AXIS_PARAMETERS},
        **{n: getattr(args, n) for n in SCALAR_PARAMETERS},
    )
    faults = FaultInjection(
        drop=args.drop,
        drop_commands=args.drop_commands,
        duplicate=args.duplicate,
        corrupt=args.corrupt,
        delay=args.delay,
        delay_ms=args.delay_ms,
        estop_at=args.estop_at,
        fault_at=args.fault_at,
    )
    log = open(args.log, "a", buffering=1) if args.log else None
    emu = Emulator(
        (host, port),
        params,
        args.seed,
        args.watchdog_ms,
        args.watchdog_lead_ms,
        faults,
        log,
        key,
        catch_up_ms=args.catch_up_ms,
        spin_ms=args.spin_ms,
        verbose=args.verbose,
    )
    sched = set_realtime_priority(args.rt_priority)

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    version = "protocol version 1, UNAUTHENTICATED" if key is None else "protocol version 2 (authenticated)"
    emu.log(
        f"listening on {emu.address[0]}:{emu.address[1]} ({version}; {sched}; "
        f"watchdog {args.watchdog_ms:g} ms; "
        f"device {json.dumps(asdict(params))}; faults {json.dumps(asdict(faults))})"
    )
    print(f"listening on {emu.address[0]}:{emu.address[1]}", flush=True)
    try:
        emu.serve(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        emu.end_session_log(emu.filter.session)
        emu.log("stopped: " + json.dumps(emu.summary()))
        print(json.dumps(emu.summary()), flush=True)
        emu.close()
        if log:
            log.close()
    return 0
