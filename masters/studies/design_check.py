"""The paper's tuning check (Sec. III-B-3, `escmrac.controllers.tuning`) for the parameter sets of an SSP
system.

For each set the EscMracController's parameters are mapped to controller settings by the
controller FMU's own code, the controller is built (so φ_j are the phases it really uses: designed
with the PD when ``auto_phi``, quadrature offsets when ``distinct_loops``), and the report gives:

* step (i): E of the error dynamics the controller runs, with its fixed-gain PD folded in
  (β_eff = `controllers.escmrac.design_beta`: K_p/â2(0), K_d/â2(0) added to β0, β1 and
  K_p/â7(0), K_d/â7(0) to β4, β5), and, labelled "raw", E of β alone (what (17) gives without PD);
* steps (ii) and (28) on the PD-augmented E, with the user's w2 (default 1_10) and P2 = I or a
  searched diagonal positive P2 (`p2_search.search_p2`), B_e from â2(0), â7(0) (1 where ≤ 0); a
  warning when w2 sums to zero in a direction, and the P2-independent floor of (28)'s residual
  (`tuning.range_residual`);
* the averaged ESC: each loop's rate λ_j (`design.averaged_rates`) and the eigenvalues of the
  averaged system dã/dt = −M ã of all adapted loops together (`design.averaged_matrix`), both
  with the regressors taken along the set's reference trajectory (x = x*, z = ẍ*: the regressor
  RMS / Gram of `design.regressor_rms` / `design.regressor_gram`, the reference signal and
  model of the system stepped at the controller's h to the stop time), the inertias â2(0),
  â7(0), the static cost path for ã and ignoring d_j: an estimate for λ_j ≪ ω_j, not a simulation;
* the ω set: repeated frequencies and intermodulation triads ω_a + ω_b = ω_k (2ω_a = ω_k),
  relative tolerance 0.5 % (`design.intermodulation_triads`), with the loops they couple.

`escmrac design SSP [-p SET] [--w2 W,...] [--p2 identity|search]` prints the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...controllers import design
from ...controllers.escmrac import EscMracController, design_beta
from ...controllers.law import error_matrix
from ...controllers.tuning import Condition28, condition_28, range_residual, w2_direction_sums
from .p2_search import P2Search, search_p2

CONTROLLER = "EscMracController"
P2_MODES = ("identity", "search")
#: Relative tolerance of the ω-set check (`design.intermodulation_triads`).
TRIAD_RTOL = 5e-3


def _fmt(values, digits: int = 6) -> str:
    out = []
    for x in np.ravel(values):
        if isinstance(x, complex | np.complexfloating) and abs(x.imag) > 0:
            out.append(f"{x.real + 0.0:.{digits}g} {'+' if x.imag > 0 else '-'} {abs(x.imag):.{digits}g}i")
        else:
            out.append(f"{float(np.real(x)) + 0.0:.{digits}g}")
    return "[" + ", ".join(out) + "]"


def _clean(values) -> np.ndarray:
    """Imaginary parts below 1e-9 of the modulus (eigen-solver noise of a real spectrum) dropped."""
    v = np.asarray(values, complex)
    return np.where(np.abs(v.imag) <= 1e-9 * np.abs(v), v.real, v)


@dataclass
class SetReport:
    parameter_set: str
    mimo: bool
    check: Condition28  # on the PD-augmented E, with the report's w2 and P2
    inertias: tuple[float, float]
    raw_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0))  # E of β alone
    beta_eff: np.ndarray = field(default_factory=lambda: np.zeros(8))  # β with the PD folded in
    pd: tuple = ((0.0, 0.0), (0.0, 0.0))  # (K_p, K_d) per direction
    w2: np.ndarray = field(default_factory=lambda: np.ones(10))
    p2_search: P2Search | None = None
    floor: float = float("nan")  # range_residual of (28)'s left side
    omega: np.ndarray = field(default_factory=lambda: np.zeros(10))
    rates: np.ndarray | None = None  # λ_j [1/s]; None: no reference trajectory
    averaged_eigenvalues: np.ndarray | None = None  # of −M over the adapted loops [1/s]
    adapted: np.ndarray = field(default_factory=lambda: np.ones(10, bool))
    repeats: list = field(default_factory=list)
    triads: list = field(default_factory=list)

    @property
    def has_pd(self) -> bool:
        return bool(np.any(np.asarray(self.pd, float)))

    def warnings(self) -> list[str]:
        sums = w2_direction_sums(self.w2)
        zero = [i + 1 for i in range(2) if sums[i] == 0]
        if not zero:
            return []
        if len(zero) == 2:
            return [
                "WARNING: w2 sums to zero in both directions: the left side of (28) is zero, so (28) "
                "holds vacuously when the right side is zero too (always with d_j = 0), whatever the set"
            ]
        return [
            f"WARNING: w2 sums to zero in direction {zero[0]}: that direction drops out of the left "
            "side of (28), which then checks nothing of it"
        ]

    def lines(self) -> list[str]:
        kp, kd = self.pd
        head = (
            f"parameter set {self.parameter_set!r} ({'MIMO' if self.mimo else 'SISO'}; B_e with a2 = "
            f"{self.inertias[0]:g}, a7 = {self.inertias[1]:g} kg; w2 = {_fmt(self.w2, 4)}, "
            f"P2 = {'searched' if self.p2_search is not None else 'I'}):"
        )
        if self.has_pd:
            e_line = (
                f"(i)  E Hurwitz: {'yes' if self.check.hurwitz else 'NO'} (PD-augmented: the error dynamics "
                f"the controller runs, K_p = {_fmt(kp)} N/m, K_d = {_fmt(kd)} N s/m folded in: "
                f"β_eff = {_fmt(self.beta_eff)}); "
                f"eigenvalues [1/s] {_fmt(np.round(self.check.eigenvalues, 4))}"
            )
            raw = (
                f"     raw E (β alone, without the PD; not what runs): eigenvalues [1/s] "
                f"{_fmt(np.round(self.raw_eigenvalues, 4))}"
            )
            out = [e_line, raw]
        else:
            out = [
                f"(i)  E Hurwitz: {'yes' if self.check.hurwitz else 'NO'} "
                "(no PD: PD-augmented = raw E of β); "
                f"eigenvalues [1/s] {_fmt(np.round(self.check.eigenvalues, 4))}"
            ]
        out += self.check.lines()[1:-1]
        if self.p2_search is not None:
            out += self.p2_search.lines()
        if np.isfinite(self.floor):
            out.append(
                f"(28) floor: relative residual >= {self.floor:.3g} for every g, c, d, φ, P2 "
                "(the left side's part outside range(Q B_e))"
            )
        out += self.warnings()
        out.append(f"condition (28) {'SATISFIED' if self.check.satisfied() else 'NOT satisfied'}")
        out += self._esc_lines()
        out += self._omega_lines()
        return [head, *("  " + line for line in out)]

    def _esc_lines(self) -> list[str]:
        if self.rates is None:
            return ["averaged ESC: no ReferenceSignal/ReferenceModel in the system: rates not estimated"]
        out = [
            "averaged ESC (regressors along the reference, x = x*, z = ẍ*; an estimate valid for λ << ω):",
            "  loop rates λ_j [1/s] (each loop alone): "
            + ", ".join(
                f"{j}: {self.rates[j]:.3g}" + (" (not adapted)" if not self.adapted[j] else "")
                for j in range(len(self.rates))
            ),
        ]
        fast = [j for j in range(len(self.rates)) if self.rates[j] > 0.1 * self.omega[j]]
        if fast:
            out.append("  WARNING: λ_j > ω_j/10 (averaging does not hold) for " + ", ".join(map(str, fast)))
        if self.averaged_eigenvalues is None or len(self.averaged_eigenvalues) == 0:
            out.append("  averaged-system eigenvalues: no adapted loop")
        else:
            ev = self.averaged_eigenvalues
            out.append(
                f"  averaged-system eigenvalues [1/s] ({int(self.adapted.sum())} adapted loops together): "
                f"{_fmt(_clean(ev), 3)}"
            )
            tol = 1e-9 * float(np.abs(ev).max())
            if np.any(ev.real > tol):
                out.append(
                    "  WARNING: an averaged-system eigenvalue is in the right half plane (unstable average)"
                )
            zero = int(np.sum(np.abs(ev) <= tol))
            if zero:
                out.append(
                    f"  {zero} eigenvalue(s) zero (|λ| <= 1e-9 max|λ|): directions of ã the average does not "
                    "correct (loops sharing a frequency demodulate the same signal; or regressors dependent "
                    "along the reference)"
                )
        return out

    def _omega_lines(self) -> list[str]:
        out = [f"ω set [rad/s] {_fmt(self.omega)} (relative tolerance {TRIAD_RTOL:g}):"]
        if self.repeats:
            for group in self.repeats:
                out.append(
                    "  repeated ω = "
                    + f"{self.omega[group[0]]:g}: "
                    + ", ".join(design.loop_label(j) for j in group)
                )
        else:
            out.append("  repeated frequencies: none")
        if not self.triads:
            out.append("  intermodulation triads: none")
        for a, b, k in self.triads:
            if a == b:
                rel, vals, pair = f"2ω{a}", f"2 x {self.omega[a]:g}", f"the dither of {design.loop_label(a)}"
            else:
                rel, vals = f"ω{a} + ω{b}", f"{self.omega[a]:g} + {self.omega[b]:g}"
                pair = f"the dithers of {design.loop_label(a)} and {design.loop_label(b)}"
            out.append(
                f"  triad {rel} = ω{k} ({vals} = {self.omega[k]:g} rad/s): {pair} -> a constant in the "
                f"demodulation of {design.loop_label(k)}"
            )
        return out


def controller_settings(parameters: dict):
    """EscMracSettings from the controller FMU's parameter values (its own mapping)."""
    from ...fmus.slaves.escmrac_controller import EscMracController as ControllerSlave  # start-up (pythonfmu)

    slave = ControllerSlave(instance_name="design", resources=None)
    for name, value in parameters.items():
        if name not in slave.values:
            raise ValueError(f"{CONTROLLER}: unknown parameter {name!r}")
        slave.values[name] = value
    slave.build()
    return slave.model.settings


def _slave(cls, parameters: dict):
    slave = cls(instance_name="design", resources=None)
    for name, value in parameters.items():
        if name in slave.values:
            slave.values[name] = value
    slave.build()
    return slave


def reference_trajectory(system, h: float):
    """(x*, ẍ*) of the system's ReferenceSignal → ReferenceModel at ticks k h to the stop time.

    None when the system has no such pair. r(k h) is held over each step as the loop holds it.
    """
    from ...fmus.slaves.escmrac_reference_model import ReferenceModel  # start-up time (pythonfmu)
    from ...fmus.slaves.escmrac_reference_signal import ReferenceSignal  # start-up time (pythonfmu)

    comps = system.components
    if "ReferenceSignal" not in comps or "ReferenceModel" not in comps:
        return None
    signal = _slave(ReferenceSignal, comps["ReferenceSignal"].parameters).signal
    model = _slave(ReferenceModel, comps["ReferenceModel"].parameters).model
    stop = system.stop_time if system.stop_time else 20.0
    n = int(round((stop - system.start_time) / h))
    states, accs = np.empty((n, 4)), np.empty((n, 2))
    for k in range(n):
        model.r = np.asarray(signal(system.start_time + k * h), float)
        states[k] = model.state
        accs[k] = model.acceleration()
        model.step(model.r, h)
    return states, accs


def set_report(
    parameter_set: str, parameters: dict, reference=None, w2=None, p2: str = "identity"
) -> SetReport:
    if p2 not in P2_MODES:
        raise ValueError(f"--p2 must be one of {', '.join(P2_MODES)}, got {p2!r}")
    settings = controller_settings(parameters)
    ctrl = EscMracController(settings)
    esc = ctrl.esc
    a0 = np.asarray(settings.a_hat_start, float)
    inertias = tuple(float(a0[j]) if a0[j] > 0 else 1.0 for j in (2, 7))
    w2 = np.ones(10) if w2 is None else np.asarray(w2, float)
    if w2.shape != (10,) or not np.all(np.isfinite(w2)):
        raise ValueError(f"--w2 must be 10 finite weights, got {w2.tolist()!r}")
    beta_eff = design_beta(ctrl.beta, settings.pd_kp, settings.pd_kd, settings.a_hat_start)
    args = (beta_eff, ctrl.q, esc.omega, esc.c, esc.g, esc.d, esc.phi, *inertias)
    found = None
    p2_matrix = None
    if p2 == "search":
        found = search_p2(*args, w2=w2, theta=esc.theta)
        if found.found:
            p2_matrix = np.diag(found.p2_diagonal)
    check = condition_28(*args, w2=w2, p2=p2_matrix, theta=esc.theta)
    floor = range_residual(check.lhs, ctrl.q, *inertias) if check.hurwitz else float("nan")
    adapted = (esc.g * esc.c) != 0
    rates = eig = None
    if reference is not None and check.hurwitz:
        ref_state, ref_acc = reference
        v_rms = design.regressor_rms(ref_state, ref_acc)
        rates = design.averaged_rates(esc.g, esc.c, beta_eff, ctrl.q, esc.omega, v_rms, inertias)
        m = design.averaged_matrix(
            esc.g,
            esc.c,
            beta_eff,
            ctrl.q,
            esc.omega,
            esc.phi,
            design.regressor_gram(ref_state, ref_acc),
            inertias,
            mimo=ctrl.mimo,
            theta=esc.theta,
        )
        eig = np.sort_complex(np.linalg.eigvals(-m[np.ix_(adapted, adapted)]))
    return SetReport(
        parameter_set,
        ctrl.mimo,
        check,
        inertias,
        raw_eigenvalues=np.linalg.eigvals(error_matrix(ctrl.beta)),
        beta_eff=beta_eff,
        pd=(tuple(settings.pd_kp), tuple(settings.pd_kd)),
        w2=w2,
        p2_search=found,
        floor=floor,
        omega=np.array(esc.omega),
        rates=rates,
        averaged_eigenvalues=eig,
        adapted=adapted,
        repeats=design.repeated_frequencies(esc.omega, TRIAD_RTOL),
        triads=design.intermodulation_triads(esc.omega, TRIAD_RTOL),
    )


def design_reports(path, parameter_set: str | None = None, w2=None, p2: str = "identity") -> list[SetReport]:
    """One report per parameter set of the system at ``path`` (or only ``parameter_set``)."""
    from ..structure.reader import open_system  # start-up time (lxml)

    with open_system(path) as system:
        names = [parameter_set] if parameter_set else list(system.parameter_sets)
    reports = []
    for name in names:
        with open_system(path, name) as system:
            if CONTROLLER not in system.components:
                raise ValueError(f"{path}: no component {CONTROLLER!r} to check")
            parameters = dict(system.components[CONTROLLER].parameters)
            h = controller_settings(parameters).h
            reference = reference_trajectory(system, h)
            reports.append(set_report(name, parameters, reference, w2=w2, p2=p2))
    return reports


def summary_line(reports: list[SetReport]) -> str:
    ok = [r.parameter_set for r in reports if r.check.satisfied()]
    line = f"condition (28) satisfied by: {', '.join(ok) if ok else 'none'} (of {len(reports)} set(s))"
    if len(ok) < len(reports):  # what a reader of the check needs next
        line += (
            "\n(28) is a condition of the paper's analysis (Sec. III-B-3), checked here as the set gives it; "
            "whether a set tracks is what `escmrac run` measures (the README's results are of sets that "
            "do not meet it: their d_j = 0 makes its right side zero, docs/choices.md)"
        )
    return line
