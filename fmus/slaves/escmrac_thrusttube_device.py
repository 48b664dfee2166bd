"""ThrustTubeDevice FMU: the simulated 2-DoF ThrustTube engraving plasticine (Sec. IV-B, Fig. 4).

Wraps `escmrac.fmus.hil.device.ThrustTubeDevice` (the emulator's model too, so the pure
simulation and the HIL runs share the physics). Outer ports of Plant + ContactEnvironment and of
the HIL ThrustTubeAdapter: inputs u1, u2 [N]; outputs x1, v1, x2, v2 and the force-sensor
reading f1, f2 [N], so one SSP edit swaps this FMU, the linear pair or the adapter.

Step semantics (as Plant): doStep(t_k, h) holds u_k (clamped to ±force_max) over [t_k, t_k + h)
and publishes the sensors at t_{k+1}: encoder-quantised positions, noisy velocities and
contact forces (seeded by ``seed``). No direct feedthrough (Outputs dependencies ""). In
Initialization Mode the outputs are one measurement of the initial state. Extra outputs:
``groove`` (plastic depth p [m]) and ``status`` (1, 2: limit switch of axis 1, 2; 64: force
clamped). A limit switch does not stop the run here: the master's bounds do (docs/choices.md).

Sensor and transport delay: with ``delay_steps`` = d > 0 the sensor outputs x1 … f2 published at
t_k are the measurement y_{k−d} (y_0, the initial one, until t = d h), what the controller of
`simulate_device_loop(delay_steps=d)` reads; the noise is drawn as without delay (one
measurement per step). ``x1_undelayed``, ``x2_undelayed`` are the encoder positions y_k of the
same step before the delay (equal to x1, x2 at d = 0): the tracking error a study measures.
``groove`` and ``status`` are never delayed.
"""

from __future__ import annotations

import collections

from escmrac.fmus.hil.device import DeviceParameters, ThrustTubeDevice as DeviceModel
from escmrac.fmus.models.plasticine import PlasticineParameters
from escmrac.fmus.slaves.base import EscmracSlave

SENSORS = ("x1", "v1", "x2", "v2", "f1", "f2")
STATUS_CLAMPED = 64
#: Largest ``delay_steps`` [steps] (the native twin's buffer holds MAX_DELAY_STEPS + 1 measurements).
MAX_DELAY_STEPS = 100
AXES = (("1", "axis 1 (normal)"), ("2", "axis 2 (parallel)"))
PER_AXIS = {  # DeviceParameters field: (unit, description)
    "mass": ("kg", "moving mass"),
    "viscous": ("N.s/m", "viscous friction coefficient b"),
    "coulomb": ("N", "Coulomb (sliding) friction F_c"),
    "stiction": ("N", "breakaway (stiction) force F_s >= F_c"),
    "stribeck_velocity": ("m/s", "Stribeck velocity v_s"),
    "force_max": ("N", "drive force limit: the command is clamped to +-force_max"),
}
SCALARS = {
    "encoder_resolution": ("m", "encoder quantum of the measured positions"),
    "velocity_noise": ("m/s", "standard deviation of the measured velocities' noise"),
    "force_noise": ("N", "standard deviation of the force sensor's noise"),
    "substep": ("s", "integration substep (semi-implicit Euler)"),
    "cross_stiffness": ("N/m", "mechanical cross-coupling k12: force -k12 x2 on axis 1, -k12 x1 on axis 2"),
    "cross_damping": ("N.s/m", "mechanical cross-coupling d12: force -d12 v2 on axis 1, -d12 v1 on axis 2"),
    "gravity": ("m/s2", "gravity along +x1 (into the material); 0 for a horizontal normal axis"),
}
PLASTICINE = {  # PlasticineParameters field: (unit, description)
    "stiffness": ("N/m", "elastic contact stiffness k"),
    "damping": ("N.s/m", "contact damping d"),
    "yield_force": ("N", "flow force at the surface F_y0"),
    "hardening": ("N/m", "flow-force growth with plastic depth H"),
    "flow_velocity": ("m/s", "overstress rate v0: flow force F_y (1 + p'/v0)"),
    "plough_force": ("N/m", "ploughing drag per depth F_p"),
    "plough_damping": ("N.s/m2", "velocity-dependent drag per depth b_p"),
    "plough_velocity": ("m/s", "tanh smoothing velocity of the drag v_p"),
    "tilt": ("rad", "surface tilt against axis 2: depth = x1 + tilt x2"),
    "groove_friction": ("1", "Coulomb friction coefficient of the tool in the groove: f2 += mu f1"),
}
START = (("1", "x1", "m"), ("2", "v1", "m/s"), ("3", "x2", "m"), ("4", "v2", "m/s"))


def parameter_values(p: DeviceParameters) -> dict[str, float]:
    """The FMU's parameter values of the device ``p`` (the inverse of the slave's
    ``device_parameters``): what a master sets to run this FMU, or its native twin, as ``p``."""
    out = {f"{name}[{k}]": float(getattr(p, name)[i]) for name in PER_AXIS for i, (k, _) in enumerate(AXES)}
    for i, (k, _) in enumerate(AXES):
        out[f"travel_min[{k}]"], out[f"travel_max[{k}]"] = (float(v) for v in p.travel[i])
    out.update({name: float(getattr(p, name)) for name in SCALARS})
    out.update({f"plasticine_{name}": float(getattr(p.plasticine, name)) for name in PLASTICINE})
    out.update({f"x_start[{k}]": float(p.x0[i]) for i, (k, *_) in enumerate(START)})
    return out


class ThrustTubeDevice(EscmracSlave):
    model_identifier = "ThrustTubeDevice"
    description = (
        "Simulated ThrustTube 2-DoF device engraving plasticine (friction with stiction, force "
        "and travel limits, encoder, seeded noise): same ports as the ThrustTubeAdapter"
    )
    variable_step = True

    def declare(self):
        d, c = DeviceParameters(), PlasticineParameters()
        names = []
        for name, (unit, what) in PER_AXIS.items():
            for i, (k, axis) in enumerate(AXES):
                names.append(
                    self.parameter(
                        f"{name}[{k}]", getattr(d, name)[i], unit=unit, description=f"{what}, {axis}"
                    ).name
                )
        for i, (k, axis) in enumerate(AXES):
            for j, end in enumerate(("min", "max")):
                names.append(
                    self.parameter(
                        f"travel_{end}[{k}]",
                        d.travel[i][j],
                        unit="m",
                        description=f"hard stop ({end}) with limit switch, {axis}",
                    ).name
                )
        for name, (unit, what) in SCALARS.items():
            names.append(self.parameter(name, getattr(d, name), unit=unit, description=what).name)
        for name, (unit, what) in PLASTICINE.items():
            names.append(
                self.parameter(
                    f"plasticine_{name}", getattr(c, name), unit=unit, description=f"plasticine: {what}"
                ).name
            )
        for k, var, unit in START:
            names.append(
                self.parameter(
                    f"x_start[{k}]", 0.0, unit=unit, description=f"initial {var} (state [x1, v1, x2, v2])"
                ).name
            )
        names.append(self.parameter("seed", 0, description="seed of the measurement noise").name)
        for k, axis in AXES:
            self.input(f"u{k}", 0.0, unit="N", description=f"commanded drive force, {axis}")
        for name, unit, what in (
            ("x1", "m", "position (encoder), axis 1"),
            ("v1", "m/s", "velocity, axis 1"),
            ("x2", "m", "position (encoder), axis 2"),
            ("v2", "m/s", "velocity, axis 2"),
            ("f1", "N", "contact force (force sensor), axis 1"),
            ("f2", "N", "contact force (force sensor), axis 2"),
        ):
            self.output(name, unit=unit, initial=tuple(names), description=f"measured {what}")
        self.output(
            "groove",
            unit="m",
            initial=tuple(names),
            description="plastic depth p of the groove under the tool",
        )
        self.output(
            "status",
            type="Integer",
            initial=tuple(names),
            description="1 limit switch axis 1, 2 limit switch axis 2, 64 force clamped",
        )
        # declared last: the value references of the variables above stay what they were
        delay = self.parameter(
            "delay_steps",
            0,
            description=f"sensor + transport delay d [steps, 0..{MAX_DELAY_STEPS}]: x1 ... f2 at t_k "
            "are the measurement of t_(k-d) (the initial one before t = d h)",
        ).name
        for k in "12":
            self.output(
                f"x{k}_undelayed",
                unit="m",
                initial=(*names, delay),
                description=f"measured position (encoder), axis {k}, at t: before the sensor delay",
            )

    def device_parameters(self) -> DeviceParameters:
        pair = lambda name: (self[f"{name}[1]"], self[f"{name}[2]"])  # noqa: E731
        return DeviceParameters(
            **{name: pair(name) for name in PER_AXIS},
            travel=(
                (self["travel_min[1]"], self["travel_max[1]"]),
                (self["travel_min[2]"], self["travel_max[2]"]),
            ),
            **{name: self[name] for name in SCALARS},
            x0=tuple(self[f"x_start[{k}]"] for k, *_ in START),
            plasticine=PlasticineParameters(**{name: self[f"plasticine_{name}"] for name in PLASTICINE}),
        )

    def build(self):
        delay = int(self["delay_steps"])
        if not 0 <= delay <= MAX_DELAY_STEPS:
            raise ValueError(f"delay_steps must be in 0..{MAX_DELAY_STEPS}, got {delay}")
        self.model = DeviceModel(self.device_parameters(), int(self["seed"]))
        self._initial = self.model.measure()
        # the last d + 1 measurements; the oldest is what x1 ... f2 show
        self._delayed = collections.deque([self._initial], maxlen=delay + 1)

    def _publish(self, now):
        v = self.values
        v["x1"], v["v1"], v["x2"], v["v2"], v["f1"], v["f2"] = self._delayed[0]
        v["x1_undelayed"], v["x2_undelayed"] = now[0], now[2]
        v["groove"] = self.model.contact.plastic_depth
        v["status"] = int(self.model.limits | (STATUS_CLAMPED if self.model.clamped else 0))

    def evaluate(self):
        self._publish(self._initial)

    def advance(self, t, h):
        v = self.values
        self.model.set_force(v["u1"], v["u2"])
        self.model.advance(h)
        now = self.model.measure()
        self._delayed.append(now)
        self._publish(now)

    def model_state(self):
        m = self.model
        rng = m.rng.getstate()
        return {
            "x": list(m.x),
            "v": list(m.v),
            "force": list(m.force),
            "time": m.time,
            "limits": m.limits,
            "clamped": m.clamped,
            "groove": m.contact.plastic_depth,
            "rng": [rng[0], list(rng[1]), rng[2]],
            "delayed": [list(y) for y in self._delayed],
        }

    def restore_model_state(self, state):
        m = self.model
        m.x, m.v, m.force = list(state["x"]), list(state["v"]), list(state["force"])
        m.time, m.limits, m.clamped = state["time"], state["limits"], state["clamped"]
        m.contact.plastic_depth = state["groove"]
        r = state["rng"]
        m.rng.setstate((r[0], tuple(r[1]), r[2]))
        self._delayed = collections.deque((tuple(y) for y in state["delayed"]), maxlen=self._delayed.maxlen)
