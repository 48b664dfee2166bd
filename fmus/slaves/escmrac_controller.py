"""EscMracController FMU: MIMO (or SISO) ESC-MRAC, law (8)–(9) tuned by ten PESC loops (10)–(13).

Wraps `escmrac.controllers.escmrac.EscMracController`. Sampled data: the sampling step h is
the communication step size (fixed at the first doStep; a different one later is refused with
fmi2Discard and a logged error), ticks k = round(t / h). doStep(t_k, h) computes u_k, J_k, â_k
from the inputs set before it (EscMracController.step) and holds them over [t_k, t_k + h), so
every output has direct feedthrough on every input. In Initialization Mode the outputs are
EscMracController.output() for the current inputs (tick of the start time, no advance).

Parameter index j follows eq. (6): regressors x1, ẋ1, z1, x2, ẋ2 (j = 0..4, in u1) and
x2, ẋ2, z2, x1, ẋ1 (j = 5..9, in u2). With ``auto_phi`` (default) the demodulation phases are
designed from β, q, ω at initialization (design.demodulation_phases) and phi[j] is ignored; the
start values of phi[j] are the designed phases for the default β, q, ω.
"""

from __future__ import annotations

import numpy as np

from escmrac.controllers import law, presets
from escmrac.controllers.design import demodulation_phases
from escmrac.controllers.escmrac import (
    ALARM_COST,
    ALARM_ESTIMATE,
    ALARM_INPUT,
    ALARM_SATURATED,
    EscMracController as EscMrac,
    EscMracSettings,
)
from escmrac.fmus.slaves.base import EscmracSlave, Fmi2Status, tick

STATE_INPUTS = ("x1", "v1", "x2", "v2")
REF_INPUTS = ("x1_ref", "v1_ref", "x2_ref", "v2_ref")
ACC_INPUTS = ("a1_ref", "a2_ref")
INPUTS = ("x1", "v1", "x2", "v2", "x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref")
A_HAT = tuple(f"a_hat[{j}]" for j in range(10))
REAL_OUTPUTS = ("u1", "u2", "J", *A_HAT)
LOOP_ARRAYS = ("omega", "c", "g", "d", "phi", "a_hat_start")

# Units of a_j (eq. 6: `law.A_UNITS`) and of g_j (a_j per m² per s).
_A_UNIT = law.A_UNITS
_G_UNIT = {"N/m": "N/(m3.s)", "N.s/m": "N/m3", "kg": "kg/(m2.s)"}
_REGRESSOR = ("x1", "dx1/dt", "z1", "x2", "dx2/dt", "x2", "dx2/dt", "z2", "x1", "dx1/dt")
#: A raised alarm bit is logged unless the same bit was logged less than this long before
#: (simulated time, [s]): a bit toggling every few steps (u at the clip) logs once a second, not
#: every few ms, which in a real-time run would put the importer's logger in the loop. (The
#: native twin: fmus/native/EscMracController/model.c, the same rule.)
ALARM_LOG_INTERVAL = 1.0
_ALARMS = (
    (
        ALARM_COST,
        "J above j_max (J = J1 + J2, the weighted squared tracking error of Eq. (13) the ESC "
        "minimises, exceeded the alarm bound j_max: the tracking is poor)",
    ),
    (ALARM_ESTIMATE, "|a_hat_j| reached a_hat_max (clipped)"),
    (ALARM_INPUT, "non-finite measurement: adaptation frozen, last u held"),
    (ALARM_SATURATED, "|u_i| clipped at u_max"),
)


#: Decimals kept in the phi[j] start values. The designed phases come out of a LAPACK solve whose
#: last bits differ between machines (BLAS builds, CPU dispatch); the start values are written into
#: the modelDescriptions and the native FMUs' generated sources, which must be the same everywhere.
#: 1e-12 rad is far below anything that matters to the demodulation (auto_phi redesigns them anyway).
PHASE_START_DECIMALS = 12


def designed_phases(beta=presets.BETA_DEFAULT, q=presets.Q_DEFAULT, omega=presets.OMEGA_SIMULATION):
    """The demodulation phases for β, q, ω, rounded to PHASE_START_DECIMALS (start values only)."""
    phases = demodulation_phases(np.asarray(beta, float), np.asarray(q, float), np.asarray(omega, float))
    return np.round(phases, PHASE_START_DECIMALS)


class EscMracController(EscmracSlave):
    model_identifier = "EscMracController"
    description = (
        "MIMO ESC-MRAC (Sec. III-B): computed-torque law (8)-(9) with parameters tuned by "
        "perturbation extremum seeking (10)-(12) on the cost (13)"
    )
    variable_step = False

    def declare(self):
        defaults = EscMracSettings()
        self.parameter(
            "mimo",
            bool(defaults.mimo),
            description="true: MIMO ESC-MRAC (all ten loops on the "
            "global J); false: SISO baseline (per direction, no coupling terms a3, a4, a8, a9)",
        )
        what = {
            "omega": "dither frequency omega_j (Sec. IV-A)",
            "c": "dither amplitude c_j (Sec. IV-A)",
            "g": "compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10)",
            "d": "compensator zero d_j of eq. (10)",
            "phi": "demodulation phase phi_j (used if not auto_phi)",
            "a_hat_start": "initial estimate a_hat_j(0)",
        }
        phi0 = designed_phases(defaults.beta, defaults.q, defaults.omega)
        starts = {
            "omega": defaults.omega,
            "c": defaults.c,
            "g": defaults.g,
            "d": defaults.d,
            "phi": phi0,
            "a_hat_start": defaults.a_hat_start,
        }
        for name in LOOP_ARRAYS:
            for j in range(10):
                unit = {"omega": "rad/s", "d": "s", "phi": "rad", "g": _G_UNIT[_A_UNIT[j]]}.get(
                    name, _A_UNIT[j]
                )
                self.parameter(
                    f"{name}[{j}]",
                    float(starts[name][j]),
                    unit=unit,
                    description=f"{what[name]}; loop j = {j} (regressor {_REGRESSOR[j]})",
                )
        # (name, values, first index, units of even/odd entries, description of entry i)
        for name, values, first, units, text in (
            ("beta", defaults.beta, 0, ("1/s2", "1/s"), "error-dynamics gain beta_{i} of eq. (9)"),
            ("q", defaults.q, 1, ("1", "s"), "cost weight q_{i} of eq. (13)"),
        ):
            for k, value in enumerate(values):
                i = k + first
                self.parameter(f"{name}[{i}]", float(value), unit=units[k % 2], description=text.format(i=i))
        self.parameter(
            "auto_phi",
            True,
            description="design phi_j from beta, q, omega at initialization "
            "(phi_j = -(arg H_j(i omega_j) - arg H_j(0))); phi[j] ignored",
        )
        self.parameter(
            "distinct_loops",
            bool(defaults.distinct_loops),
            description="true: loops sharing a frequency get a quadrature dither (sin for the first, "
            "cos for the second) so that they move independently",
        )
        self.parameter(
            "u_max", float(defaults.u_max), unit="N", description="saturation |u_i| <= u_max (INF: none)"
        )
        self.parameter("j_max", float(defaults.j_max), unit="m2", description="alarm bound on J")
        self.parameter(
            "a_hat_max",
            float(defaults.a_hat_max),
            description="bound on every |a_hat_j| (in a_j's unit): clipped and alarmed",
        )
        self.parameter(
            "adapt",
            bool(defaults.adapt),
            description="false: fixed law with a_check = a_hat(0) + dither (no adaptation)",
        )
        pd_gains = (("pd_kp", "N/m", "positional gain K_p"), ("pd_kd", "N.s/m", "velocity gain K_d"))
        for gain, unit, what in pd_gains:
            for i in range(2):
                self.parameter(
                    f"{gain}[{i + 1}]",
                    float(getattr(defaults, gain)[i]),
                    unit=unit,
                    description=f"superposed PD {what}, direction {i + 1} (Sec. IV-B)",
                )
        params = [v.name for v in self.variables]
        units = {"x": "m", "v": "m/s", "a": "m/s2"}
        for name in INPUTS:
            ref = name.endswith("_ref")
            d = name[1]
            quantity = {"x": "position", "v": "velocity", "a": "acceleration"}[name[0]]
            self.input(
                name,
                0.0,
                unit=units[name[0]],
                description=f"{'reference' if ref else 'measured'} {quantity}, direction {d}",
            )
        deps = dict(feedthrough=INPUTS, initial=(*INPUTS, *params))
        self.output("u1", unit="N", description="control force u1 of eq. (8), held over the step", **deps)
        self.output("u2", unit="N", description="control force u2 of eq. (8), held over the step", **deps)
        self.output("J", unit="m2", description="cost J = J1 + J2 of eq. (13)", **deps)
        for j in range(10):
            self.output(
                A_HAT[j],
                unit=_A_UNIT[j],
                description=f"estimate a_hat_{j} (regressor {_REGRESSOR[j]})",
                **deps,
            )
        self.output(
            "alarm",
            type="Integer",
            description="bitwise OR: 1 J > j_max, 2 |a_hat| at a_hat_max, 4 non-finite input, 8 u saturated",
            **deps,
        )
        self.h = None  # communication step size, fixed by the first doStep
        self._alarm_logged = 0  # the alarm bits of the last step
        self._alarm_logged_at = [None] * len(_ALARMS)  # when each bit was last logged [s]

    def _array(self, name, n=10, first=0):
        return np.array([self[f"{name}[{j}]"] for j in range(first, first + n)], float)

    def build(self):
        settings = EscMracSettings(
            h=self.h or self.default_step,
            mimo=bool(self["mimo"]),
            omega=self._array("omega"),
            c=self._array("c"),
            g=self._array("g"),
            d=self._array("d"),
            phi=None if self["auto_phi"] else self._array("phi"),
            a_hat_start=self._array("a_hat_start"),
            beta=self._array("beta", 8),
            q=self._array("q", 4, 1),
            u_max=self["u_max"],
            j_max=self["j_max"],
            a_hat_max=self["a_hat_max"],
            adapt=bool(self["adapt"]),
            distinct_loops=bool(self["distinct_loops"]),
            pd_kp=tuple(self._array("pd_kp", 2, 1)),
            pd_kd=tuple(self._array("pd_kd", 2, 1)),
        )
        self.model = EscMrac(settings)

    def _measurements(self):
        v = self.values
        return (
            [v["x1"], v["v1"], v["x2"], v["v2"]],
            [v["x1_ref"], v["v1_ref"], v["x2_ref"], v["v2_ref"]],
            [v["a1_ref"], v["a2_ref"]],
        )

    def _publish(self, out):
        v = self.values
        v["u1"], v["u2"] = out.u.tolist()
        v["J"] = float(out.cost)
        v.update(zip(A_HAT, out.a_hat.tolist()))
        v["alarm"] = int(out.alarm)

    def evaluate(self):
        self.model.esc.k = tick(self.start_time, self.h or self.default_step)
        self._publish(self.model.output(*self._measurements()))

    def advance(self, t, h):
        if h != self.h and not self._accept_step(h):  # the first doStep, or a different step size
            return False
        model = self.model
        model.esc.k = tick(t, self.h)
        out = model.step(*self._measurements())
        self._publish(out)
        if out.alarm != self._alarm_logged:
            self._log_new_alarms(t, out.alarm)
        return True

    def _log_new_alarms(self, t: float, alarm: int) -> None:
        new, self._alarm_logged = alarm & ~self._alarm_logged, alarm
        reasons = []
        for i, (bit, text) in enumerate(_ALARMS):
            last = self._alarm_logged_at[i]
            if new & bit and (last is None or t - last >= ALARM_LOG_INTERVAL):
                reasons.append(text)
                self._alarm_logged_at[i] = t
        if reasons:
            self.log(
                f"{self.instance_name}: t = {t:.6g} s: alarm {alarm}: {'; '.join(reasons)}",
                Fmi2Status.warning,
            )

    def _accept_step(self, h) -> bool:
        """Fix the sampling step at the first doStep; refuse (log) a different one later."""
        if self.h is None:
            self.h = h
            if h != self.model.esc.h:  # sampling step = communication step: rebuild for this h
                self.build()
            return True
        if abs(h - self.h) > 1e-6 * self.h:  # engines with integer-ns clocks (libcosim) jitter by ~1e-12 h
            self.log(
                f"{self.instance_name}: communication step size {h!r} s differs from the sampling step "
                f"{self.h!r} s fixed by the first doStep; the controller's discretisation and dither "
                "ticks need a constant step",
                Fmi2Status.error,
            )
            return False
        return True

    def model_state(self):
        m = self.model
        return {
            "eta": m.esc.eta.tolist(),
            "k": int(m.esc.k),
            "last_u": np.asarray(m._last_u, float).tolist(),
            "alarm": int(m.alarm),
            "h": self.h,
            "alarm_logged": self._alarm_logged,
            "alarm_logged_at": list(self._alarm_logged_at),
        }

    def restore_model_state(self, state):
        if state["h"] != self.h:
            self.h = state["h"]
            self.build()
        m = self.model
        m.esc.eta = np.array(state["eta"], float)
        m.esc.k = int(state["k"])
        m._last_u = np.array(state["last_u"], float)
        m.alarm = int(state["alarm"])
        self._alarm_logged = int(state["alarm_logged"])
        self._alarm_logged_at = list(state.get("alarm_logged_at", [None] * len(_ALARMS)))
