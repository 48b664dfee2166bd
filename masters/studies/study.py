"""`escmrac study SPEC`: tune every controller with the same budget, evaluate on held-out scenarios,
write the tables and figures (the method: `escmrac.masters.studies.comparison`; files: `report`)."""

from __future__ import annotations

import hashlib
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..structure.shipped import SYSTEM_DIR
from ..structure.packer import build_ssp
from ..sweep.runner import SspPayload, check_workers, start_client
from . import comparison, report, study_plots
from .study_spec import StudySpec


@dataclass
class Tuned:
    """One controller at one level: its tuned values, the tuning history and the held-out runs."""

    level: int
    name: str
    kind: str
    values: dict
    fixed: dict
    tuning_objective: float
    budget_used: int
    trials: list = field(default_factory=list)  # (number, values, objective)
    runs: list = field(default_factory=list)  # one metrics dict per held-out scenario
    series: dict | None = None  # the nominal run's errors (for Fig. 5(c))


class _Runner:
    """Maps run cases on the Dask client, in order."""

    def __init__(self, client):
        self.client = client
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))

    def map(self, cases: list[dict]) -> list[dict]:
        return self.client.gather(self.client.map(comparison.run_case, cases, pure=False))


def native_archive(folder: Path, log=None) -> Path:
    """Build the native FMUs of :data:`comparison.NATIVE_SYSTEM` (compiled once into the cache of
    `escmrac build`, ~/.cache/escmrac) and pack the system into ``folder``; returns the archive."""
    from ...fmus.toolchain.native_build import build_native_fmus  # loads the compiler tooling only here

    log = log or sys.stderr
    ssd = SYSTEM_DIR / f"{comparison.NATIVE_SYSTEM}.ssd"
    names = ("ReferenceSignal", "ReferenceModel", "EscMracController", "ThrustTubeDevice")
    build_native_fmus(folder, names=names, progress=lambda line: print(line, file=log, flush=True))
    return build_ssp(folder / "native" / "fmi2", folder / f"{comparison.NATIVE_SYSTEM}.ssp", ssd)


def _case(spec: StudySpec, kind: str, values: dict, fixed: dict, device: dict, scenario: dict, series=False):
    return {
        "engine": spec.engine,
        "system": spec.system,
        "kind": kind,
        "values": values,
        "fixed": fixed,
        "device": device,
        "scenario": scenario,
        "stop_time": spec.stop_time,
        "step_size": spec.step_size,
        "contact": spec.contact,
        "late": spec.late,
        "diverged": spec.diverged,
        "series": series,
    }


def tune(spec: StudySpec, ctrl, fixed: dict, device: dict, runner: _Runner, log) -> tuple[dict, float, list]:
    """TPE (optuna, seeded by the spec) over the kind's search space: ``spec.budget`` runs, i.e.
    budget // tuning_scenarios trials, each scored by its mean objective over the tuning
    scenarios; trials go in batches of one per worker. Returns (best values, objective, trials)."""
    import optuna  # loads only when a controller is tuned (start-up time)

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = {
        name: optuna.distributions.FloatDistribution(lo, hi, log=True)
        for name, lo, hi in comparison.SEARCH_SPACES[ctrl.kind]
    }
    sampler = optuna.samplers.TPESampler(seed=spec.seed, n_startup_trials=max(4, spec.budget // 4))
    study = optuna.create_study(direction="minimize", sampler=sampler)
    scenarios = comparison.tuning_scenarios(spec.spreads, spec.tuning_scenarios, spec.seed)
    n_trials = spec.budget // len(scenarios)
    trials = []
    while len(trials) < n_trials:
        batch = [study.ask(space) for _ in range(min(runner.workers, n_trials - len(trials)))]
        cases = [_case(spec, ctrl.kind, t.params, fixed, device, s) for t in batch for s in scenarios]
        results = runner.map(cases)
        for i, trial in enumerate(batch):
            mine = results[i * len(scenarios) : (i + 1) * len(scenarios)]
            objective = float(np.mean([r["objective"] for r in mine]))
            study.tell(trial, objective)
            trials.append((trial.number, dict(trial.params), objective))
        print(
            f"  tuning {ctrl.name}: {len(trials) * len(scenarios)}/{spec.budget} runs, best objective "
            f"{study.best_value * 1e6:.1f} µm",
            file=log,
            flush=True,
        )
    return dict(study.best_params), float(study.best_value), trials


def _fixed(ctrl, tuned_pd: dict) -> dict:
    """The controller's fixed settings, with the PD gains of its ``pd_from`` controller."""
    fixed = dict(ctrl.fixed)
    if ctrl.pd_from:
        v = tuned_pd[ctrl.pd_from]
        for i, d in enumerate("12"):
            fixed[("pd_kp", i)], fixed[("pd_kd", i)] = v[f"kp_{d}"], v[f"kd_{d}"]
    return fixed


def run_study(spec: StudySpec, output: Path | None = None, scheduler=None, workers=None, log=None):
    """Run the whole study; returns (output folder, list of Tuned, wall time [s])."""
    log = log or sys.stderr
    output = Path(output or f"study-{spec.name}")
    output.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    client, cluster = start_client(scheduler, workers)
    payload = None
    try:
        check_workers(client)
        spec.system = None
        if spec.engine == "native":  # the archive travels to every worker once, as a sweep's
            with tempfile.TemporaryDirectory(prefix="escmrac-study-") as tmp:
                data = native_archive(Path(tmp), log).read_bytes()
            sha = hashlib.sha256(data).hexdigest()
            payload = f"escmrac-study-{sha[:16]}-{uuid.uuid4().hex[:8]}"
            client.register_plugin(SspPayload(payload, data), name=payload)
            spec.system = {"sha256": sha, "payload": payload}
        runner = _Runner(client)
        scenarios = comparison.draw_scenarios(spec.spreads, spec.held_out, spec.seed)
        results = []
        for level, overrides in enumerate(spec.levels):
            device = {**spec.device, **overrides}
            if overrides:
                print(f"level {level}: {overrides}", file=log, flush=True)
            tuned_pd = {}
            for ctrl in spec.controllers:
                fixed = _fixed(ctrl, tuned_pd)
                if ctrl.tune:
                    values, objective, trials = tune(spec, ctrl, fixed, device, runner, log)
                else:
                    values, objective, trials = {}, float("nan"), []
                if ctrl.kind == "pd" and ctrl.tune:
                    tuned_pd[ctrl.name] = values
                used = len(trials) * spec.tuning_scenarios
                tuned = Tuned(level, ctrl.name, ctrl.kind, values, fixed, objective, used, trials)
                cases = [_case(spec, ctrl.kind, values, fixed, device, s) for s in scenarios]
                fig5c = comparison.nominal_scenario(spec.seed)
                cases.append(_case(spec, ctrl.kind, values, fixed, device, fig5c, True))
                *held_out, nominal = runner.map(cases)
                tuned.runs = [{**s, **r} for s, r in zip(scenarios, held_out)]
                tuned.series = nominal.pop("series", None)
                print(
                    f"{ctrl.name}: held-out mean objective "
                    f"{sum(r['objective'] for r in held_out) / len(held_out) * 1e6:.1f} µm",
                    file=log,
                    flush=True,
                )
                results.append(tuned)
    finally:
        if payload is not None:
            try:
                client.unregister_worker_plugin(payload)  # free the bytes on a shared cluster
            except Exception:  # noqa: BLE001 - a scheduler that went away: nothing left to free
                pass
        client.close()
        if cluster is not None:
            cluster.close()
    files = report.write_all(spec, results, output)
    files += study_plots.write_figures(results, spec.levels, output)
    for path in files:
        print(f"wrote {path}", file=log)
    return output, results, time.perf_counter() - start
