"""The emulated ThrustTube device: its physics against closed forms, its sensors, and the emulator
process's watchdog, fault injection and e-stop over real UDP on loopback."""

from __future__ import annotations

import math
import re
import socket
import time

import numpy as np
import pytest

from escmrac.fmus.models import hil_protocol as proto
from escmrac.fmus.models.environment import UnilateralContact
from escmrac.masters.thrusttube_emulator import DeviceParameters, EmulatorProcess, ThrustTubeDevice

QUIET = dict(velocity_noise=0.0, force_noise=0.0, encoder_resolution=1e-12)


def test_free_axis_follows_the_closed_form_of_mass_and_viscous_friction():
    """m v' = F − b v (no Coulomb, out of contact): v = F/b (1 − e^{−bt/m}), x = F/b (t − m/b (1 − e^{−bt/m}))."""
    p = DeviceParameters(mass=(2.0, 0.5), viscous=(3.0, 1.5), coulomb=(0.0, 0.0), travel=((-1, 1), (-1, 1)), **QUIET)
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
    p = DeviceParameters(coulomb=(0.1, 0.1), travel=((-1, 1), (-1, 1)), **QUIET)
    dev = ThrustTubeDevice(p)
    dev.set_force(-0.4, 0.05)  # axis 1 above breakaway (0.1 N), axis 2 below
    for _ in range(3000):
        dev.advance(1e-3)
    b = p.viscous[0]
    assert dev.v[0] == pytest.approx((-0.4 + 0.1) / b, rel=1e-3)  # F = b v + F_c sign(v)
    creep = p.coulomb_velocity * math.atanh(0.05 / 0.1)  # tanh-smoothed stiction: a creep, not F/b
    assert abs(dev.v[1]) < 1.01 * creep < 0.01 * 0.05 / b


def test_contact_is_the_unilateral_plasticine_model():
    """The inlined contact force equals UnilateralContact.force along a trajectory into the material."""
    p = DeviceParameters(coulomb=(0.0, 0.0), **QUIET)
    dev = ThrustTubeDevice(p)
    contact = UnilateralContact(p.k_e, p.d_e, p.depth_scale)
    x, v = np.zeros(2), np.zeros(2)
    force = np.array([0.05, 0.02])
    dev.set_force(*force)
    h = p.substep
    for _ in range(4000):  # reference: the same semi-implicit Euler with the model's force
        fe = contact.force(x, v)
        v = v + h * (force - np.array(p.viscous) * v - fe) / np.array(p.mass)
        x = x + h * v
        dev.advance(h)
    assert x[0] > 1e-3  # in contact, stiffening
    assert np.allclose(dev.x, x, rtol=1e-12, atol=0) and np.allclose(dev.v, v, rtol=1e-12, atol=0)
    assert np.allclose(dev.contact_force(), contact.force(x, v), rtol=1e-12)
    dev.set_force(-1.0, 0.0)
    for _ in range(2000):
        dev.advance(1e-3)
    assert dev.x[0] < 0 and np.all(dev.contact_force() == 0.0)  # out of the material: no force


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
    assert np.std(ya[:, 1]) == pytest.approx(2e-5, rel=0.1) and np.std(ya[:, 4]) == pytest.approx(1e-3, rel=0.1)
    f_true = a.contact_force()[0]
    assert np.mean(ya[:, 4]) == pytest.approx(f_true, abs=1e-4)


def test_travel_end_is_a_hard_stop_with_a_limit_switch():
    p = DeviceParameters(travel=((-0.02, 0.02), (-0.001, 0.001)), **QUIET)
    dev = ThrustTubeDevice(p)
    dev.set_force(0.0, 1.0)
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
    return [(float(a), float(b), float(g)) for a, b, g in
            re.findall(r"watchdog_trip last_command=([\d.]+) zeroed=([\d.]+) gap_ms=([\d.]+)", log)]


def test_watchdog_zeroes_the_force_within_5_ms_of_the_last_command():
    # the device program runs its watchdog at real-time priority (as a drive's firmware does);
    # without the privilege the emulator says so in its log and runs normally
    with EmulatorProcess("--rt-priority", "50") as emu:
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
            s = c.send((k + 1) * 1e-3, u1=0.0)
        finally:
            c.close()
        log = emu.log()
        summary = emu.stop()
    trips = watchdog_trips(log)
    assert trips and summary["watchdog_trips"] == len(trips), log
    # The last trip is the one after the commands stopped. Earlier ones come from stalls of this
    # machine (a virtual one, shared) that froze the sender for > 4 ms, and usually the emulator too.
    last, zeroed, gap = trips[-1]
    assert sent_last - 0.05 < last <= sent_last  # the emulator's clock is this process's CLOCK_MONOTONIC
    assert zeroed - last == pytest.approx(gap / 1e3, abs=2e-6)
    assert gap <= 5.0, f"force zeroed {gap} ms after the last command:\n{log}"
    assert s.status & proto.STATUS_WATCHDOG  # the next answer reports the trip
    # -0.05 N held through the silence would slide at (0.05 - 0.02)/3 = 0.01 m/s; zeroed, Coulomb
    # friction stops the axis
    assert abs(s.v1) < 0.002


def test_fault_injection_is_survived_by_the_link_and_counted():
    args = ["--seed", "3", "--drop", "0.1", "--duplicate", "0.1", "--corrupt", "0.1", "--delay", "0.05",
            "--delay-ms", "3"]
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
