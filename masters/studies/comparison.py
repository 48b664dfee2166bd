"""A fair comparison of controllers on the ThrustTube device (`escmrac study SPEC`).

Every controller of the spec is tuned by the same optimizer (optuna's TPE sampler, seeded) with
the same budget of runs on the same objective: its mean over the tuning scenarios (the nominal
one and draws of the spreads, :func:`tuning_scenarios`); the tuned sets are then run on held-out
scenarios (a noise seed and a draw of the spreads each) and reported with 95 %
intervals. What each kind tunes, on a log scale (factors multiply the Sec. IV-B values of
`escmrac.controllers.experiment.tuned_settings`; "per direction" = one value for the loops of u1,
j = 0..4, and one for u2, j = 5..9):

=========  ==========================================================  ========================
kind       controller                                                  tuned (per direction)
=========  ==========================================================  ========================
pd         the fixed-gain PD + the law's feed-forward â(0)·v, no ESC   K_p [N/m], K_d [N s/m]
dither     MIMO dithers with adaptation off (g = 0): ǎ = â(0) + dither  c factor, ω factor
siso       SISO ESC-MRAC (loops 0–2, 5–7, each direction its own J_i)  c factor, ω factor, g
mimo       MIMO ESC-MRAC (all ten loops on the global J)               c factor, ω factor, g
=========  ==========================================================  ========================

The ESC kinds keep the shipped PD (K_p = 1e4 N/m, K_d = 200 N s/m); their phases φ_j are designed
for the tuned ω with the PD folded in (the controller's own design). The objective is

    objective = RMS |e| over the in-contact window + RMS |e| over the late window   [m]

with |e| the norm of [e1, e2]; a diverged run (a non-finite state or |e| above ``diverged``)
scores :data:`PENALTY`. Runs go through the master on the native FMUs of
:data:`NATIVE_SYSTEM` (engine "native": a `LoadedSystem` per worker process, reset per run, the
run's controller and scenario as start values) or through the pure device loop
`simulate_device_loop` (engine "loop"; the two agree to 1.4e-15 m, docs/study.md), mapped on
Dask workers by the sweep's client (`escmrac.masters.sweep.runner.start_client`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from ...controllers.experiment import tuned_settings
from ...controllers import presets
from ...fmus.hil.emulator import simulate_device_loop
from ...fmus.slaves.escmrac_thrusttube_device import parameter_values as device_values
from ..errors import SimulationError
from ..structure.systems import controller_values
from ..sweep.runner import SystemCache, divergence, payload_bytes
from .study_spec import ENGINES, SPREAD_FACTORS, SPREAD_RANGES, device_parameters

#: Objective of a diverged run [m] (orders above any tracking error a run that holds reaches).
PENALTY = 1.0
#: Log-uniform search ranges of each kind: (name, low, high); "_1" is u1's loops, "_2" u2's.
_PER_DIRECTION = (("c_factor", 1e-2, 1e1), ("omega_factor", 0.5, 2.0))
SEARCH_SPACES = {
    "pd": [(f"{n}_{d}", lo, hi) for n, lo, hi in (("kp", 1e3, 1e5), ("kd", 20.0, 2e3)) for d in "12"],
    "dither": [(f"{n}_{d}", lo, hi) for n, lo, hi in _PER_DIRECTION for d in "12"],
    "siso": [(f"{n}_{d}", lo, hi) for n, lo, hi in (*_PER_DIRECTION, ("g", 1e2, 1e7)) for d in "12"],
}
SEARCH_SPACES["mimo"] = SEARCH_SPACES["siso"]
METRICS = [f"{w}_{s}_{d}" for w in ("contact", "late") for s in ("rms", "peak") for d in "12"]
#: Unit and meaning of each metric column (metric names: window_statistic_direction).
METRIC_DEFINITIONS = {
    "objective": "RMS |e| in contact + RMS |e| late [m] (the tuning objective)",
    **{
        f"{w}_{s}_{d}": f"{'RMS' if s == 'rms' else 'peak'} |e{d}| over the {w} window [m]"
        for w in ("contact", "late")
        for s in ("rms", "peak")
        for d in "12"
    },
}


def scenario_device(device: dict, scenario: dict):
    """DeviceParameters of one scenario: the spec's device with the scenario's factors and noise."""
    p = device_parameters(device)
    friction = scenario.get("friction", 1.0)
    plasticine = replace(
        p.plasticine,
        stiffness=p.plasticine.stiffness * scenario.get("stiffness", 1.0),
        yield_force=p.plasticine.yield_force * scenario.get("yield_force", 1.0),
    )
    return replace(
        p,
        viscous=tuple(friction * v for v in p.viscous),
        coulomb=tuple(friction * v for v in p.coulomb),
        stiction=tuple(friction * v for v in p.stiction),
        velocity_noise=scenario.get("velocity_noise", p.velocity_noise),
        force_noise=scenario.get("force_noise", p.force_noise),
        plasticine=plasticine,
    )


def draw_scenarios(spreads: dict, n: int, seed: int, first_noise_seed: int | None = None) -> list[dict]:
    """n scenarios: a Latin hypercube over the spreads (scipy.stats.qmc, seeded by ``seed``) and a
    noise seed each, ``first_noise_seed`` + i (default seed + 1 + i: never the nominal seed)."""
    first = seed + 1 if first_noise_seed is None else first_noise_seed
    names = [k for k in SPREAD_FACTORS + SPREAD_RANGES if k in spreads]
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(n) if names else np.zeros((n, 0))
    scenarios = []
    for i in range(n):
        scenario = {"id": i + 1, "seed": first + i}
        for name, u in zip(names, unit[i]):
            if name in SPREAD_FACTORS:
                scenario[name] = 1.0 + spreads[name] * (2.0 * u - 1.0)
            elif name == "delay_steps":
                lo, hi = spreads[name]
                scenario[name] = int(lo + min(math.floor(u * (hi - lo + 1)), hi - lo))
            else:
                lo, hi = spreads[name]
                scenario[name] = lo + u * (hi - lo)
        scenarios.append(scenario)
    return scenarios


def nominal_scenario(seed: int) -> dict:
    """The spec's device as given, noise seed ``seed``, no delay (the runs of Fig. 5(c))."""
    return {"id": 0, "seed": seed}


#: Offset of the tuning draws' seeds: far from the held-out scenarios' seed + 1 ... seed + n.
TUNING_SEED_OFFSET = 1_000_003


def tuning_scenarios(spreads: dict, n: int, seed: int) -> list[dict]:
    """The scenarios a trial runs: the nominal one and n − 1 draws of the spreads with seeds of
    their own (disjoint from every held-out scenario's), so a tuned set must hold beyond one case."""
    base = seed + TUNING_SEED_OFFSET
    draws = draw_scenarios(spreads, n - 1, base, first_noise_seed=base) if n > 1 else []
    return [nominal_scenario(seed)] + [{**d, "id": f"tuning-{d['id']}"} for d in draws]


#: The system the native engine runs (FMI 2.0, every component native C; `escmrac build`).
NATIVE_SYSTEM = "engraving_device_native"
#: Its parameter set: the reference model's A* and prefilter; the controller's and the device's
#: values are every run's own start values (`native_start_values`).
PARAMETER_SET = "paper-experiment"
#: What a native run records: the undelayed encoder positions and the reference (the metrics').
RECORD = [
    "ThrustTubeDevice.x1_undelayed",
    "ThrustTubeDevice.x2_undelayed",
    "ReferenceModel.x1_ref",
    "ReferenceModel.x2_ref",
]
#: This process's loaded systems (a Dask worker's: one per archive, loaded at its first case).
_SYSTEMS = SystemCache(limit=2, record=RECORD)


def native_start_values(case: dict) -> dict:
    """The start values of ``case``'s run of :data:`NATIVE_SYSTEM`: every controller parameter of
    its settings, every device parameter of its scenario, the noise seed and the delay."""
    scenario = case["scenario"]
    settings = tuned_settings(case["kind"], case["values"], case["fixed"])
    values = {f"EscMracController.{k}": v for k, v in controller_values(settings).items()}
    device = device_values(scenario_device(case["device"], scenario))
    device.update(seed=int(scenario["seed"]), delay_steps=int(scenario.get("delay_steps", 0)))
    return values | {f"ThrustTubeDevice.{k}": v for k, v in device.items()}


def _native_run(case: dict) -> dict:
    """``case`` on this process's loaded native system: time, state (positions in columns 0, 2;
    the undelayed encoder readings, as the loop's state) and ref_state."""
    system_ref = case["system"]
    sha, payload, path = system_ref["sha256"], system_ref.get("payload"), system_ref.get("path")
    data = b""
    if not _SYSTEMS.has(sha, PARAMETER_SET):
        data = payload_bytes(payload) if payload else Path(path).read_bytes()
    system = _SYSTEMS.load(sha, PARAMETER_SET, data)
    fmu_log = logging.getLogger("escmrac.fmu")  # the FMUs' messages (masters/cosim/slave.py)
    level = fmu_log.level
    # a poorly tuned trial raises controller alarms (J above j_max) by the thousand: its metrics
    # say so; the FMUs' errors still reach the SimulationError's message
    fmu_log.setLevel(logging.ERROR)
    try:
        res = system.run(
            start_values=native_start_values(case), stop_time=case["stop_time"], step_size=case["step_size"]
        )
    except SimulationError:
        raise
    except Exception:  # the master did not expect it: start from a fresh system next time
        _SYSTEMS.discard(sha, PARAMETER_SET)
        raise
    finally:
        fmu_log.setLevel(level)
    if not res.complete:
        raise RuntimeError(f"the co-simulation stopped early: {res.metadata.get('error')}")
    n = len(res.time)
    state, ref_state = np.zeros((n, 4)), np.zeros((n, 4))
    state[:, 0], state[:, 2] = res[RECORD[0]], res[RECORD[1]]
    ref_state[:, 0], ref_state[:, 2] = res[RECORD[2]], res[RECORD[3]]
    return {"time": np.asarray(res.time, float), "state": state, "ref_state": ref_state}


def _loop_run(case: dict) -> dict:
    scenario = case["scenario"]
    return simulate_device_loop(
        tuned_settings(case["kind"], case["values"], case["fixed"]),
        case["stop_time"],
        case["step_size"],
        params=scenario_device(case["device"], scenario),
        seed=scenario["seed"],
        a_star=presets.A_STAR_EXPERIMENT,
        delay_steps=scenario.get("delay_steps", 0),
    )


def run_case(case: dict) -> dict:
    """One run (a Dask task): the metrics of ``case`` (and its error series if ``series``), on
    ``case["engine"]`` (default native: ``case["system"]`` names the archive, {"sha256", and
    "payload": the Dask worker plugin holding its bytes, or "path"})."""
    engine = case.get("engine", "native")
    if engine not in ENGINES:
        raise ValueError(f"unknown study engine {engine!r} (known: {', '.join(ENGINES)})")
    try:
        with np.errstate(all="ignore"):
            out = _native_run(case) if engine == "native" else _loop_run(case)
    except SimulationError as exc:  # native: a value left its finite range (the master's guard)
        if not divergence(exc):
            raise
        return _diverged(str(exc))
    except (ValueError, FloatingPointError, OverflowError) as exc:  # loop: a run that blew up
        if engine == "native":
            raise
        return _diverged(str(exc))
    result = metrics(
        out["time"], out["state"], out["ref_state"], case["contact"], case["late"], case["diverged"]
    )
    if case.get("series"):
        e = out["state"][:, [0, 2]] - out["ref_state"][:, [0, 2]]
        result["series"] = {"time": out["time"], "e1": e[:, 0], "e2": e[:, 1]}
    return result


def _diverged(error: str) -> dict:
    return {**{m: math.nan for m in METRICS}, "objective": PENALTY, "diverged": True, "error": error}


def metrics(time, state, ref_state, contact, late: float, diverged: float) -> dict:
    """In-contact and late RMS and peak |e_i| per direction [m], the objective, and divergence."""
    e = np.asarray(state)[:, [0, 2]] - np.asarray(ref_state)[:, [0, 2]]
    windows = {"contact": (time >= contact[0]) & (time <= contact[1]), "late": time >= time[-1] - late}
    out = {}
    for w, sel in windows.items():
        for d in (0, 1):
            out[f"{w}_rms_{d + 1}"] = float(np.sqrt(np.mean(e[sel, d] ** 2)))
            out[f"{w}_peak_{d + 1}"] = float(np.max(np.abs(e[sel, d])))
    norm2 = np.sum(e**2, axis=1)
    bad = not np.all(np.isfinite(e)) or float(np.max(np.sqrt(norm2))) > diverged
    objective = math.sqrt(np.mean(norm2[windows["contact"]])) + math.sqrt(np.mean(norm2[windows["late"]]))
    out["objective"] = PENALTY if bad or not math.isfinite(objective) else objective
    out["diverged"] = bool(bad)
    return out
