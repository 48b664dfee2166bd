"""The HIL end-to-end scenarios: `escmrac run engraving_hil.ssp --realtime` against the emulator
process (real UDP on loopback), each run on a given HIL archive: the Python components'
(tests/fmus/hil/test_hil_loop.py) and the native ones' (test_native_adapter_hil.py). Both ends
read the key of protocol version 2 from $ESCMRAC_HIL_KEY_FILE (the ``hil_key`` fixture)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from realtime_helpers import realtime_bound

from escmrac.fmus.hil.emulator import EmulatorProcess, simulate_device_loop
from escmrac.masters.results import metrics
from escmrac.masters.structure.reader import open_system


RT = ["--rt-priority", "20"]  # master; the emulator gets 30 (ignored where not permitted)


EMU_RT = ("--rt-priority", "30")


# A stall of this (virtual, shared) machine — 10 missed 1 ms deadlines in a row, the default limit —
# ends a real-time run; deadline misses only measure the machine (docs/testing.md), so the tests that
# check tracking or time how soon a lost link is noticed let the run go on through them.
STALLS_DO_NOT_STOP = ("--max-misses", "100000")


# The same stalls can silence the emulator longer than the adapter's 20 ms receive timeout (CI of
# 2026-12-20: a tracking run lost its link at t = 0.029 s, in all three tries). The tests whose
# subject is not that timeout let the link wait through a stall; the frozen-device test, whose
# subject it is, takes 50 ms (still well inside its 100 ms bound).
LINK_WAITS_THROUGH_STALLS = ("-s", "ThrustTubeAdapter.receive_timeout=0.5")


FROZEN_LINK_TIMEOUT_MS = 50


def run_args(ssp, port, out, *extra, pset="hil"):
    return [
        sys.executable,
        "-m",
        "escmrac.cli",
        "run",
        str(ssp),
        "-p",
        pset,
        "--realtime",
        *RT,
        "-q",
        "-o",
        str(out),
        "-s",
        f"ThrustTubeAdapter.port={port}",
        *extra,
    ]


class StampedProcess:
    """A subprocess whose stderr lines are time-stamped (CLOCK_MONOTONIC) as they arrive."""

    def __init__(self, args):
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[tuple[float, str]] = []
        self.stdout = ""
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def wait(self, timeout=60):
        self.stdout = self.proc.stdout.read()
        rc = self.proc.wait(timeout)
        self.exited = time.monotonic()
        self._t.join(5)
        return rc

    def first(self, pattern):
        for t, line in self.lines:
            if re.search(pattern, line):
                return t, line
        return None, None


def wait_for(predicate, timeout=60.0, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def controller_settings(ssp, pset="hil"):
    """The controller's settings in a parameter set, mapped by the controller FMU's own code."""
    from escmrac.fmus.slaves.escmrac_controller import EscMracController as ControllerSlave

    with open_system(ssp, pset) as system:
        params = dict(system.components["EscMracController"].parameters)
    slave = ControllerSlave(instance_name="reference", resources=None)
    for name, value in params.items():
        slave.values[name] = value
    slave.build()
    return slave.model.settings


def x_in_contact(state):
    return state[:, 0].max() > 2e-4  # the surface is x1 = 0: 0.2 mm into the plasticine


def hil_parameter_set_enables_the_pd_superposition(hil_ssp):
    with open_system(hil_ssp, "hil") as system:
        ctrl = system.components["EscMracController"].parameters
        adapter = system.components["ThrustTubeAdapter"].parameters
    assert all(ctrl[f"pd_{g}[{i}]"] > 0 for g in ("kp", "kd") for i in (1, 2))
    assert adapter["address"] == "127.0.0.1" and ctrl["u_max"] == adapter["force_limit[1]"]
    s = controller_settings(hil_ssp)
    assert s.pd_kp == (ctrl["pd_kp[1]"], ctrl["pd_kp[2]"]) and s.pd_kd == (ctrl["pd_kd[1]"], ctrl["pd_kd[2]"])


def no_device_answering_is_one_clear_line(hil_ssp, tmp_path):
    import socket

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens there
    r = subprocess.run(
        run_args(hil_ssp, port, tmp_path, "--stop-time", "1", "-s", "ThrustTubeAdapter.connect_timeout=0.2"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("escmrac run: error: ")]
    assert len(errors) == 1 and f"no device answering at 127.0.0.1:{port}" in errors[0]


def a_realtime_factor_other_than_1_is_refused_before_the_device_hears_anything(hil_ssp, tmp_path):
    """The device runs in real time: a master at another factor would sample it at the wrong
    rate. Refused with one line, and not one datagram reaches the device's port."""
    import socket

    device = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    device.bind(("127.0.0.1", 0))
    device.settimeout(0.2)
    try:
        port = device.getsockname()[1]
        for factor in ("0.5", "2"):
            r = subprocess.run(
                run_args(hil_ssp, port, tmp_path, "--stop-time", "1", "--realtime-factor", factor),
                capture_output=True,
                text=True,
                timeout=120,
            )
            assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
            errors = [ln for ln in r.stderr.splitlines() if ln.startswith("escmrac run: error: ")]
            assert len(errors) == 1, r.stderr
            assert "ThrustTubeAdapter links to a device that runs in real time" in errors[0], errors
            assert f"--realtime-factor must be 1 with it, got {factor}" in errors[0], errors
        try:
            data = device.recv(2048)
        except TimeoutError:
            data = None
        assert data is None, "a datagram reached the device"
    finally:
        device.close()


def hil_run_at_1khz_tracks_like_the_pure_simulation(hil_ssp, tmp_path, pset):
    """The device sets against the emulator in real time agree with the pure device simulation
    (the same device model): RMS error ratio within 0.8–1.25."""
    with EmulatorProcess(*EMU_RT) as emu:
        tracking_run(hil_ssp, tmp_path, emu, pset)


def tracking_run(hil_ssp, out, emu, pset, stop=5.0):
    """One real-time run against ``emu`` that must track like the pure simulation; returns the
    measured state (columns x1, v1, x2, v2)."""
    r = subprocess.run(
        run_args(
            hil_ssp,
            emu.port,
            out,
            "--stop-time",
            str(stop),
            *STALLS_DO_NOT_STOP,
            *LINK_WAITS_THROUGH_STALLS,
            pset=pset,
        ),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    meta = json.loads((out / "results.json").read_text())
    rt = meta["realtime"]
    assert rt["steps"] == round(stop / 1e-3) and rt["factor"] == 1.0 and meta["wall_time_s"] >= stop
    for key in ("latency_ms", "jitter_ms"):
        assert set(rt[key]) == {"mean", "p50", "p99", "max"}
    assert "deadline_misses" in rt and "miss_rate" in rt
    order = meta["step_order"]
    assert order.index("EscMracController") < order.index(
        "ThrustTubeAdapter"
    )  # u_k reaches the device in step k
    data = np.load(out / "results.npz")
    col = lambda name: data[name]  # noqa: E731
    state = np.column_stack([col(f"ThrustTubeAdapter.{n}") for n in ("x1", "v1", "x2", "v2")])
    ref = np.column_stack([col(f"ReferenceModel.{n}") for n in ("x1_ref", "v1_ref", "x2_ref", "v2_ref")])
    t = col("time")
    hil = metrics.rms_error(t, metrics.position_errors(state, ref))
    from escmrac.controllers import presets

    pure = simulate_device_loop(controller_settings(hil_ssp, pset), stop, a_star=presets.A_STAR_EXPERIMENT)
    sim = metrics.rms_error(pure["time"], metrics.position_errors(pure["state"], pure["ref_state"]))
    print(f"rms |e|: HIL {hil * 1e3:.4f} mm, pure simulation {sim * 1e3:.4f} mm (ratio {hil / sim:.3f})")
    assert x_in_contact(state)  # the run did engrave: the tool went into the material
    assert 0.8 <= hil / sim, hil / sim  # not better than the loop without a link
    realtime_bound(hil / sim, 1.25, "rms |e| of the HIL run over the pure simulation's", "x")
    assert int(col("ThrustTubeAdapter.status")[-1]) & 0xFF00 == 0  # no adapter fault
    assert int(col("ThrustTubeAdapter.device_rejected")[-1]) == 0  # the device rejected nothing, so far
    return state


def second_run_against_one_emulator_starts_at_home(hil_ssp, tmp_path, pset="paper-experiment"):
    """Two runs in a row against one emulator: the device program homes the device when the second
    session opens, so the second run starts at the system's start values (x = 0, the tool tip on the
    surface) and tracks like the first, not from where the first run left the tool (issue 23)."""
    with EmulatorProcess(*EMU_RT) as emu:
        first = tracking_run(hil_ssp, tmp_path / "first", emu, pset, stop=2.0)
        assert np.abs(first[-1, [0, 2]]).max() > 1e-4, first[-1]  # the first run left the tool off home
        second = tracking_run(hil_ssp, tmp_path / "second", emu, pset, stop=2.0)
        log = emu.log()
    assert np.abs(second[0, [0, 2]]).max() < 1e-5, second[0]  # within an encoder count or so of x0
    assert log.count("device homed from") == 2, log


def link_loss_stops_the_run_within_100_ms_with_a_clear_error(hil_ssp, tmp_path):
    with EmulatorProcess(*EMU_RT) as emu:
        run = StampedProcess(
            run_args(
                hil_ssp,
                emu.port,
                tmp_path,
                "--stop-time",
                "20",
                *STALLS_DO_NOT_STOP,
                *LINK_WAITS_THROUGH_STALLS,
            )
        )
        wait_for(lambda: "session" in emu.log(), what="the adapter's HELLO")
        time.sleep(1.0)  # stepping in real time now
        assert run.proc.poll() is None, run.lines
        killed = time.monotonic()
        emu.kill()
        rc = run.wait()
    t_err, line = run.first("^escmrac run: error: ")
    assert rc == 1 and t_err is not None, run.lines
    print(
        f"error {1e3 * (t_err - killed):.1f} ms after the kill, "
        f"process exit {1e3 * (run.exited - killed):.1f} ms "
        f"(after saving the samples);\n{line}"
    )
    realtime_bound(t_err - killed, 0.1, "error line after the emulator was killed:")
    assert line.startswith(
        "escmrac run: error: component ThrustTubeAdapter: fmi2DoStep returned discard at t = "
    )
    # the kernel answers "port unreachable" for the dead program: the link is lost at once
    assert "lost link: nothing listening at 127.0.0.1" in line and "zero force commanded" in line
    assert "Traceback" not in "\n".join(text for _, text in run.lines)
    partial = json.loads((tmp_path / "results.partial.json").read_text())
    assert partial["status"] == "failed" and 0.5 < partial["time_reached"] < 20
    assert partial["realtime"]["steps"] == partial["steps_completed"]  # latency figures of the failed run


def frozen_device_gets_the_zero_force_command(hil_ssp, tmp_path):
    """The device program hangs (SIGSTOP): the adapter times out, commands zero force and stops the
    run; once the program resumes it finds the FAULT command in its queue and zeroes the force."""
    with EmulatorProcess(*EMU_RT) as emu:
        run = StampedProcess(
            run_args(
                hil_ssp,
                emu.port,
                tmp_path,
                "--stop-time",
                "20",
                *STALLS_DO_NOT_STOP,
                "-s",
                f"ThrustTubeAdapter.receive_timeout={FROZEN_LINK_TIMEOUT_MS / 1e3}",
            )
        )
        wait_for(lambda: "session" in emu.log(), what="the adapter's HELLO")
        time.sleep(1.0)
        os.kill(emu.pid, signal.SIGSTOP)
        frozen = time.monotonic()
        rc = run.wait()
        os.kill(emu.pid, signal.SIGCONT)
        time.sleep(0.3)
        log = emu.log()
        emu.stop()
    t_err, line = run.first("^escmrac run: error: ")
    assert rc == 1 and t_err is not None, run.lines
    realtime_bound(t_err - frozen, 0.1, "error line after the device froze:")
    assert (
        "lost link: no valid state from 127.0.0.1" in line and f"within {FROZEN_LINK_TIMEOUT_MS} ms" in line
    )
    fault = re.findall(r"fault command seq (\d+) t=([\d.]+): force zeroed", log)
    assert fault, log[-2000:]
    partial = json.loads((tmp_path / "results.partial.json").read_text())
    assert float(fault[0][1]) == pytest.approx(partial["time_reached"], abs=1.5e-3)


def master_killed_mid_run_the_watchdog_zeroes_the_force_within_5_ms(hil_ssp, tmp_path):
    with EmulatorProcess(*EMU_RT, "--verbose") as emu:  # every watchdog trip logged: the last is measured
        run = subprocess.Popen(
            run_args(
                hil_ssp,
                emu.port,
                tmp_path,
                "--stop-time",
                "20",
                *STALLS_DO_NOT_STOP,
                *LINK_WAITS_THROUGH_STALLS,
            ),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        wait_for(lambda: "session" in emu.log(), what="the adapter's HELLO")
        time.sleep(1.0)
        assert run.poll() is None, "the run ended before it was killed"
        killed = time.monotonic()
        run.kill()  # no terminate, no FINAL: only the watchdog can stop the device
        run.wait(30)
        time.sleep(0.2)
        log = emu.log()
        emu.stop()
    trips = [
        (float(a), float(b), float(g))
        for a, b, g in re.findall(r"watchdog_trip last_command=([\d.]+) zeroed=([\d.]+) gap_ms=([\d.]+)", log)
    ]
    assert trips, log[-2000:]
    last, zeroed, gap = trips[-1]
    print(f"last command {1e3 * (killed - last):.2f} ms before the kill; force zeroed {gap:.3f} ms after it")
    # the last command may land just after the kill was stamped (it was already in flight)
    assert killed - 0.1 < last < killed + 0.002 and zeroed > killed
    realtime_bound(gap, 5.0, "emulator log: force zeroed", "ms after the last command")
    assert "final command" not in log  # killed: no FINAL, the watchdog alone stopped the device
