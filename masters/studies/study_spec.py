"""The spec of a comparison study (`escmrac study SPEC`): TOML, every key checked, errors name the key.

Format (docs/study.md has it in full, `examples/study_device.toml` is one):

    [study]       name, stop_time [s], step_size [s], budget (tuning runs per controller), seed,
                  tuning_scenarios (runs per trial), held_out (scenarios), contact = [t0, t1] [s],
                  late [s], diverged [m], engine = "native" (default: the native FMUs through
                  the master) | "loop" (the pure numpy device loop)
    [device]      device parameters held for every run: DeviceParameters fields (scalars, or
                  [axis 1, axis 2] pairs) and "plasticine.<field>" (PlasticineParameters)
    [spreads]     how each held-out scenario is drawn: relative half-widths of uniform factors
                  (stiffness, yield_force, friction) and ranges [lo, hi] (velocity_noise [m/s],
                  force_noise [N], delay_steps [steps])
    [controllers.NAME]  kind = "pd" | "dither" | "siso" | "mimo"; tune = true (false: the shipped
                  Sec. IV-B values as they are); fixed = {"c[3]" = 0.0, ...} settings held fixed;
                  pd_from = "OTHER": the PD gains tuned by the earlier pd controller OTHER
    [vary]        optional: one or more device parameters, each a list of the same length; the
                  study is repeated at each level (e.g. the coupling strength)
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from ...fmus.hil.device import DeviceParameters
from ...fmus.slaves.escmrac_thrusttube_device import MAX_DELAY_STEPS
from ...fmus.models.plasticine import PlasticineParameters

KINDS = ("pd", "dither", "siso", "mimo")
#: Where the runs go: the native FMUs of engraving_device_native through the master, or the loop.
ENGINES = ("native", "loop")
#: Settings a controller's ``fixed`` table may hold, with their length (an index in brackets).
FIXED_SETTINGS = {"c": 10, "omega": 10, "g": 10, "pd_kp": 2, "pd_kd": 2}
SPREAD_FACTORS = ("stiffness", "yield_force", "friction")
SPREAD_RANGES = ("velocity_noise", "force_noise", "delay_steps")
DEVICE_FIELDS = {f.name for f in fields(DeviceParameters)} - {"plasticine", "x0", "travel"}
PLASTICINE_FIELDS = {f.name for f in fields(PlasticineParameters)}
STUDY_KEYS = (
    "name",
    "stop_time",
    "step_size",
    "budget",
    "seed",
    "tuning_scenarios",
    "held_out",
    "contact",
    "late",
    "diverged",
    "engine",
)


@dataclass
class ControllerSpec:
    name: str
    kind: str
    tune: bool = True
    fixed: dict = field(default_factory=dict)  # {(setting, index): value}
    pd_from: str | None = None  # the pd controller whose tuned PD gains this one keeps


@dataclass
class StudySpec:
    name: str
    path: Path
    stop_time: float = 20.0
    step_size: float = 1e-3
    budget: int = 40
    seed: int = 0
    tuning_scenarios: int = 3
    held_out: int = 20
    contact: tuple = (3.0, 14.0)
    late: float = 5.0
    diverged: float = 5e-3
    engine: str = "native"
    system: dict | None = None  # set by run_study: the native archive's {"sha256", "payload"}
    device: dict = field(default_factory=dict)
    spreads: dict = field(default_factory=dict)
    controllers: list = field(default_factory=list)
    vary: dict = field(default_factory=dict)

    @property
    def levels(self) -> list[dict]:
        """The device overrides of each level: one level (no override) without [vary]."""
        if not self.vary:
            return [{}]
        n = len(next(iter(self.vary.values())))
        return [{name: values[i] for name, values in self.vary.items()} for i in range(n)]


class _Where:
    def __init__(self, path: Path):
        self.path = path

    def error(self, section: str, key: str | None, problem: str) -> ValueError:
        where = f"[{section}]" + (f" {key}" if key else "")
        return ValueError(f"{self.path}: {where}: {problem}")


def _number(w, section, key, value, lo=None, integer=False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and integer:
        ok = float(value).is_integer()
    if not ok or (lo is not None and value < lo):
        kind = "an integer" if integer else "a finite number"
        raise w.error(section, key, f"must be {kind}" + (f" >= {lo:g}" if lo is not None else ""))
    return int(value) if integer else float(value)


def _device_value(w, section, key, value):
    """A device override: a number or, for a per-axis field, two numbers."""
    name = key.removeprefix("plasticine.")
    known = PLASTICINE_FIELDS if key.startswith("plasticine.") else DEVICE_FIELDS
    if name not in known:
        choices = ", ".join(sorted(DEVICE_FIELDS) + [f"plasticine.{n}" for n in sorted(PLASTICINE_FIELDS)])
        raise w.error(section, key, f"unknown device parameter (known: {choices})")
    if isinstance(value, list):
        if len(value) != 2:
            raise w.error(section, key, "a per-axis value is [axis 1, axis 2]")
        return [_number(w, section, key, v) for v in value]
    return _number(w, section, key, value)


def _check_keys(w, section, table, allowed):
    if not isinstance(table, dict):
        raise w.error(section, None, "must be a table")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise w.error(section, unknown[0], f"unknown key (allowed: {', '.join(allowed)})")


def _controller(w, name, table) -> ControllerSpec:
    section = f"controllers.{name}"
    _check_keys(w, section, table, ("kind", "tune", "fixed", "pd_from"))
    kind = table.get("kind")
    if kind not in KINDS:
        raise w.error(section, "kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    tune = table.get("tune", True)
    if not isinstance(tune, bool):
        raise w.error(section, "tune", "must be true or false")
    fixed = {}
    for key, value in (table.get("fixed") or {}).items():
        setting, _, rest = key.partition("[")
        if setting not in FIXED_SETTINGS or not rest.endswith("]") or not rest[:-1].isdigit():
            raise w.error(section, f"fixed.{key}", f"must be SETTING[INDEX] of {', '.join(FIXED_SETTINGS)}")
        index = int(rest[:-1])
        if index >= FIXED_SETTINGS[setting]:
            raise w.error(section, f"fixed.{key}", f"index out of range 0..{FIXED_SETTINGS[setting] - 1}")
        fixed[(setting, index)] = _number(w, section, f"fixed.{key}", value)
    pd_from = table.get("pd_from")
    if pd_from is not None and (kind == "pd" or not isinstance(pd_from, str)):
        raise w.error(section, "pd_from", "names a tuned pd controller, for a controller of another kind")
    return ControllerSpec(name, kind, tune, fixed, pd_from)


def load_study_spec(path) -> StudySpec:
    """Read and check a study spec; raises ValueError naming the file, section and key."""
    path = Path(path)
    w = _Where(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: study spec not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    _check_keys(w, "top level", data, ("study", "device", "spreads", "controllers", "vary"))
    study = data.get("study", {})
    _check_keys(w, "study", study, STUDY_KEYS)
    spec = StudySpec(name=str(study.get("name", path.stem)), path=path)
    spec.stop_time = _number(w, "study", "stop_time", study.get("stop_time", spec.stop_time), lo=1e-9)
    spec.step_size = _number(w, "study", "step_size", study.get("step_size", spec.step_size), lo=1e-9)
    spec.budget = _number(w, "study", "budget", study.get("budget", spec.budget), lo=1, integer=True)
    spec.seed = _number(w, "study", "seed", study.get("seed", spec.seed), lo=0, integer=True)
    spec.tuning_scenarios = _number(
        w,
        "study",
        "tuning_scenarios",
        study.get("tuning_scenarios", spec.tuning_scenarios),
        lo=1,
        integer=True,
    )
    if spec.budget < spec.tuning_scenarios:
        raise w.error(
            "study", "budget", f"must be >= tuning_scenarios ({spec.tuning_scenarios}): a trial runs each"
        )
    spec.held_out = _number(w, "study", "held_out", study.get("held_out", spec.held_out), lo=2, integer=True)
    spec.late = _number(w, "study", "late", study.get("late", spec.late), lo=1e-9)
    spec.diverged = _number(w, "study", "diverged", study.get("diverged", spec.diverged), lo=1e-12)
    contact = study.get("contact", list(spec.contact))
    if not isinstance(contact, list) or len(contact) != 2:
        raise w.error("study", "contact", "must be [start, stop] in s")
    t0, t1 = (_number(w, "study", "contact", t, lo=0.0) for t in contact)
    if not t0 < t1 <= spec.stop_time:
        raise w.error("study", "contact", f"needs start < stop <= stop_time ({spec.stop_time:g} s)")
    spec.contact = (t0, t1)
    if spec.late > spec.stop_time:
        raise w.error("study", "late", f"must be <= stop_time ({spec.stop_time:g} s)")
    spec.engine = study.get("engine", spec.engine)
    if spec.engine not in ENGINES:
        raise w.error("study", "engine", f"must be one of {', '.join(ENGINES)}, got {spec.engine!r}")

    device = data.get("device", {})
    _check_keys(w, "device", device, list(device))
    spec.device = {key: _device_value(w, "device", key, value) for key, value in device.items()}

    spreads = data.get("spreads", {})
    _check_keys(w, "spreads", spreads, SPREAD_FACTORS + SPREAD_RANGES)
    for key, value in spreads.items():
        if key in SPREAD_FACTORS:
            half = _number(w, "spreads", key, value, lo=0.0)
            if half >= 1.0:
                raise w.error("spreads", key, "a relative half-width must be < 1 (factors stay > 0)")
            spec.spreads[key] = half
        else:
            if not isinstance(value, list) or len(value) != 2:
                raise w.error("spreads", key, "must be [lo, hi]")
            lo, hi = (_number(w, "spreads", key, v, lo=0.0, integer=key == "delay_steps") for v in value)
            if lo > hi:
                raise w.error("spreads", key, "needs lo <= hi")
            if key == "delay_steps" and hi > MAX_DELAY_STEPS and spec.engine == "native":
                raise w.error("spreads", key, f"the device FMU delays by at most {MAX_DELAY_STEPS} steps")
            spec.spreads[key] = (lo, hi)

    controllers = data.get("controllers", {})
    if not controllers:
        raise w.error("controllers", None, "name at least one controller ([controllers.NAME] kind = ...)")
    _check_keys(w, "controllers", controllers, list(controllers))
    spec.controllers = [_controller(w, name, table) for name, table in controllers.items()]
    tuned_pd = set()
    for ctrl in spec.controllers:
        if ctrl.pd_from is not None and ctrl.pd_from not in tuned_pd:
            raise w.error(
                f"controllers.{ctrl.name}", "pd_from", f"{ctrl.pd_from!r} is no tuned pd controller above it"
            )
        if ctrl.kind == "pd" and ctrl.tune:
            tuned_pd.add(ctrl.name)

    vary = data.get("vary", {})
    _check_keys(w, "vary", vary, list(vary))
    lengths = set()
    for key, values in vary.items():
        if not isinstance(values, list) or not values:
            raise w.error("vary", key, "must be a non-empty list of levels")
        spec.vary[key] = [_device_value(w, "vary", key, v) for v in values]
        lengths.add(len(values))
    if len(lengths) > 1:
        raise w.error("vary", None, "every varied parameter needs the same number of levels")
    for level in spec.levels:  # every level must make a valid device
        try:
            device_parameters({**spec.device, **level})
        except ValueError as exc:
            raise w.error("vary" if level else "device", None, str(exc)) from None
    return spec


def device_parameters(overrides: dict) -> DeviceParameters:
    """DeviceParameters with the spec's overrides ({"field": v, "plasticine.field": v})."""
    plasticine = {
        k.removeprefix("plasticine."): v for k, v in overrides.items() if k.startswith("plasticine.")
    }
    device = {k: v for k, v in overrides.items() if not k.startswith("plasticine.")}
    return DeviceParameters(**device, plasticine=PlasticineParameters(**plasticine))
