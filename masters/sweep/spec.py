"""Sweep specifications: which runs a batch makes, on which engine, and which metrics each yields.

A spec is a TOML file (format: docs/sweep.md, example: examples/sweep.toml)::

    [sweep]                      engine, base SSP + parameter set, stop time, step size
    [parameters]                 values held for every run
    [grid]                       full-factorial axes: a list of values or {start, stop, num[, scale]}
    [sample] + [sample.ranges]   random / Latin-hypercube / Sobol' draws with a seed (sampler version)
    [[case]]                     explicit runs (lists of whole parameter tables)
    [metrics]                    windows, settling tolerance, divergence threshold

The runs are the product cases × grid × samples (a missing factor counts as one empty point).
Parameter names follow the FMU port contract (docs/fmus.md, "Ports and parameters"): ``Comp.var`` or
``Comp.var[i]`` / ``Comp.var[i,j]``; an array name without its index (``EscMracController.g``)
sets every element (a scalar is broadcast, a list gives the elements in order). Names without a
component are run settings: ``stop_time``, ``step_size``, ``algorithm`` and the test-only
``fault_injection`` hook.

Every problem is reported as one ValueError naming the file, the key and what is wrong.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cosim.algorithm import ALGORITHMS, GAUSS_SEIDEL  # one definition: the master's
from ..structure.fmi_types import FMI3_TYPES

ENGINES = ("monolithic", "cosim")
#: The engine of a spec that names none: the co-simulation master on the archive's FMUs.
DEFAULT_ENGINE = "cosim"
#: Test-only fault injection (spec key ``fault_injection``): "raise" raises in the run,
#: "exit" calls os._exit in the worker process (it dies: Dask reports KilledWorker).
FAULTS = ("none", "raise", "exit")
SETTINGS = ("stop_time", "step_size", "algorithm", "fault_injection")
METRIC_GROUPS = ("rms", "peak", "settling_time", "final_J", "control_effort")

_NAME = re.compile(
    r"^(?P<comp>[A-Za-z_]\w*)\.(?P<var>[A-Za-z_]\w*)(?:\[(?P<index>\s*\d+\s*(?:,\s*\d+\s*)?)\])?$"
)


# --------------------------------------------------------------------------------------------
# Parameter namespaces: the names a run may set, per engine
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Variable:
    """One settable scalar: its FMI name and type ("Real", "Boolean", "Integer")."""

    name: str
    type: str


class Namespace:
    """Scalar variables by FMI name, with array base names (``g`` of ``g[0]``...) for broadcast."""

    def __init__(self, variables: dict[str, str], what: str):
        self.variables = dict(variables)
        self.what = what  # "the monolithic engine", "the SSP archive x.ssp"
        self.arrays: dict[str, list[str]] = {}
        for name in self.variables:
            m = _NAME.match(name)
            if m and m["index"] is not None:
                self.arrays.setdefault(f"{m['comp']}.{m['var']}", []).append(name)

    def resolve(self, name: str) -> list[Variable]:
        """The scalar variables `name` sets (one, or every element of an array name)."""
        name = _canonical(name)
        if name in self.variables:
            return [Variable(name, self.variables[name])]
        if name in self.arrays:
            return [Variable(n, self.variables[n]) for n in self.arrays[name]]
        comp = name.split(".")[0]
        known = sorted({n.split(".")[0] for n in self.variables})
        if comp not in known:
            raise KeyError(f"no component {comp!r} in {self.what} (components: {', '.join(known)})")
        raise KeyError(f"{self.what} cannot set {name!r}")


def _canonical(name: str) -> str:
    """`Plant.K_P[1, 2]` -> `Plant.K_P[1,2]` (names are compared in this form)."""
    return re.sub(r"\s+", "", name)


# The monolithic engine: FMU-contract names -> Scenario / EscMracSettings fields. This table is
# the one place where the mapping lives; a name it lacks is refused for this engine.
#   name: (target, type, shape, first index)
#   target "scenario.<field>" or "controller.<field>"; shape () scalar, (n,) or (n, m) arrays.
MONOLITHIC_TABLE = {
    "ContactEnvironment.k_e": ("scenario.k_e", "Real", (), 0),
    "ContactEnvironment.d_e": ("scenario.d_e", "Real", (), 0),
    "Plant.M_d": ("scenario.m_d", "Real", (2, 2), 1),
    "Plant.K_D": ("scenario.k_d", "Real", (2, 2), 1),
    "Plant.K_P": ("scenario.k_p", "Real", (2, 2), 1),
    "ReferenceModel.A_star": ("scenario.a_star", "Real", (4, 4), 1),
    "ReferenceModel.B_star": ("scenario.b_star", "Real", (4, 2), 1),
    "ReferenceModel.prefilter": ("scenario.prefilter", "Boolean", (), 0),
    "EscMracController.mimo": ("controller.mimo", "Boolean", (), 0),
    "EscMracController.omega": ("controller.omega", "Real", (10,), 0),
    "EscMracController.c": ("controller.c", "Real", (10,), 0),
    "EscMracController.g": ("controller.g", "Real", (10,), 0),
    "EscMracController.d": ("controller.d", "Real", (10,), 0),
    "EscMracController.phi": ("controller.phi", "Real", (10,), 0),  # used only if auto_phi = false
    "EscMracController.auto_phi": ("controller.auto_phi", "Boolean", (), 0),
    "EscMracController.distinct_loops": ("controller.distinct_loops", "Boolean", (), 0),
    "EscMracController.a_hat_start": ("controller.a_hat_start", "Real", (10,), 0),
    "EscMracController.beta": ("controller.beta", "Real", (8,), 0),
    "EscMracController.q": ("controller.q", "Real", (4,), 1),
    "EscMracController.u_max": ("controller.u_max", "Real", (), 0),
    "EscMracController.j_max": ("controller.j_max", "Real", (), 0),
    "EscMracController.a_hat_max": ("controller.a_hat_max", "Real", (), 0),
    "EscMracController.adapt": ("controller.adapt", "Boolean", (), 0),
    "EscMracController.pd_kp": ("controller.pd_kp", "Real", (2,), 1),
    "EscMracController.pd_kd": ("controller.pd_kd", "Real", (2,), 1),
}
# Not mappable (refused for this engine): Plant.x_start[k] (Scenario starts at rest) and
# ReferenceSignal.csv_file (a worker-side path).


def _element_names(base: str, shape: tuple, first: int) -> list[tuple[str, tuple]]:
    """FMI structured names of an array and their 0-based numpy indices, in row-major order."""
    if shape == ():
        return [(base, ())]
    out = []
    for idx in itertools.product(*(range(n) for n in shape)):
        label = ",".join(str(i + first) for i in idx)
        out.append((f"{base}[{label}]", idx))
    return out


def _monolithic_elements() -> dict[str, tuple[str, tuple]]:
    elements = {}
    for base, (target, _type, shape, first) in MONOLITHIC_TABLE.items():
        for name, idx in _element_names(base, shape, first):
            elements[name] = (target, idx)
    return elements


MONOLITHIC_ELEMENTS = _monolithic_elements()


#: Contact models of the monolithic loop, by the environment FMU's model identifier, with the
#: parameters the model has beyond k_e, d_e.
CONTACT_MODELS = {"ContactEnvironment": "linear", "UnilateralContactEnvironment": "unilateral"}
UNILATERAL_EXTRA = ("ContactEnvironment.depth_scale",)


def monolithic_namespace(contact: str = "linear") -> Namespace:
    types = {}
    for base, (_t, typ, shape, first) in MONOLITHIC_TABLE.items():
        for name, _idx in _element_names(base, shape, first):
            types[name] = typ
    if contact == "unilateral":
        types.update({name: "Real" for name in UNILATERAL_EXTRA})
    return Namespace(types, "the monolithic engine (escmrac.masters.sweep.spec.MONOLITHIC_TABLE)")


def build_scenario(values: dict, stop_time: float, step_size: float, contact: str = "linear"):
    """A `monolithic.Scenario` for element values {FMI name: value}, as the FMUs would take them.

    Defaults are the FMUs' start values (the presets). As in the EscMracController FMU, φ_j is
    designed from β, q, ω while auto_phi is true (phi[j] ignored); with auto_phi = false the
    phi[j] are used, starting from the phases designed for the default β, q, ω. contact
    "unilateral": the UnilateralContactEnvironment FMU's model (its own defaults for k_e, d_e,
    depth_scale).
    """
    from ...controllers.design import demodulation_phases  # start-up time (monolithic only)
    from ...controllers.escmrac import EscMracSettings  # start-up time (monolithic only)
    from ...fmus.models.environment import UnilateralContact  # start-up time (monolithic only)
    from ..monolithic import Scenario  # start-up time (monolithic only)

    if contact == "unilateral":
        default = UnilateralContact()
        env = {"k_e": default.k_e, "d_e": default.d_e, "depth_scale": default.depth_scale}
        for name in ("ContactEnvironment.k_e", "ContactEnvironment.d_e", *UNILATERAL_EXTRA):
            if name in values:
                env[name.split(".")[1]] = float(values[name])
        values = {k: v for k, v in values.items() if not k.startswith("ContactEnvironment.")}
    elif contact != "linear":
        raise ValueError(f"unknown contact model {contact!r}")

    sc = Scenario(stop_time=float(stop_time), step_size=float(step_size), controller=EscMracSettings())
    defaults = EscMracSettings()
    phi = np.array(demodulation_phases(defaults.beta, defaults.q, defaults.omega), float)  # FMU start values
    auto_phi = True
    for name, value in values.items():
        if name not in MONOLITHIC_ELEMENTS:
            raise ValueError(f"the monolithic engine cannot set {name!r}")
        target, idx = MONOLITHIC_ELEMENTS[name]
        owner_name, attr = target.split(".")
        typ = MONOLITHIC_TABLE[name.split("[")[0]][1]
        value = bool(value) if typ == "Boolean" else float(value)
        if attr == "phi":
            phi[idx] = value
        elif attr == "auto_phi":
            auto_phi = value
        else:
            owner = sc if owner_name == "scenario" else sc.controller
            if idx == ():
                setattr(owner, attr, value)
            else:
                arr = np.array(getattr(owner, attr), float)
                arr[idx] = value
                setattr(owner, attr, arr)
    sc.controller.phi = None if auto_phi else phi
    if contact == "unilateral":
        sc.environment = UnilateralContact(**env)
    return sc


# --------------------------------------------------------------------------------------------
# Validation of SSP-based specs (called by load_spec)
# --------------------------------------------------------------------------------------------

#: The components of the engraving system that the monolithic loop implements.
OUR_COMPONENTS = ("ReferenceSignal", "ReferenceModel", "EscMracController", "Plant", "ContactEnvironment")


def ssp_namespace(path: Path, engine: str, parameter_set: str | None):
    """(Namespace, base values, contact model) for a spec whose base is the SSP archive at `path`.

    cosim: the settable names are the parameters of the archive's FMUs. monolithic: the archive
    must hold only our five components (the contact may be either environment FMU of
    CONTACT_MODELS), and its parameter values are mapped through MONOLITHIC_TABLE (a value the
    table cannot map is refused, naming it).
    """
    system = _open_system(path, parameter_set, check=engine == "cosim")
    if engine == "cosim":
        return Namespace(system["parameters"], f"the SSP archive {path.name}"), {}, "linear"
    comps = system["components"]
    foreign = [
        f"{c} ({m})"
        for c, m in comps.items()
        if c not in OUR_COMPONENTS or (m != c and not (c == "ContactEnvironment" and m in CONTACT_MODELS))
    ]
    if foreign or set(comps) != set(OUR_COMPONENTS):
        missing = sorted(set(OUR_COMPONENTS) - set(comps))
        raise ValueError(
            f"the monolithic engine runs only our five components ({', '.join(OUR_COMPONENTS)}); "
            f"{path.name} has {', '.join(foreign) or 'no others'}"
            f'{" and lacks " + ", ".join(missing) if missing else ""}: use engine = "cosim"'
        )
    contact = CONTACT_MODELS[comps["ContactEnvironment"]]
    known = set(MONOLITHIC_ELEMENTS) | (set(UNILATERAL_EXTRA) if contact == "unilateral" else set())
    base = {}
    for name, value in system["values"].items():
        if name not in known:
            raise ValueError(
                f"parameter {name!r} of {path.name} has no monolithic equivalent "
                f'(MONOLITHIC_TABLE): use engine = "cosim"'
            )
        base[name] = value
    return monolithic_namespace(contact), base, contact


def _open_system(path: Path, parameter_set: str | None, check: bool = False) -> dict:
    """{components: {name: model identifier}, parameters: {Comp.var: type}, values: {Comp.var: value}}.

    Settable names are the FMUs' parameters (causality "parameter"); values are those the SSP
    binds (inline bindings and the chosen parameter set), as the master would apply them. With
    ``check``, the system must also pass the master's check (`check_system`, as `LoadedSystem`).
    """
    from fmpy import read_model_description  # only a spec with an SSP base reads FMUs (start-up time)

    from ..structure.reader import check_system, open_system  # as fmpy: lxml and the SSP reader

    out = {"components": {}, "parameters": {}, "values": {}}
    with open_system(path, parameter_set) as system:
        problems = check_system(system) if check else []
        if problems:
            raise ValueError("; ".join(problems))
        for name, comp in system.components.items():
            try:
                md = read_model_description(str(comp.fmu_path))
            except Exception as exc:  # a broken FMU is a spec problem here
                raise ValueError(f"component {name}: cannot read {comp.source}: {exc}") from None
            cs = md.coSimulation
            out["components"][name] = cs.modelIdentifier if cs is not None else md.modelName
            for v in md.modelVariables:
                typ = FMI3_TYPES.get(v.type, v.type)  # FMI 3.0 Float64 is a Real, Int32 an Integer
                if v.causality == "parameter" and typ in ("Real", "Integer", "Boolean"):
                    out["parameters"][f"{name}.{v.name}"] = typ
            for pname, value in comp.parameters.items():
                out["values"][f"{name}.{pname}"] = value
    return out


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """A time window of a run: [start, stop] s, or the last `last` s, or the last fraction."""

    name: str
    start: float = 0.0
    stop: float = math.inf
    last: float | None = None
    last_fraction: float | None = None

    def bounds(self, t_end: float) -> tuple[float, float]:
        if self.last is not None:
            return t_end - self.last, t_end
        if self.last_fraction is not None:
            return t_end * (1.0 - self.last_fraction), t_end
        return self.start, self.stop


DEFAULT_WINDOWS = (Window("all"), Window("late", last_fraction=0.25))


@dataclass(frozen=True)
class MetricSettings:
    """What each run reports (eqs. of the cost: J of (13) is the controller's output J).

    rms / peak: of the position error e_i = x_i − x_i* per direction (e1, e2) and of its norm (e),
    at the samples t_k of every window; settling_time: first t_k after which |e| ≤
    settling_tolerance until the end (NaN if never); final_J: J of (13) on the last step
    (k = N−1); control_effort: RMS over the steps of the held forces u1, u2 and peak |u_i|;
    diverged (always): a non-finite state or peak |e| > diverged_threshold.

    `evaluate` takes state, ref_state at t_0..t_N and u, cost for the steps k = 0..N−1.
    """

    windows: tuple = DEFAULT_WINDOWS
    compute: tuple = METRIC_GROUPS
    settling_tolerance: float = 1e-4  # m
    diverged_threshold: float = 1e-2  # m

    def columns(self) -> list[str]:
        cols = []
        for w in self.windows:
            for group in ("rms", "peak"):
                if group in self.compute:
                    cols += [f"{group}_e1_{w.name}", f"{group}_e2_{w.name}", f"{group}_e_{w.name}"]
        if "settling_time" in self.compute:
            cols.append("settling_time")
        if "final_J" in self.compute:
            cols.append("final_J")
        if "control_effort" in self.compute:
            cols += ["u_rms_1", "u_rms_2", "u_peak"]
        cols += ["diverged"]
        return cols

    def to_json(self) -> dict:
        return {
            "windows": [[w.name, w.start, w.stop, w.last, w.last_fraction] for w in self.windows],
            "compute": list(self.compute),
            "settling_tolerance": self.settling_tolerance,
            "diverged_threshold": self.diverged_threshold,
        }

    def evaluate(self, time, state, ref_state, u, cost) -> dict:
        """The metric columns of one run (NaN where a value is undefined, e.g. never settled)."""
        time = np.asarray(time, float)
        state, ref_state = np.asarray(state, float), np.asarray(ref_state, float)
        # e1, e2 and |e|² as results.metrics.position_errors and np.linalg.norm give them (the same
        # operations, so the same bits), without the (N, 2) copies
        e1 = state[:, 0] - ref_state[:, 0]
        e2 = state[:, 2] - ref_state[:, 2]
        with np.errstate(over="ignore"):  # an overflowing error reads inf (see the end)
            sq1, sq2 = e1 * e1, e2 * e2
            sq = sq1 + sq2
        norm = np.sqrt(sq)
        finite = bool(np.all(np.isfinite(state)) and np.all(np.isfinite(ref_state)))
        # a window of sorted times is a slice (a view), else a mask (the same samples)
        in_order = bool(np.all(time[1:] >= time[:-1]))  # (False with a NaN)
        out: dict = {}
        t_end = float(time[-1])
        with np.errstate(invalid="ignore", over="ignore"):
            for w in self.windows:
                start, stop = w.bounds(t_end)
                if in_order:
                    i0 = int(np.searchsorted(time, start - 1e-12, side="left"))
                    sel = slice(i0, max(i0, int(np.searchsorted(time, stop + 1e-12, side="right"))))
                    empty = sel.start == sel.stop
                else:
                    sel = (time >= start - 1e-12) & (time <= stop + 1e-12)
                    empty = not np.any(sel)
                if empty:
                    raise ValueError(
                        f"metrics window {w.name!r} [{start}, {stop}] s holds no sample of the run"
                    )
                if "rms" in self.compute:  # results.metrics.rms_error's sums, the squares taken once
                    for label, terms in (("e1", sq1), ("e2", sq2), ("e", sq)):
                        out[f"rms_{label}_{w.name}"] = float(np.sqrt(np.mean(terms[sel])))
                if "peak" in self.compute:
                    out[f"peak_e1_{w.name}"] = float(np.max(np.abs(e1[sel])))
                    out[f"peak_e2_{w.name}"] = float(np.max(np.abs(e2[sel])))
                    out[f"peak_e_{w.name}"] = float(np.max(norm[sel]))
            if "settling_time" in self.compute:
                outside = np.flatnonzero(~(norm <= self.settling_tolerance))
                if outside.size == 0:
                    out["settling_time"] = float(time[0])
                elif outside[-1] == len(time) - 1:
                    out["settling_time"] = math.nan
                else:
                    out["settling_time"] = float(time[outside[-1] + 1])
            if "final_J" in self.compute:
                out["final_J"] = float(np.asarray(cost, float)[-1])
            if "control_effort" in self.compute:
                u = np.asarray(u, float)
                out["u_rms_1"] = float(np.sqrt(np.mean(u[:, 0] ** 2)))
                out["u_rms_2"] = float(np.sqrt(np.mean(u[:, 1] ** 2)))
                out["u_peak"] = float(np.max(np.abs(u)))
            peak = float(np.max(norm)) if finite else math.inf
        out["diverged"] = bool(not finite or not peak <= self.diverged_threshold)
        if out["diverged"]:
            if not finite:
                k = int(np.argmax(~np.all(np.isfinite(np.hstack([state, ref_state])), axis=1)))
                out["_why"] = f"non-finite state at t = {time[k]:.6g} s"
            else:
                k = int(np.argmax(norm > self.diverged_threshold))
                out["_why"] = (
                    f"|e| = {norm[k]:.3g} m exceeds diverged_threshold "
                    f"{self.diverged_threshold:.3g} m at t = {time[k]:.6g} s"
                )
        return out  # an overflowing error reads inf: honest, and plots skip diverged runs anyway


# --------------------------------------------------------------------------------------------
# Runs and specs
# --------------------------------------------------------------------------------------------


@dataclass
class Run:
    """One run of a sweep: everything a worker needs, and its identity (`run_id`)."""

    index: int
    engine: str
    stop_time: float
    step_size: float
    algorithm: str
    fault_injection: str
    parameter_set: str | None
    ssp_sha256: str | None
    values: dict  # {FMI scalar name: value}, the spec's overrides expanded element-wise
    display: dict  # {spec-level name: value} for the table
    metrics: MetricSettings
    contact: str = "linear"  # monolithic engine: contact model (CONTACT_MODELS)
    run_id: str = ""

    def __post_init__(self):
        if not self.run_id:
            self.run_id = run_hash(self)


def run_hash(run: Run) -> str:
    """Key of a run for --resume: sha256 of everything that determines its result row."""
    doc = {
        "engine": run.engine,
        "stop_time": run.stop_time,
        "step_size": run.step_size,
        "algorithm": run.algorithm if run.engine == "cosim" else None,
        "fault_injection": run.fault_injection,
        "parameter_set": run.parameter_set,
        "ssp_sha256": run.ssp_sha256,
        "values": sorted(run.values.items()),
        "metrics": run.metrics.to_json(),
        "contact": run.contact if run.engine == "monolithic" else None,
    }
    text = json.dumps(doc, sort_keys=True, allow_nan=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class SweepSpec:
    path: Path
    name: str
    engine: str
    ssp: Path | None
    parameter_set: str | None
    stop_time: float
    step_size: float
    algorithm: str
    fixed: dict  # spec-level name -> value
    grid: dict  # spec-level name -> list of values
    sample: dict | None  # {"sampler", "method", "count", "seed", "ranges": {name: range}}
    cases: list  # list of {spec-level name: value}
    metrics: MetricSettings
    namespace: Namespace
    ssp_bytes: bytes | None = field(default=None, repr=False)
    #: the archive of ``ssp_bytes`` passed the master's check when the spec was read: a sweep's
    #: workers load it without checking it again (`LoadedSystem(check=False)`)
    ssp_checked: bool = False
    ssp_base: dict = field(default_factory=dict)  # monolithic: parameter values from the SSP
    contact: str = "linear"  # monolithic: the contact model (CONTACT_MODELS)

    @functools.cached_property
    def ssp_sha256(self) -> str | None:
        # once: every run carries it (1 MB hashed per run was ~2 ms); ssp_bytes is set only by load_spec
        return hashlib.sha256(self.ssp_bytes).hexdigest() if self.ssp_bytes is not None else None

    def parameter_columns(self) -> list[str]:
        """Spec-level names shown as table columns: fixed, case, grid, sample; then settings."""
        cols = list(self.fixed)
        for case in self.cases:
            cols += [k for k in case if k not in cols]
        cols += [k for k in self.grid if k not in cols]
        if self.sample:
            cols += [k for k in self.sample["ranges"] if k not in cols]
        for s in ("stop_time", "step_size"):
            if s not in cols:
                cols.append(s)
        return cols

    def sample_points(self) -> list[dict]:
        if not self.sample:
            return [{}]
        s = self.sample
        unit = SAMPLERS[s["sampler"]](s["method"], s["count"], len(s["ranges"]), s["seed"])
        return [
            {name: _from_unit(rg, float(u[j])) for j, (name, rg) in enumerate(s["ranges"].items())}
            for u in unit
        ]

    def grid_points(self) -> list[dict]:
        names = list(self.grid)
        return [dict(zip(names, combo)) for combo in itertools.product(*(self.grid[n] for n in names))]

    def count(self) -> int:
        """How many runs :meth:`runs` makes, without making them."""
        grid = math.prod(len(v) for v in self.grid.values())
        return len(self.cases or [{}]) * grid * (self.sample["count"] if self.sample else 1)

    def runs(self) -> list[Run]:
        """All runs, cases × grid × samples, in that nesting order."""
        runs = []
        for case, gp, sp in itertools.product(self.cases or [{}], self.grid_points(), self.sample_points()):
            display = dict(self.fixed)
            display.update(case)
            display.update(gp)
            display.update(sp)
            runs.append(self._make_run(len(runs), display))
        ids = {}
        for r in runs:
            if r.run_id in ids:
                raise ValueError(
                    f"{self.path}: runs {ids[r.run_id]} and {r.index} have identical parameters "
                    f"({_short(r.display)}); a sweep must not repeat a run"
                )
            ids[r.run_id] = r.index
        return runs

    def _make_run(self, index: int, display: dict) -> Run:
        settings = {
            "stop_time": self.stop_time,
            "step_size": self.step_size,
            "algorithm": self.algorithm,
            "fault_injection": "none",
        }
        values = dict(self.ssp_base)  # monolithic on an SSP: its parameter set, then the spec
        for name, value in display.items():
            if name in SETTINGS:
                settings[name] = value
            else:
                values.update(_expand(self.namespace, name, value))
        shown = dict(display)
        shown.setdefault("stop_time", settings["stop_time"])
        shown.setdefault("step_size", settings["step_size"])
        return Run(
            index=index,
            engine=self.engine,
            stop_time=float(settings["stop_time"]),
            step_size=float(settings["step_size"]),
            algorithm=settings["algorithm"],
            fault_injection=settings["fault_injection"],
            parameter_set=self.parameter_set,
            ssp_sha256=self.ssp_sha256,
            values=values,
            display=shown,
            metrics=self.metrics,
            contact=self.contact,
        )


def _unit_escmrac_1(method: str, n: int, d: int, seed: int) -> np.ndarray:
    """The samplers of escmrac 0.1 (hand-written on numpy's default_rng), kept so that a table
    they wrote resumes with its samples: (n, d) points in [0, 1), dimensions drawn in file order."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, d))
    for j in range(d):
        out[:, j] = (rng.permutation(n) + rng.random(n)) / n if method == "latin-hypercube" else rng.random(n)
    return out


def _unit_qmc_1(method: str, n: int, d: int, seed: int) -> np.ndarray:
    """scipy.stats.qmc: Latin hypercube (scrambled, strength 1) or scrambled Sobol', seeded; "random"
    is numpy's default_rng(seed) uniform. (n, d) points in [0, 1)."""
    from scipy.stats import qmc  # start-up time (scipy)

    if method == "latin-hypercube":
        return qmc.LatinHypercube(d=d, rng=np.random.default_rng(seed)).random(n)
    if method == "sobol":
        return qmc.Sobol(d=d, scramble=True, rng=np.random.default_rng(seed)).random_base2(int(math.log2(n)))
    return np.random.default_rng(seed).random((n, d))


#: Sampler versions (``[sample] sampler``): a version's samples for a seed never change, so a table
#: resumes with the samples it was written with. A spec that names none has "escmrac-1" (the one
#: tables were written with before versions were named); new specs should name "qmc-1".
SAMPLERS = {"escmrac-1": _unit_escmrac_1, "qmc-1": _unit_qmc_1}
SAMPLE_METHODS = {"escmrac-1": ("random", "latin-hypercube"), "qmc-1": ("random", "latin-hypercube", "sobol")}
DEFAULT_SAMPLER = "escmrac-1"


def _short(d: dict, n: int = 4) -> str:
    items = list(d.items())[:n]
    return ", ".join(f"{k}={v!r}" for k, v in items) + (", ..." if len(d) > n else "")


def _from_unit(rg: dict, u: float):
    if "choices" in rg:
        choices = rg["choices"]
        return choices[min(int(u * len(choices)), len(choices) - 1)]
    lo, hi = rg["low"], rg["high"]
    if rg.get("scale", "linear") == "log":
        return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
    return float(lo + u * (hi - lo))


def _expand(ns: Namespace, name: str, value) -> dict:
    """{scalar FMI name: value} for a spec-level name; value already type-checked."""
    variables = ns.resolve(name)
    if len(variables) == 1 and _canonical(name) == variables[0].name:
        return {variables[0].name: value}
    flat = (
        list(np.ravel(np.array(value, dtype=object))) if isinstance(value, list) else [value] * len(variables)
    )
    return {v.name: x for v, x in zip(variables, flat)}


# --------------------------------------------------------------------------------------------
# Parsing and validation
# --------------------------------------------------------------------------------------------


class _Where:
    """Builds the one-line errors: `file: [section] key: problem`."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, section: str, key: str | None, problem: str) -> ValueError:
        where = f"[{section}]" if section else ""
        if key is not None:
            where += f" {key!r}" if where else repr(key)
        return ValueError(f"{self.path}: {where}: {problem}" if where else f"{self.path}: {problem}")


def _check_keys(w: _Where, section: str, table: dict, allowed: tuple, required: tuple = ()):
    for key in table:
        if key not in allowed:
            raise w.error(section, key, f"unknown key (allowed: {', '.join(allowed)})")
    for key in required:
        if key not in table:
            raise w.error(section, key, "required key missing")


def _number(w, section, key, value, positive=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise w.error(section, key, f"must be a number, got {value!r}")
    value = float(value)
    if positive and not (value > 0 and math.isfinite(value)):
        raise w.error(section, key, f"must be a finite number > 0, got {value!r}")
    return value


def _check_value(w, section, key, value, ns: Namespace | None):
    """Type-check one spec-level value (a setting or a parameter); returns it normalised."""
    if key in SETTINGS:
        if key in ("stop_time", "step_size"):
            return _number(w, section, key, value, positive=True)
        allowed = ALGORITHMS if key == "algorithm" else FAULTS
        if value not in allowed:
            raise w.error(section, key, f"must be one of {', '.join(allowed)}, got {value!r}")
        return value
    if not _NAME.match(_canonical(key)):
        raise w.error(
            section,
            key,
            "not a parameter name: use Component.variable, Component.var[i] or "
            f"one of the settings {', '.join(SETTINGS)}",
        )
    try:
        variables = ns.resolve(key)
    except KeyError as exc:
        raise w.error(section, key, exc.args[0]) from None
    scalar_name = len(variables) == 1 and variables[0].name == _canonical(key)
    if isinstance(value, list):
        if scalar_name:
            raise w.error(section, key, f"a scalar parameter takes one value, got a list {value!r}")
        flat = list(np.ravel(np.array(value, dtype=object)))
        if len(flat) != len(variables):
            raise w.error(
                section,
                key,
                f"needs {len(variables)} values ({variables[0].name} ... "
                f"{variables[-1].name}), got {len(flat)}",
            )
        return [_check_scalar(w, section, key, x, v.type) for x, v in zip(flat, variables)]
    types = {v.type for v in variables}
    return _check_scalar(w, section, key, value, types.pop() if len(types) == 1 else "Real")


def _check_scalar(w, section, key, value, typ):
    if typ == "Boolean":
        if not isinstance(value, bool):
            raise w.error(section, key, f"is Boolean: use true or false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise w.error(section, key, f"is {typ}: must be a number, got {value!r}")
    if typ == "Integer":
        if float(value) != int(value):
            raise w.error(section, key, f"is Integer, got {value!r}")
        return int(value)
    return float(value)  # NaN/inf pass: whether a value is valid is the model's call, per run


def _grid_axis(w, key, axis, ns) -> list:
    section = "grid"
    if isinstance(axis, list):
        if not axis:
            raise w.error(section, key, "empty list of values")
        values = [_check_value(w, section, key, v, ns) for v in axis]
    elif isinstance(axis, dict):
        _check_keys(
            w, section + f"] [{key}", axis, ("start", "stop", "num", "scale"), ("start", "stop", "num")
        )
        start = _number(w, section, key + ".start", axis["start"])
        stop = _number(w, section, key + ".stop", axis["stop"])
        num = axis["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise w.error(section, key + ".num", f"must be an integer ≥ 1, got {num!r}")
        scale = axis.get("scale", "linear")
        if scale == "log":
            if not (start > 0 and stop > 0):
                raise w.error(section, key, 'scale = "log" needs start > 0 and stop > 0')
            raw = np.geomspace(start, stop, num)
        elif scale == "linear":
            raw = np.linspace(start, stop, num)
        else:
            raise w.error(section, key + ".scale", f'must be "linear" or "log", got {scale!r}')
        values = [_check_value(w, section, key, float(v), ns) for v in raw]
    else:
        raise w.error(section, key, "an axis is a list of values or a table {start, stop, num[, scale]}")
    if len({json.dumps(v) for v in values}) != len(values):
        raise w.error(section, key, "repeated value on the axis")
    return values


def _sample_range(w, key, rg, ns) -> dict:
    section = "sample.ranges"
    if not isinstance(rg, dict):
        raise w.error(section, key, "a range is a table {low, high[, scale]} or {choices = [...]}")
    if "choices" in rg:
        _check_keys(w, section, rg, ("choices",))
        if not isinstance(rg["choices"], list) or not rg["choices"]:
            raise w.error(section, key, "choices must be a non-empty list")
        return {"choices": [_check_value(w, section, key, v, ns) for v in rg["choices"]]}
    _check_keys(w, section + f"] [{key}", rg, ("low", "high", "scale"), ("low", "high"))
    lo = _number(w, section, key + ".low", rg["low"])
    hi = _number(w, section, key + ".high", rg["high"])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise w.error(section, key, f"needs finite low < high, got low = {lo}, high = {hi}")
    scale = rg.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise w.error(section, key + ".scale", f'must be "linear" or "log", got {scale!r}')
    if scale == "log" and lo <= 0:
        raise w.error(section, key, 'scale = "log" needs low > 0')
    if key not in SETTINGS:
        try:
            types = {v.type for v in ns.resolve(key)}
        except KeyError as exc:
            raise w.error(section, key, exc.args[0]) from None
        if types != {"Real"}:
            raise w.error(section, key, "only Real parameters take a {low, high} range (use choices)")
    elif key in ("algorithm", "fault_injection"):
        raise w.error(section, key, "not a number: use choices = [...]")
    return {"low": lo, "high": hi, "scale": scale}


def _windows(w, table) -> tuple:
    if not isinstance(table, dict) or not table:
        raise w.error("metrics", "windows", "must be a table of named windows, e.g. late = { last = 1.0 }")
    out = []
    for name, spec in table.items():
        if not re.match(r"^[A-Za-z_]\w*$", name):
            raise w.error("metrics.windows", name, "window names must be identifiers (they name columns)")
        if not isinstance(spec, dict):
            raise w.error(
                "metrics.windows", name, "a window is { start, stop }, { last } or { last_fraction }"
            )
        _check_keys(w, "metrics.windows", spec, ("start", "stop", "last", "last_fraction"))
        if "last" in spec or "last_fraction" in spec:
            if len(spec) != 1:
                raise w.error("metrics.windows", name, "give either last, last_fraction, or start/stop")
            if "last" in spec:
                out.append(
                    Window(name, last=_number(w, "metrics.windows", name + ".last", spec["last"], True))
                )
            else:
                f = _number(w, "metrics.windows", name + ".last_fraction", spec["last_fraction"], True)
                if f > 1:
                    raise w.error("metrics.windows", name + ".last_fraction", "must be in (0, 1]")
                out.append(Window(name, last_fraction=f))
        else:
            start = _number(w, "metrics.windows", name + ".start", spec.get("start", 0.0))
            stop = _number(w, "metrics.windows", name + ".stop", spec.get("stop", math.inf))
            if not start < stop:
                raise w.error("metrics.windows", name, f"needs start < stop, got {start}, {stop}")
            out.append(Window(name, start=start, stop=stop))
    return tuple(out)


def _metrics(w, table) -> MetricSettings:
    _check_keys(w, "metrics", table, ("windows", "compute", "settling_tolerance", "diverged_threshold"))
    windows = _windows(w, table["windows"]) if "windows" in table else DEFAULT_WINDOWS
    compute = table.get("compute", list(METRIC_GROUPS))
    if not isinstance(compute, list) or any(c not in METRIC_GROUPS for c in compute):
        raise w.error(
            "metrics", "compute", f"must be a list drawn from {', '.join(METRIC_GROUPS)}, got {compute!r}"
        )
    return MetricSettings(
        windows=windows,
        compute=tuple(compute),
        settling_tolerance=_number(
            w, "metrics", "settling_tolerance", table.get("settling_tolerance", 1e-4), True
        ),
        diverged_threshold=_number(
            w, "metrics", "diverged_threshold", table.get("diverged_threshold", 1e-2), True
        ),
    )


#: A sweep of more runs than this needs ``max_runs`` (``--max-runs``) raised to its size: a grid
#: typed one order of magnitude too large should not start (10^6 runs hold ~1 GB in the client).
DEFAULT_MAX_RUNS = 10_000


def check_run_count(spec: "SweepSpec", max_runs: int | None) -> None:
    """Refuse (ValueError) a spec of more than ``max_runs`` runs, before they are made."""
    n = spec.count()
    if max_runs is not None and n > max_runs:
        raise ValueError(
            f"{spec.path}: the sweep has {n} runs, more than --max-runs {max_runs}; "
            f"pass --max-runs {n} to run them all"
        )


def load_spec(path, namespace_for_ssp=None, max_runs: int | None = DEFAULT_MAX_RUNS) -> SweepSpec:
    """Read and validate a sweep spec. `namespace_for_ssp(path, engine, parameter_set)` -> (Namespace,
    base values, contact model) is the hook for SSP archives (default:
    `ssp_namespace`). A spec of more than ``max_runs`` runs is refused
    before its runs are made (None: no limit)."""
    path = Path(path)
    w = _Where(path)
    if not path.is_file():
        raise ValueError(f"{path}: sweep spec not found")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text: {exc}") from None
    _check_keys(w, "", doc, ("sweep", "parameters", "grid", "sample", "case", "metrics"), ("sweep",))
    for section in ("sweep", "parameters", "grid", "sample", "metrics"):
        if section in doc and not isinstance(doc[section], dict):
            raise w.error("", section, "must be a table [" + section + "]")
    head = doc["sweep"]
    _check_keys(
        w,
        "sweep",
        head,
        ("name", "engine", "ssp", "parameter_set", "stop_time", "step_size", "algorithm"),
        ("stop_time",),
    )
    engine = head.get("engine", DEFAULT_ENGINE)
    if engine not in ENGINES:
        raise w.error("sweep", "engine", f"must be one of {', '.join(ENGINES)}, got {engine!r}")
    stop_time = _number(w, "sweep", "stop_time", head["stop_time"], positive=True)
    step_size = _number(w, "sweep", "step_size", head.get("step_size", 1e-3), positive=True)
    algorithm = head.get("algorithm", GAUSS_SEIDEL)
    if algorithm not in ALGORITHMS:
        raise w.error("sweep", "algorithm", f"must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    parameter_set = head.get("parameter_set")
    if parameter_set is not None and not isinstance(parameter_set, str):
        raise w.error("sweep", "parameter_set", f"must be a string, got {parameter_set!r}")
    ssp = ssp_bytes = None
    base: dict = {}
    contact = "linear"
    if "ssp" in head:
        if not isinstance(head["ssp"], str):
            raise w.error("sweep", "ssp", f"must be a path string, got {head['ssp']!r}")
        ssp = (path.parent / head["ssp"]).resolve()
        if not ssp.is_file():
            raise w.error("sweep", "ssp", f"SSP archive {ssp} not found")
        ssp_bytes = ssp.read_bytes()
    elif engine == "cosim":
        raise w.error(
            "sweep",
            "ssp",
            'the cosim engine (the default) needs the base SSP archive (ssp = "path.ssp"); '
            'engine = "monolithic" runs our five components without one',
        )
    if parameter_set is not None and ssp is None:
        raise w.error("sweep", "parameter_set", "a parameter set needs an SSP archive (ssp = ...)")
    if ssp is not None:
        try:
            namespace, base, contact = (namespace_for_ssp or ssp_namespace)(ssp, engine, parameter_set)
        except ValueError as exc:
            raise w.error("sweep", "ssp", str(exc)) from None
        if ssp.read_bytes() != ssp_bytes:  # what was read and checked is what the workers get
            raise w.error("sweep", "ssp", f"{ssp} changed while the spec was read: read it again")
    else:
        namespace = monolithic_namespace()

    def check_table(section, table):
        seen = {}
        out = {}
        for key, value in table.items():
            canon = _canonical(key)
            if canon in seen:
                raise w.error(section, key, f"same parameter as {seen[canon]!r}")
            seen[canon] = key
            out[key] = _check_value(w, section, key, value, namespace)
        return out

    fixed = check_table("parameters", doc.get("parameters", {}))
    grid = {}
    for key, axis in doc.get("grid", {}).items():
        grid[key] = _grid_axis(w, key, axis, namespace)
    sample = None
    if "sample" in doc:
        st = doc["sample"]
        _check_keys(
            w,
            "sample",
            st,
            ("method", "count", "seed", "ranges", "sampler"),
            ("method", "count", "seed", "ranges"),
        )
        sampler = st.get("sampler", DEFAULT_SAMPLER)
        if sampler not in SAMPLERS:
            raise w.error("sample", "sampler", f"must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
        methods = SAMPLE_METHODS[sampler]
        if st["method"] not in methods:
            hint = ' (sobol needs sampler = "qmc-1")' if st["method"] == "sobol" else ""
            raise w.error(
                "sample",
                "method",
                f"must be one of {', '.join(map(repr, methods))}, got {st['method']!r}{hint}",
            )
        for key in ("count", "seed"):
            v = st[key]
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "count" else 0):
                raise w.error("sample", key, f"must be an integer ≥ {1 if key == 'count' else 0}, got {v!r}")
        if st["method"] == "sobol" and st["count"] & (st["count"] - 1):
            raise w.error(
                "sample", "count", f"Sobol' points come in powers of two (1, 2, 4, ...), got {st['count']}"
            )
        if not isinstance(st["ranges"], dict) or not st["ranges"]:
            raise w.error("sample", "ranges", "must be a non-empty table [sample.ranges]")
        sample = {
            "sampler": sampler,
            "method": st["method"],
            "count": st["count"],
            "seed": st["seed"],
            "ranges": {k: _sample_range(w, k, r, namespace) for k, r in st["ranges"].items()},
        }
    cases = []
    raw_cases = doc.get("case", [])
    if not isinstance(raw_cases, list) or not all(isinstance(c, dict) for c in raw_cases):
        raise w.error("", "case", "must be an array of tables [[case]]")
    for i, case in enumerate(raw_cases):
        if not case:
            raise w.error(f"case {i + 1}", None, "empty case (give at least one parameter)")
        cases.append(check_table(f"case {i + 1}", case))

    # A parameter is given in one place only: otherwise which value wins would be a guess.
    owners: dict[str, tuple[str, str]] = {}  # element name -> (section, key)
    places = [("parameters", fixed), ("grid", grid)] + (
        [("sample.ranges", sample["ranges"])] if sample else []
    )

    def claim(section, key, shared):
        for name in _owned_names(namespace, key):
            if name in shared:
                other_section, other_key = shared[name]
                where = f"[{other_section}] as {other_key!r}" if other_section != section else repr(other_key)
                raise w.error(section, key, f"{name} is also set in {where}; set each parameter in one place")
            shared[name] = (section, key)

    for section, table in places:
        for key in table:
            claim(section, key, owners)
    for i, case in enumerate(cases):
        mine = dict(owners)
        for key in case:
            claim(f"case {i + 1}", key, mine)
    if engine == "monolithic":
        for section, table in places + [(f"case {i + 1}", c) for i, c in enumerate(cases)]:
            if "algorithm" in table:
                raise w.error(section, "algorithm", "only the cosim engine has a master algorithm")
    if "metrics" in doc:
        metric_settings = _metrics(w, doc["metrics"])
    else:
        metric_settings = MetricSettings()
    spec = SweepSpec(
        path=path,
        name=str(head.get("name", path.stem)),
        engine=engine,
        ssp=ssp,
        parameter_set=parameter_set,
        stop_time=stop_time,
        step_size=step_size,
        algorithm=algorithm,
        fixed=fixed,
        grid=grid,
        sample=sample,
        cases=cases,
        metrics=metric_settings,
        namespace=namespace,
        ssp_bytes=ssp_bytes,
        ssp_checked=ssp is not None and engine == "cosim" and namespace_for_ssp is None,
        ssp_base=base,
        contact=contact,
    )
    check_run_count(spec, max_runs)
    spec.runs()  # expand once here so that a repeated run is a spec error, not a runtime surprise
    return spec


def _owned_names(ns: Namespace, key: str) -> list[str]:
    if key in SETTINGS:
        return [key]
    return [v.name for v in ns.resolve(key)]
