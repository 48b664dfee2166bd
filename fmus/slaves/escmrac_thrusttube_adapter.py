"""ThrustTubeAdapter FMU: the HIL bridge to the 2-DoF ThrustTube device (Sec. IV-B) over UDP.

Same outer ports as Plant + ContactEnvironment (u1, u2 in; x1, v1, x2, v2 out), so one SSP
edit swaps the simulated plant for the device (``ssp/engraving_hil.ssd``); it also outputs the
measured contact force f1, f2, an Integer ``status`` and link diagnostics. Protocol:
`escmrac.fmus.hil.protocol` (docs/hil.md).

Step semantics: doStep(t_k, h) sends the command u_k (held by the device until the next one)
and waits for the device's state answering it; the outputs after the step are that measurement,
taken when the device received u_k (≈ t_k, before u_k acted): the controller at t_{k+1} sees
the device one step late, as any sampled loop through a real device does. No output has direct
feedthrough. In Initialization Mode the outputs are the state answering a HELLO command (zero
force), so they are the device's real initial state.

Safety, enforced here whatever the device does:

* u is clamped to ±force_limit[i] (status bit 512); a non-finite u commands zero force and faults;
* no valid state within ``receive_timeout`` (lost link), a device fault or e-stop, a device
  limit switch, or a measured position outside [position_min[i], position_max[i]]: a zero-force
  FAULT command is sent, the status gets the fault bits, the reason is logged as an error and
  the step returns fmi2Discard, so the master stops with that message; later steps are refused;
* a step never waits longer than ``receive_timeout`` (initialization: ``connect_timeout``);
* terminate (or freeing the instance) sends a FINAL command: zero force, session closed.
"""

from __future__ import annotations

import math
import os

from escmrac.fmus.hil import protocol as proto
from escmrac.fmus.slaves.base import EscmracSlave, Fmi2Status

_MALFORMED = tuple(r for r in proto.MALFORMED_REASONS if r != "bad_version")


def no_device_message(address, port, why, key_path: str) -> str:
    """Nothing valid came back to HELLO: the link's reason, and the likely causes (the key file by
    its path, never the key: a device under another key drops every datagram and answers nothing)."""
    key = (
        f"; a wrong key looks like this (the device drops datagrams whose tag its key does not match): "
        f"is the key file {key_path} the one the device program reads?"
        if key_path
        else ""
    )
    return (
        f"no device answering at {address}:{port} ({why}): the device answered nothing valid{key}; "
        "is the device program (or `escmrac thrusttube-emulator`) running there, and idle?"
    )


class ThrustTubeAdapter(EscmracSlave):
    model_identifier = "ThrustTubeAdapter"
    description = (
        "Hardware-in-the-loop adapter to the ThrustTube 2-DoF haptic device (UDP protocol v2, "
        "authenticated; v1 on request): same ports as Plant + ContactEnvironment"
    )
    variable_step = True

    def declare(self):
        self.parameter(
            "address", "127.0.0.1", description="device IPv4 address (default loopback: the emulator)"
        )
        self.parameter("port", proto.DEFAULT_PORT, description="device UDP port")
        self.parameter("local_port", 0, description="UDP port of this end (0: any free port)")
        self.parameter(
            "protocol_version",
            2,
            description="2: authenticated (HMAC-SHA-256, key_file); 1: the "
            "unauthenticated version 1, only for device programs that speak nothing else",
        )
        self.parameter(
            "key_file",
            "",
            description=f"pre-shared key file of version 2, the device program's too "
            f"(empty: ${proto.KEY_ENV})",
        )
        self.parameter(
            "receive_timeout",
            0.02,
            unit="s",
            description="longest wait for the state answering a command; then: lost link",
        )
        self.parameter(
            "retry_interval",
            0.002,
            unit="s",
            description="re-send the command (new sequence number) after this long without "
            "an answer (0: never)",
        )
        self.parameter(
            "connect_timeout",
            1.0,
            unit="s",
            description="longest wait for the device's answer to the first (HELLO) command",
        )
        for i, (lo, hi) in ((1, (-0.01, 0.01)), (2, (-0.02, 0.08))):
            what = "direction 1 (normal)" if i == 1 else "direction 2 (parallel)"
            self.parameter(
                f"force_limit[{i}]",
                10.0,
                unit="N",
                description=f"commanded force is clamped to +-force_limit, {what}",
            )
            self.parameter(
                f"position_min[{i}]",
                lo,
                unit="m",
                description=f"lowest safe measured position, {what}: below it the run stops",
            )
            self.parameter(
                f"position_max[{i}]",
                hi,
                unit="m",
                description=f"highest safe measured position, {what}: above it the run stops",
            )
        for d, what in (("1", "direction 1 (normal)"), ("2", "direction 2 (parallel)")):
            self.input(f"u{d}", 0.0, unit="N", description=f"commanded force, {what}")
        for name, unit, what in (
            ("x1", "m", "position, direction 1"),
            ("v1", "m/s", "velocity, direction 1"),
            ("x2", "m", "position, direction 2"),
            ("v2", "m/s", "velocity, direction 2"),
            ("f1", "N", "contact force (force sensor), direction 1"),
            ("f2", "N", "contact force (force sensor), direction 2"),
        ):
            self.output(
                name, unit=unit, description=f"measured {what}, at the device's receipt of the step's command"
            )
        self.output(
            "status",
            type="Integer",
            description="device bits 1 limit 1, 2 limit 2, 4 fault, 8 e-stop, 16 watchdog tripped, "
            "32 force enabled, 64 device clamped | adapter bits 256 link lost, 512 force clamped, "
            "1024 position limit, 2048 device fault/e-stop, 4096 bad input (non-finite u, bad parameters)",
        )
        self.output("rejected", type="Integer", description="state datagrams rejected so far (all reasons)")
        self.output(
            "rejected_malformed",
            type="Integer",
            description="rejected: truncated, bad magic, length, checksum or tag (MAC), type or non-finite",
        )
        self.output("rejected_version", type="Integer", description="rejected: wrong protocol version")
        self.output(
            "rejected_sequence",
            type="Integer",
            description="rejected: foreign session, duplicate, out-of-order or stale sequence number",
        )
        self.output("retries", type="Integer", description="commands re-sent for want of an answer")
        self.output("device_rejected", type="Integer", description="datagrams the device has rejected so far")
        self.output("rtt", unit="s", description="round-trip time of the step's exchange")
        self.link = None
        self.faulted = 0
        self.fault_message = ""
        self.refusals = 0  # steps refused since the fault: only the first is logged

    # -- parameters -> link ---------------------------------------------------------------
    def build(self):
        self._close_link(final=True)
        self.faulted, self.fault_message, self.refusals = 0, "", 0  # new parameters: connect anew
        self.force_limit = (self["force_limit[1]"], self["force_limit[2]"])
        self.position_limits = (
            (self["position_min[1]"], self["position_max[1]"]),
            (self["position_min[2]"], self["position_max[2]"]),
        )
        problems = [
            f"need position_min[{i}] < position_max[{i}], finite (got {lo}, {hi})"
            for i, (lo, hi) in enumerate(self.position_limits, 1)
            if not (lo < hi and math.isfinite(lo) and math.isfinite(hi))
        ]
        problems += [
            f"force_limit[{i}] must be finite and >= 0 N, got {f}"
            for i, f in enumerate(self.force_limit, 1)
            if not (0 <= f < math.inf)
        ]
        problems += [
            f"{name} must be > 0 s, got {self[name]}"
            for name in ("receive_timeout", "connect_timeout")
            if not self[name] > 0
        ]
        problems += [
            f"{name} must be 0..65535, got {self[name]}"
            for name in ("port", "local_port")
            if not 0 <= self[name] <= 65535
        ]
        if self["protocol_version"] not in (1, 2):
            problems.append(f"protocol_version must be 1 or 2, got {self['protocol_version']}")
        if problems:  # refused at the first step, not raised (pythonfmu: an exception is fmi2Fatal)
            self._init_fault("bad parameters: " + "; ".join(problems), proto.ADAPTER_BAD_INPUT)

    def _open(self):
        """Connect and send HELLO (zero force); outputs = the device's initial state.

        Failing here does not raise (pythonfmu would turn an exception into fmi2Fatal): the
        adapter is left in fault, logs why, and its first doStep refuses with that message.
        """
        key, path = None, ""
        if self["protocol_version"] == 2:
            path = self["key_file"] or os.environ.get(proto.KEY_ENV, "")
            if not path:
                return self._init_fault(
                    f"no HIL key: set key_file (or ${proto.KEY_ENV}) to the device's key file, "
                    "or protocol_version = 1 for an unauthenticated device",
                    proto.ADAPTER_BAD_INPUT,
                )
            try:
                key = proto.load_key(path)
            except ValueError as exc:
                return self._init_fault(str(exc), proto.ADAPTER_BAD_INPUT)
        try:
            self.link = proto.DeviceLink(
                self["address"],
                self["port"],
                self["local_port"],
                self["connect_timeout"],
                self["retry_interval"],
                key=key,
            )
        except OSError as exc:
            return self._init_fault(f"cannot open a UDP socket to {self['address']}:{self['port']}: {exc}")
        try:
            state = self.link.exchange(self.start_time, 0.0, 0.0, proto.FLAG_HELLO, refused_is_lost=False)
        except proto.LinkLost as exc:
            return self._init_fault(no_device_message(self["address"], self["port"], exc, path))
        self.link.receive_timeout = self["receive_timeout"]
        self._publish(state, 0)

    def _init_fault(self, message: str, bit: int = proto.ADAPTER_LINK_LOST):
        self.faulted |= bit
        self.values["status"] = self.faulted
        self.fault_message = message
        self.log(f"{self.instance_name}: {message}", Fmi2Status.error)

    def evaluate(self):
        if self.link is None and not self.faulted:
            self._open()

    # -- stepping -------------------------------------------------------------------------
    def advance(self, t, h):
        if self.faulted:
            self._zero(t)
            self.refusals += 1
            if self.refusals == 1:  # once: a host that retries must not fill its log
                self.log(
                    f"{self.instance_name}: t = {t:.6g} s: step refused, adapter in fault: "
                    f"{self.fault_message} (later steps are refused without a log line)",
                    Fmi2Status.error,
                )
            return False
        bits = 0
        u = [self.values["u1"], self.values["u2"]]
        if not all(math.isfinite(x) for x in u):
            return self._fault(t, proto.ADAPTER_BAD_INPUT, f"non-finite commanded force u = {u}")
        for i in range(2):
            lim = self.force_limit[i]
            if abs(u[i]) > lim:
                u[i] = math.copysign(lim, u[i])
                bits |= proto.ADAPTER_FORCE_CLAMPED
        try:
            state = self.link.exchange(t, u[0], u[1], proto.FLAG_ENABLE)
        except proto.LinkLost as exc:
            return self._fault(t, proto.ADAPTER_LINK_LOST, f"lost link: {exc}")
        self._publish(state, bits)
        if state.status & (proto.STATUS_FAULT | proto.STATUS_ESTOP):
            what = " and ".join(
                w
                for b, w in ((proto.STATUS_FAULT, "fault"), (proto.STATUS_ESTOP, "emergency stop"))
                if state.status & b
            )
            return self._fault(
                t, proto.ADAPTER_DEVICE_FAULT, f"device reports {what} (status {state.status})"
            )
        if state.status & (proto.STATUS_LIMIT_1 | proto.STATUS_LIMIT_2):
            return self._fault(
                t,
                proto.ADAPTER_POSITION_LIMIT,
                f"device limit switch closed (status {state.status}) at x = ({state.x1:.6g}, "
                f"{state.x2:.6g}) m",
            )
        for i, x in enumerate((state.x1, state.x2)):
            lo, hi = self.position_limits[i]
            if not lo <= x <= hi:
                return self._fault(
                    t,
                    proto.ADAPTER_POSITION_LIMIT,
                    f"measured x{i + 1} = {x:.6g} m outside [position_min[{i + 1}], "
                    f"position_max[{i + 1}]] = [{lo:g}, {hi:g}] m",
                )
        return True

    def _publish(self, state, bits):
        v = self.values
        v["x1"], v["v1"], v["x2"], v["v2"], v["f1"], v["f2"] = state.values()
        v["status"] = int(state.status) | bits | self.faulted
        v["device_rejected"] = int(state.rejected)
        v["rtt"] = float(self.link.last_rtt)
        self._counters()

    def _counters(self):
        c, v = self.link.counters, self.values
        v["rejected"] = c.total_rejected
        v["rejected_malformed"] = sum(c.rejected[r] for r in _MALFORMED)
        v["rejected_version"] = c.rejected["bad_version"]
        v["rejected_sequence"] = sum(c.rejected[r] for r in proto.SEQUENCE_REASONS)
        v["retries"] = c.retries

    def _zero(self, t):
        if self.link is not None:
            self.link.send(t, 0.0, 0.0, proto.FLAG_FAULT)

    def _fault(self, t, bit, reason) -> bool:
        self._zero(t)  # first of all: zero force on the device
        self.faulted |= bit
        self.values["status"] = int(self.values["status"]) | self.faulted
        if self.link is not None:
            self._counters()
        self.fault_message = reason
        self.log(
            f"{self.instance_name}: t = {t:.6g} s: {reason}; zero force commanded, run stopped "
            f"(link counters {self.link.counters.as_dict() if self.link else {}})",
            Fmi2Status.error,
        )
        return False

    # -- end ------------------------------------------------------------------------------
    def _close_link(self, final: bool):
        link, self.link = getattr(self, "link", None), None
        if link is None:
            return
        try:
            if final:
                link.send_final(self.time, proto.FLAG_FAULT if self.faulted else 0)
        finally:
            link.close()

    def terminate(self):
        if self.link is not None:
            self.log(f"{self.instance_name}: link counters {self.link.counters.as_dict()}", Fmi2Status.ok)
        self._close_link(final=True)
        super().terminate()

    def __del__(self):  # fmi2FreeInstance without fmi2Terminate (a failed run): still zero force
        try:
            self._close_link(final=True)
        except Exception:
            pass

    def to_xml(self, model_options=None):
        # The device cannot be rolled back: no FMU state get/set (a master must not try).
        return super().to_xml(
            {"canGetAndSetFMUstate": False, "canSerializeFMUstate": False, **(model_options or {})}
        )
