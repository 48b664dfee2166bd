"""The emulated ThrustTube device: its physics against closed forms, its sensors, and the emulator
process's watchdog, fault injection and e-stop over real UDP on loopback."""

from __future__ import annotations

import math
import re
import socket
import time

import numpy as np
import pytest

from escmrac.fmus.hil import protocol as proto
from escmrac.fmus.hil.emulator import DeviceParameters, EmulatorProcess, ThrustTubeDevice
from realtime_helpers import realtime_bound

# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = pytest.mark.serial

QUIET = dict(velocity_noise=0.0, force_noise=0.0, encoder_resolution=1e-12)
#: Two independent axes (no mechanical cross-coupling): the closed forms below are per axis.
UNCOUPLED = dict(cross_stiffness=0.0, cross_damping=0.0)


def test_free_axis_follows_the_closed_form_of_mass_and_viscous_friction():
    """m v' = F − b v (no Coulomb, out of contact): v = F/b (1 − e^{−bt/m}),
    x = F/b (t − m/b (1 − e^{−bt/m}))."""
    p = DeviceParameters(
        mass=(2.0, 0.5),
        viscous=(3.0, 1.5),
        coulomb=(0.0, 0.0),
        stiction=(0.0, 0.0),
        travel=((-1, 1), (-1, 1)),
        **UNCOUPLED,
        **QUIET,
    )
    dev = ThrustTubeDevice(p)
    force = (-0.3, 0.2)  # axis 1 pulls away from the material: no contact
    dev.set_force(*force)
    for _ in range(1000):
        dev.advance(1e-3)
    t = 1.0
    for i in range(2):
        m, b, f = p.mass[i], p.viscous[i], force[i]
        v = f / b * (1 - math.exp(-b * t / m))
        x = f / b * (t - m / b * (1 - math.exp(-b * t / m)))
        assert dev.v[i] == pytest.approx(v, rel=1e-3)
        assert dev.x[i] == pytest.approx(x, rel=1e-3)


def test_coulomb_friction_sets_the_sliding_speed_and_holds_below_breakaway():
    p = DeviceParameters(
        coulomb=(0.1, 0.1), stiction=(0.12, 0.12), travel=((-1, 1), (-1, 1)), **UNCOUPLED, **QUIET
    )
    dev = ThrustTubeDevice(p)
    dev.set_force(-0.4, 0.1)  # axis 1 above breakaway (0.12 N), axis 2 below
    for _ in range(3000):
        dev.advance(1e-3)
    b = p.viscous[0]
    assert dev.v[0] == pytest.approx((-0.4 + 0.1) / b, rel=1e-3)  # F = b v + F_c sign(v), v ≫ v_s
    assert dev.v[1] == 0.0 and dev.x[1] == 0.0  # stiction: stuck, not creeping


def test_tool_pushed_into_the_plasticine_comes_to_rest_in_a_groove_and_leaves_it():
    """Quasi-statics of the device + plasticine: pushed with F the axis stops where the contact
    force balances F within the stiction band, the groove stays when the tool is pulled out."""
    p = DeviceParameters(**QUIET)
    dev = ThrustTubeDevice(p)
    dev.set_force(3.0, 0.0)
    dev.advance(20.0)  # the groove creeps (flow time constant F_y/(H v0) = 2 s) to its end
    f1, _ = dev.contact_force()
    assert abs(dev.v[0]) < 1e-6 and abs(3.0 - f1) <= p.stiction[0] + 1e-6
    groove = dev.contact.plastic_depth
    assert 0 < groove < dev.x[0]
    dev.set_force(-3.0, 0.0)
    for _ in range(2000):
        dev.advance(1e-3)
    assert dev.x[0] < 0 and dev.contact_force() == (0.0, 0.0)
    assert dev.contact.plastic_depth == pytest.approx(groove, rel=1e-6)  # unloading: no more flow


def test_sensors_are_quantised_noisy_and_seeded():
    p = DeviceParameters(encoder_resolution=1e-6, velocity_noise=2e-5, force_noise=1e-3)
    a, b, c = ThrustTubeDevice(p, seed=5), ThrustTubeDevice(p, seed=5), ThrustTubeDevice(p, seed=6)
    for dev in (a, b, c):
        dev.x = [1.23456789e-3, -4.4444e-4]
    ya = np.array([a.measure() for _ in range(4000)])
    yb = np.array([b.measure() for _ in range(4000)])
    yc = np.array([c.measure() for _ in range(4000)])
    assert np.array_equal(ya, yb) and not np.array_equal(ya, yc)
    for col, true in ((0, 1.23456789e-3), (2, -4.4444e-4)):
        assert np.all(np.abs(ya[:, col] - true) <= 0.5e-6 + 1e-18)
        assert np.allclose(np.round(ya[:, col] / 1e-6), ya[:, col] / 1e-6, atol=1e-9, rtol=0)
    assert np.std(ya[:, 1]) == pytest.approx(2e-5, rel=0.1) and np.std(ya[:, 4]) == pytest.approx(
        1e-3, rel=0.1
    )
    f_true = a.contact_force()[0]
    assert np.mean(ya[:, 4]) == pytest.approx(f_true, abs=1e-4)


def test_travel_end_is_a_hard_stop_with_a_limit_switch():
    p = DeviceParameters(travel=((-0.02, 0.02), (-0.001, 0.001)), **QUIET)
    dev = ThrustTubeDevice(p)
    dev.set_force(0.0, 3.0)
    for _ in range(500):
        dev.advance(1e-3)
    assert dev.x[1] == 0.001 and dev.v[1] == 0.0 and dev.limits == proto.STATUS_LIMIT_2
    dev.set_force(50.0, 0.0)
    assert dev.force[0] == p.force_max[0] and dev.clamped  # the drive's own limit


# ---------------------------------------------------------------------------------------------
# the emulator process


class Client:
    """A hand-made adapter: one session of valid commands."""

    def __init__(self, port, timeout=0.5):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", port))
        self.sock.settimeout(timeout)
        self.seq = 0

    def send(self, t, u1=0.0, u2=0.0, flags=proto.FLAG_ENABLE, wait=True):
        self.seq += 1
        self.sock.send(proto.pack_command(proto.Command(42, self.seq, t, u1, u2, flags)))
        if not wait:
            return None
        while True:  # skip what fault injection adds; return this command's answer or None
            try:
                data = self.sock.recv(2048)
            except socket.timeout:
                return None
            try:
                s = proto.parse(data, proto.TYPE_STATE)
            except proto.ProtocolError:
                continue
            if s.seq == self.seq:
                return s

    def close(self):
        self.sock.close()


def watchdog_trips(log: str):
    return [
        (float(a), float(b), float(g))
        for a, b, g in re.findall(r"watchdog_trip last_command=([\d.]+) zeroed=([\d.]+) gap_ms=([\d.]+)", log)
    ]


@pytest.mark.slow
@pytest.mark.realtime
def test_watchdog_zeroes_the_force_within_5_ms_of_the_last_command():
    # the device program runs its watchdog at real-time priority (as a drive's firmware does);
    # without the privilege the emulator says so in its log and runs normally
    with EmulatorProcess("--rt-priority", "50", "--verbose") as emu:  # every trip logged
        c = Client(emu.port)
        try:
            c.send(0.0, flags=proto.FLAG_HELLO)
            t0 = time.perf_counter()
            k = 0
            while time.perf_counter() - t0 < 0.2:  # -0.05 N at ~1 kHz, then silence
                k += 1
                assert c.send(k * 1e-3, u1=-0.05).status & proto.STATUS_ENABLED
                time.sleep(0.001)
            sent_last = time.monotonic()
            time.sleep(0.3)
            # the probe ends the session (FINAL): an accepted command would arm the watchdog again,
            # and it would trip once more if reading the log took more than 5 ms
            s = c.send((k + 1) * 1e-3, u1=0.0, flags=proto.FLAG_FINAL)
        finally:
            c.close()
        log = emu.log()
        summary = emu.stop()
    trips = watchdog_trips(log)
    assert trips and summary["watchdog_trips"] == len(trips), log
    # The last trip is the one after the commands stopped. Earlier ones come from stalls of this
    # machine (a virtual one, shared) that froze the sender for > 4 ms, and usually the emulator too.
    last, zeroed, gap = trips[-1]
    # the emulator's clock is this process's CLOCK_MONOTONIC; 1 s: this process may stall that long
    # between the last answer and stamping it on a loaded machine
    assert sent_last - 1.0 < last <= sent_last
    assert zeroed - last == pytest.approx(gap / 1e3, abs=2e-6)
    assert s.status & proto.STATUS_WATCHDOG  # the next answer reports the trip
    # what the device did physically: test_watchdog_measured_on_the_device_motion_...
    realtime_bound(gap, 5.0, "emulator log: force zeroed", "ms after the last command")


WATCHDOG_PUSH = -3.0  # N on axis 1, above its breakaway friction (away from the material: no contact)


def position_after(x0, v0, hold, until):
    """x1 at ``until`` [s] of the device model from (x0, v0) with WATCHDOG_PUSH held ``hold`` [s],
    then zero."""
    dev = ThrustTubeDevice(DeviceParameters(**QUIET, x0=(x0, v0, 0.0, 0.0)))
    dev.set_force(WATCHDOG_PUSH, 0.0)
    dev.advance(min(hold, until))
    dev.disable()
    dev.advance(until - min(hold, until))
    return dev.x[0]


def measured_hold(watchdog_ms):
    """(force hold [s] that explains the device's position, prediction band, measured x1, tolerance).

    One push command, then silence; 300 ms later a disabled command reads where the device got to.
    The hold is found by bisection on the device model integrated from the push's answered state.
    """
    with EmulatorProcess("--rt-priority", "50", "--watchdog-ms", str(watchdog_ms)) as emu:
        c = Client(emu.port)
        try:
            c.send(0.0, flags=proto.FLAG_HELLO)
            pushed = c.send(1e-3, u1=WATCHDOG_PUSH)  # the state at the device's receipt of the push
            time.sleep(0.3)
            later = c.send(2e-3, flags=0)  # disabled: reads the state, commands nothing
        finally:
            c.close()
        emu.stop()
    until = later.device_time - pushed.device_time
    lo, hi = 0.0, until
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if position_after(pushed.x1, pushed.v1, mid, until) > later.x1:  # pushing towards -x
            lo = mid
        else:
            hi = mid
    band = (
        position_after(pushed.x1, pushed.v1, 0.0, until),
        position_after(pushed.x1, pushed.v1, 5e-3, until),
    )
    # encoder on both readings, 3 sigma of the velocity noise over m/b of coasting, Euler chunking
    p = DeviceParameters()
    tol = 2 * p.encoder_resolution + 3 * p.velocity_noise * p.mass[0] / p.viscous[0] + 2e-6
    return 0.5 * (lo + hi), band, later.x1, tol


@pytest.mark.slow
@pytest.mark.realtime
def test_watchdog_measured_on_the_device_motion_zeroes_the_force_within_5_ms():
    # Independent of the emulator's own log: where the axis coasted to after the commands
    # stopped, against the device model with the force zeroed 0 and 5 ms after the last command.
    hold, (x_zero_at_once, x_zero_at_5ms), x1, tol = measured_hold(5.0)
    assert x_zero_at_5ms - tol <= x1, (hold, x1, x_zero_at_5ms)  # no more push than 5 ms of it
    assert x1 <= x_zero_at_once + tol  # and the push did act: the device is not frozen
    print(f"watchdog: force zeroed {hold * 1e3:.3f} ms after the last command (from the motion)")
    realtime_bound(hold * 1e3, 5.0, "force zeroed (from the device's motion)", "ms after the last command")


@pytest.mark.slow
def test_watchdog_measurement_sees_a_50_ms_watchdog():
    # The same measurement against a device whose watchdog is 50 ms: it must tell it from 5 ms
    # (the 5 ms test's check fails here) and find the hold near 50 ms - the 1 ms wake-up lead.
    hold, (_, x_zero_at_5ms), x1, tol = measured_hold(50.0)
    assert x1 < x_zero_at_5ms - 20 * tol, (hold, x1, x_zero_at_5ms)
    assert 0.045 <= hold <= 0.049 + 0.03, hold  # + slack for a stalled emulator on a loaded machine


QUIET_ARGS = ("--velocity-noise", "0", "--force-noise", "0", "--encoder-resolution", "1e-12")


@pytest.mark.one_case_quick
@pytest.mark.parametrize(
    "answering, caught_up",
    [
        (("--catch-up-ms", "0"), False),  # integrate on arrival only
        (("--catch-up-ms", "0.25"), True),  # the default: integrated up to 0.25 ms before each command is due
        (("--spin-ms", "0.5"), True),  # and then polled for it
    ],
)
def test_a_quick_answer_is_the_same_physics(answering, caught_up):
    # however the emulator splits the integration between datagrams, the device is the model
    # integrated with the held force: 0.2 s of a constant push, against one advance from the
    # push's answered state to the last answer's device time
    push = (-1.5, 2.5)  # N: away from the material (no contact), above breakaway on both axes
    # a watchdog of 1 s: a stall of this process (a loaded machine) must not zero the push
    with EmulatorProcess(*QUIET_ARGS, "--watchdog-ms", "1000", *answering) as emu:
        c = Client(emu.port)
        try:
            c.send(0.0, flags=proto.FLAG_HELLO)
            first = c.send(1e-3, *push)
            t0, k = time.perf_counter(), 1
            while time.perf_counter() - t0 < 0.2:
                k += 1
                last = c.send(k * 1e-3, *push)
                time.sleep(0.001)
            c.send((k + 1) * 1e-3, flags=proto.FLAG_FINAL)
        finally:
            c.close()
        summary = emu.stop()
    assert (summary["catch_ups"] > 0) is caught_up and summary["watchdog_trips"] == 0, summary
    dev = ThrustTubeDevice(DeviceParameters(**QUIET, x0=(first.x1, first.v1, first.x2, first.v2)))
    dev.set_force(*push)
    dev.advance(last.device_time - first.device_time)
    # semi-implicit Euler on another substep grid: the difference is of order h² a/2 per substep
    assert (last.x1, last.v1, last.x2, last.v2) == pytest.approx(dev.state, rel=1e-3, abs=1e-7)


@pytest.mark.slow
def test_fault_injection_is_survived_by_the_link_and_counted():
    args = [
        "--seed",
        "3",
        "--drop",
        "0.1",
        "--duplicate",
        "0.1",
        "--corrupt",
        "0.1",
        "--delay",
        "0.05",
        "--delay-ms",
        "3",
    ]
    with EmulatorProcess(*args) as emu:
        link = proto.DeviceLink("127.0.0.1", emu.port, receive_timeout=0.5, retry_interval=0.002)
        try:
            link.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO)
            for k in range(300):
                s = link.exchange((k + 1) * 1e-3, 0.0, 0.0, proto.FLAG_ENABLE)
                assert s.session == link.session and s.seq > 0
            link.send_final(0.301)
            time.sleep(0.05)  # let the emulator take the FINAL before it is stopped
        finally:
            link.close()
        summary = emu.stop()
    c = link.counters
    assert c.accepted == 301
    assert c.retries > 0  # drops and delays are recovered by re-sending
    assert c.rejected["bad_checksum"] > 0  # corrupted datagrams
    assert c.rejected["duplicate"] > 0  # duplicated datagrams
    assert c.rejected["stale"] + c.rejected["out_of_order"] + c.rejected["duplicate"] > 0
    assert summary["rejected"] == 0 and summary["accepted"] == 301 + c.retries + 1


@pytest.mark.slow
def test_estop_disables_the_force_and_is_reported():
    with EmulatorProcess("--estop-at", "0.5") as emu:
        c = Client(emu.port)
        try:
            assert not c.send(0.0, flags=proto.FLAG_HELLO).status & proto.STATUS_ESTOP
            time.sleep(0.6)
            s = c.send(1e-3, u1=2.0)
            v0 = s.v1
            time.sleep(0.003)
            s2 = c.send(2e-3, u1=2.0)
        finally:
            c.close()
        log = emu.log()
        emu.stop()
    assert s.status & proto.STATUS_ESTOP and not s.status & proto.STATUS_ENABLED
    assert s2.status & proto.STATUS_ESTOP and abs(s2.v1 - v0) < 1e-3  # 2 N for 3 ms would add 6 mm/s
    assert "e-stop pressed" in log


@pytest.mark.one_case_quick
@pytest.mark.parametrize("verbose", [False, True])
def test_watchdog_trips_are_logged_once_per_session_unless_verbose(verbose):
    """A late master trips the watchdog over and over: the log says the first trip of the session
    in full and the count when it ends, not a line a trip (--verbose: a line a trip)."""
    trips = 8
    with EmulatorProcess(*(["--verbose"] if verbose else [])) as emu:
        c = Client(emu.port)
        try:
            c.send(0.0, flags=proto.FLAG_HELLO)
            for k in range(1, trips + 1):
                assert c.send(k * 1e-3, u1=-0.01) is not None
                time.sleep(0.03)  # far beyond the 5 ms watchdog: one trip each
            c.send((trips + 1) * 1e-3, flags=proto.FLAG_FINAL)
        finally:
            c.close()
        summary = emu.stop()
        log = emu.log()
    assert summary["watchdog_trips"] == trips, summary
    assert len(watchdog_trips(log)) == (trips if verbose else 1), log
    assert (f"session 0x0000002a: watchdog tripped {trips} times" in log) is not verbose, log
