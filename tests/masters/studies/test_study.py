"""`escmrac study`: the spec's checks, the scenario draws, the metrics against hand computations,
the controller kinds, and a small study end to end on a real Dask local cluster."""

from __future__ import annotations

import csv
import hashlib
import json
import math

import numpy as np
import pytest

from escmrac.controllers import experiment as shipped
from escmrac.controllers.experiment import tuned_settings
from escmrac.masters.studies import comparison
from escmrac.masters.studies.study import native_archive
from escmrac.masters.studies.study_spec import load_study_spec

SMALL = """
[study]
name = "small"
stop_time = 4.0
budget = 4
tuning_scenarios = 2
held_out = 3
seed = 7
contact = [1.0, 3.0]
late = 1.0

[spreads]
stiffness = 0.5
friction = 0.5
velocity_noise = [0.5e-4, 2e-4]
delay_steps = [0, 2]

[controllers.pd]
kind = "pd"
[controllers.mimo]
kind = "mimo"
fixed = { "c[3]" = 0.0 }
pd_from = "pd"
[controllers.paper-siso]
kind = "siso"
tune = false
"""


def write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "change,message",
    [
        (('kind = "pd"', 'kind = "pid"'), "[controllers.pd] kind: must be one of pd, dither, siso, mimo"),
        (("budget = 4", "budget = 0"), "[study] budget: must be an integer >= 1"),
        (("budget = 4", "budget = 2.5"), "[study] budget: must be an integer >= 1"),
        (("stiffness = 0.5", "stiffness = 1.5"), "[spreads] stiffness: a relative half-width must be < 1"),
        (("stiffness = 0.5", "stiffnes = 0.5"), "[spreads] stiffnes: unknown key"),
        (("contact = [1.0, 3.0]", "contact = [3.0, 1.0]"), "[study] contact: needs start < stop"),
        (('"c[3]" = 0.0', '"c[10]" = 0.0'), "fixed.c[10]: index out of range 0..9"),
        (('"c[3]" = 0.0', '"q[1]" = 0.0'), "fixed.q[1]: must be SETTING[INDEX]"),
        (("delay_steps = [0, 2]", "delay_steps = [0, 1.5]"), "[spreads] delay_steps: must be an integer"),
        (("tuning_scenarios = 2", "tuning_scenarios = 5"), "[study] budget: must be >= tuning_scenarios (5)"),
        (("late = 1.0", 'late = 1.0\nengine = "fmu"'), "[study] engine: must be one of native, loop"),
        (("delay_steps = [0, 2]", "delay_steps = [0, 101]"), "[spreads] delay_steps: the device FMU delays"),
        (
            ('pd_from = "pd"', 'pd_from = "mimo"'),
            "[controllers.mimo] pd_from: 'mimo' is no tuned pd controller",
        ),
    ],
)
def test_a_bad_spec_is_refused_naming_file_section_and_key(tmp_path, change, message):
    path = write(tmp_path, SMALL.replace(*change))
    with pytest.raises(ValueError) as err:
        load_study_spec(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_vary_needs_levels_of_one_length_and_valid_devices(tmp_path):
    with pytest.raises(ValueError, match=r"\[vary\]: every varied parameter needs the same number"):
        load_study_spec(write(tmp_path, SMALL + "[vary]\ncross_stiffness = [0.0, 1.0]\ngravity = [0.0]\n"))
    with pytest.raises(ValueError, match=r"\[vary\] nonsense: unknown device parameter"):
        load_study_spec(write(tmp_path, SMALL + "[vary]\nnonsense = [0.0, 1.0]\n"))
    with pytest.raises(ValueError, match="plasticine parameter stiffness must be > 0"):
        load_study_spec(write(tmp_path, SMALL + '[vary]\n"plasticine.stiffness" = [1.0, 0.0]\n'))
    spec = load_study_spec(
        write(tmp_path, SMALL + "[vary]\ncross_stiffness = [0.0, 5.0]\ngravity = [0.0, 9.81]\n")
    )
    assert spec.levels == [
        {"cross_stiffness": 0.0, "gravity": 0.0},
        {"cross_stiffness": 5.0, "gravity": 9.81},
    ]


def test_held_out_scenarios_are_a_seeded_latin_hypercube_within_the_spreads():
    spreads = {"stiffness": 0.5, "friction": 0.2, "velocity_noise": (1e-4, 3e-4), "delay_steps": (0, 2)}
    n = 12
    a = comparison.draw_scenarios(spreads, n, seed=3)
    assert a == comparison.draw_scenarios(spreads, n, seed=3)  # deterministic
    assert a != comparison.draw_scenarios(spreads, n, seed=4)
    seeds = [s["seed"] for s in a]
    assert len(set(seeds)) == n and comparison.nominal_scenario(3)["seed"] not in seeds
    for name, lo, hi in (("stiffness", 0.5, 1.5), ("friction", 0.8, 1.2), ("velocity_noise", 1e-4, 3e-4)):
        values = np.array([s[name] for s in a])
        assert np.all((values >= lo) & (values <= hi))
        # Latin hypercube: exactly one draw in each of the n equal strata of the range
        strata = np.floor((values - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n))
    delays = [s["delay_steps"] for s in a]
    assert set(delays) == {0, 1, 2} and all(isinstance(d, int) for d in delays)
    # the tuning scenarios: the nominal one first, then draws whose noise seeds no held-out one has
    tuning = comparison.tuning_scenarios(spreads, 4, seed=3)
    assert tuning[0] == comparison.nominal_scenario(3) and len(tuning) == 4
    assert not {s["seed"] for s in tuning} & set(seeds)
    assert all(0.5 <= s["stiffness"] <= 1.5 for s in tuning[1:])


def test_metrics_equal_hand_computations():
    t = np.arange(0, 10.0 + 1e-9, 1e-3)
    ref = np.zeros((len(t), 4))
    state = np.zeros_like(ref)
    state[:, 0] = 2e-4 * np.sin(2 * np.pi * t)  # e1: RMS A/√2 over whole periods, peak A
    state[:, 2] = np.where(t >= 8.0, 3e-5, 1e-5)  # e2: a step into the late window
    m = comparison.metrics(t, state, ref, contact=(2.0, 6.0), late=2.0, diverged=1e-3)
    assert m["contact_rms_1"] == pytest.approx(2e-4 / math.sqrt(2), rel=1e-3)
    assert m["contact_peak_1"] == pytest.approx(2e-4, rel=1e-6)
    assert m["contact_rms_2"] == pytest.approx(1e-5) and m["late_rms_2"] == pytest.approx(3e-5)
    late_rms_1 = math.sqrt(np.mean(state[t >= 8.0, 0] ** 2))
    contact = (t >= 2.0) & (t <= 6.0)
    expected = math.sqrt(np.mean(state[contact, 0] ** 2 + 1e-10)) + math.sqrt(late_rms_1**2 + 9e-10)
    assert m["objective"] == pytest.approx(expected, rel=1e-9) and not m["diverged"]
    state[5000, 0] = 2e-3  # above the divergence bound: the penalty, flagged
    m = comparison.metrics(t, state, ref, contact=(2.0, 6.0), late=2.0, diverged=1e-3)
    assert m["diverged"] and m["objective"] == comparison.PENALTY
    state[5000, 0] = np.nan
    assert comparison.metrics(t, state, ref, (2.0, 6.0), 2.0, 1e-3)["objective"] == comparison.PENALTY


def test_each_kind_maps_its_tuned_values_onto_the_controller():
    base = shipped.settings(mimo=True)
    pd = tuned_settings("pd", {"kp_1": 2e4, "kp_2": 3e4, "kd_1": 50.0, "kd_2": 60.0})
    assert not pd.adapt and np.all(pd.c == 0) and pd.pd_kp == (2e4, 3e4) and pd.pd_kd == (50.0, 60.0)
    values = {"c_factor_1": 0.5, "c_factor_2": 2.0, "omega_factor_1": 1.5, "omega_factor_2": 0.75}
    dither = tuned_settings("dither", values)
    assert dither.mimo and not dither.adapt
    np.testing.assert_array_equal(dither.c, base.c * np.repeat([0.5, 2.0], 5))
    np.testing.assert_array_equal(dither.omega, base.omega * np.repeat([1.5, 0.75], 5))
    siso = tuned_settings("siso", {**values, "g_1": 10.0, "g_2": 20.0}, {("c", 0): 9.0})
    assert not siso.mimo and siso.adapt and siso.pd_kp == base.pd_kp  # ESC kinds keep the shipped PD
    np.testing.assert_array_equal(siso.g, np.repeat([10.0, 20.0], 5))
    assert siso.c[0] == 9.0 and siso.c[1] == base.c[1] * 0.5  # fixed values win
    paper = tuned_settings("siso", {})  # untuned: the shipped paper-experiment-siso
    np.testing.assert_array_equal(paper.g, shipped.settings(mimo=False).g)
    assert {n for n, *_ in comparison.SEARCH_SPACES["mimo"]} == set(values) | {"g_1", "g_2"}


def test_a_scenario_scales_the_material_and_the_friction():
    p = comparison.scenario_device(
        {"cross_stiffness": 5.0}, {"stiffness": 1.5, "yield_force": 0.5, "friction": 0.8, "force_noise": 0.02}
    )
    d = comparison.scenario_device({}, {})
    assert p.cross_stiffness == 5.0 and p.force_noise == 0.02
    assert p.plasticine.stiffness == pytest.approx(1.5 * d.plasticine.stiffness)
    assert p.plasticine.yield_force == pytest.approx(0.5 * d.plasticine.yield_force)
    for name in ("viscous", "coulomb", "stiction"):
        np.testing.assert_allclose(getattr(p, name), 0.8 * np.array(getattr(d, name)))


def test_the_loop_engine_takes_any_delay_and_native_is_the_default(tmp_path):
    assert load_study_spec(write(tmp_path, SMALL)).engine == "native"
    text = SMALL.replace("late = 1.0", 'late = 1.0\nengine = "loop"').replace("[0, 2]", "[0, 101]")
    spec = load_study_spec(write(tmp_path, text))
    assert spec.engine == "loop" and spec.spreads["delay_steps"] == (0, 101)


def test_a_native_case_sets_the_controller_and_the_scenario_on_the_fmus():
    settings = tuned_settings("siso", {}, {("c", 0): 9.0})
    scenario = {"seed": 5, "delay_steps": 2, "stiffness": 1.5, "friction": 0.5}
    case = {"kind": "siso", "values": {}, "fixed": {("c", 0): 9.0}, "device": {"gravity": 1.0}}
    values = comparison.native_start_values({**case, "scenario": scenario})
    assert values["EscMracController.c[0]"] == 9.0 and values["EscMracController.mimo"] is False
    assert values["EscMracController.g[5]"] == settings.g[5] and values["EscMracController.pd_kp[1]"] == 1e4
    assert values["ThrustTubeDevice.seed"] == 5 and values["ThrustTubeDevice.delay_steps"] == 2
    device = comparison.scenario_device({"gravity": 1.0}, scenario)
    assert values["ThrustTubeDevice.plasticine_stiffness"] == device.plasticine.stiffness
    assert values["ThrustTubeDevice.viscous[2]"] == device.viscous[1] == 0.5 * 12.0
    assert values["ThrustTubeDevice.gravity"] == 1.0


@pytest.mark.slow
def test_small_study_end_to_end_on_a_local_dask_cluster(tmp_path, capsys):
    from escmrac.cli import main

    spec_path = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert main(["study", str(spec_path), "--output", str(out), "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert "tuning mimo: 4/4 runs" in err and "table" in err
    for name in ("table.csv", "table.md", "runs.csv", "tuning.csv", "tuned.json", "boxplots.png"):
        assert (out / name).stat().st_size > 0
    for ctrl in ("pd", "mimo", "paper-siso"):
        assert (out / f"fig5c-{ctrl}.png").stat().st_size > 0
    tuned = {c["controller"]: c for c in json.loads((out / "tuned.json").read_text())["controllers"]}
    # the same budget for every tuned controller; none for the shipped set
    assert tuned["pd"]["budget_used"] == tuned["mimo"]["budget_used"] == 4
    assert tuned["paper-siso"]["budget_used"] == 0 and tuned["paper-siso"]["tuned_values"] == {}
    assert tuned["mimo"]["settings"]["c"][3] == 0.0  # the fixed value held
    pd = tuned["pd"]["tuned_values"]  # pd_from: MIMO runs on the PD that pd tuned
    assert tuned["mimo"]["settings"]["pd_kp"] == [pd["kp_1"], pd["kp_2"]]
    assert tuned["mimo"]["settings"]["pd_kd"] == [pd["kd_1"], pd["kd_2"]]
    trials = list(csv.DictReader((out / "tuning.csv").open()))
    best = min((r for r in trials if r["controller"] == "mimo"), key=lambda r: float(r["objective"]))
    assert float(best["objective"]) == pytest.approx(tuned["mimo"]["tuning_objective_m"], rel=1e-12)
    # a held-out row rerun in this process (no Dask) gives the same figures
    runs = [r for r in csv.DictReader((out / "runs.csv").open()) if r["controller"] == "mimo"]
    assert len(runs) == 3
    spec = load_study_spec(spec_path)
    scenario = comparison.draw_scenarios(spec.spreads, spec.held_out, spec.seed)[1]
    fixed = {("c", 3): 0.0, ("pd_kp", 0): pd["kp_1"], ("pd_kp", 1): pd["kp_2"]}
    fixed.update({("pd_kd", 0): pd["kd_1"], ("pd_kd", 1): pd["kd_2"]})
    archive = native_archive(tmp_path / "native")
    system = {"sha256": hashlib.sha256(archive.read_bytes()).hexdigest(), "path": str(archive)}
    case = {
        "kind": "mimo", "values": tuned["mimo"]["tuned_values"], "fixed": fixed, "device": {},
        "scenario": scenario, "stop_time": 4.0, "step_size": 1e-3, "contact": (1.0, 3.0), "late": 1.0,
        "diverged": 5e-3, "system": system,
    }  # fmt: skip
    again = comparison.run_case(case)
    assert float(runs[1]["objective"]) == pytest.approx(again["objective"], rel=1e-12)
    assert float(runs[1]["late_rms_1"]) == pytest.approx(again["late_rms_1"], rel=1e-12)
    # the pure device loop, an independent implementation, agrees with the native FMU run
    loop = comparison.run_case({**case, "engine": "loop"})
    assert loop["objective"] == pytest.approx(again["objective"], rel=1e-9)
    assert scenario["delay_steps"] > 0  # the case exercises the FMU's sensor delay
    md = (out / "table.md").read_text()
    for ctrl in ("| pd |", "| mimo |", "| paper-siso |"):
        assert ctrl in md
    assert "95 % t-interval" in md and "0/3" in md


def test_the_interval_is_the_t_interval():
    from scipy import stats

    from escmrac.masters.studies.report import interval

    x = [1.0, 2.0, 4.0, 7.0]
    mean, lo, hi = interval(x)
    ref = stats.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=stats.sem(x))
    assert mean == pytest.approx(3.5) and (lo, hi) == pytest.approx(ref)
    assert math.isnan(interval([1.0])[1]) and interval([math.nan, 2.0, 2.0])[0] == 2.0


def _tuned(name, kind, runs):
    from escmrac.masters.studies.study import Tuned

    values = {f"{n}_{d}": 1.0 for n in ("c_factor", "omega_factor", "g") for d in "12"}
    return Tuned(0, name, kind, values, {}, 0.0, 3, runs=runs)


def _run(objective, late_rms_1, diverged=False):
    from escmrac.masters.studies.comparison import METRICS

    return {
        **{m: 0.0 for m in METRICS},
        "objective": objective,
        "late_rms_1": late_rms_1,
        "diverged": diverged,
    }


def test_table_counts_diverged_runs_in_the_objective_only():
    from escmrac.masters.studies.report import summary_rows

    runs = [_run(1e-4, 1e-5), _run(3e-4, 3e-5), _run(1.0, 0.02, diverged=True)]
    (row,) = summary_rows([_tuned("siso", "siso", runs)])
    assert row["diverged"] == 1 and row["scenarios"] == 3
    assert row["objective"] == pytest.approx((1e-4 + 3e-4 + 1.0) / 3)  # the penalty counts
    assert row["late_rms_1"] == pytest.approx(2e-5)  # the diverged run's error does not


def test_advantage_pairs_siso_and_mimo_by_name_on_the_scenarios_both_held():
    from escmrac.masters.studies.report import advantage_rows

    a = [_run(4e-4, 4e-5), _run(5e-4, 6e-5), _run(1.0, 0.03, diverged=True)]
    b = [_run(2e-4, 1e-5), _run(2e-4, 2e-5), _run(2e-4, 1e-5)]
    results = [
        _tuned("siso", "siso", b),
        _tuned("mimo", "mimo", b),
        _tuned("siso-tuned-pd", "siso", a),
        _tuned("mimo-tuned-pd", "mimo", b),
    ]
    rows = {r["siso"]: r for r in advantage_rows(results)}
    assert set(rows) == {"siso", "siso-tuned-pd"} and rows["siso-tuned-pd"]["mimo"] == "mimo-tuned-pd"
    assert rows["siso"]["objective"] == 0.0
    pair = rows["siso-tuned-pd"]
    assert pair["late_rms_1"] == pytest.approx(((4e-5 - 1e-5) + (6e-5 - 2e-5)) / 2)
    assert pair["objective"] == pytest.approx(((4e-4 - 2e-4) + (5e-4 - 2e-4) + (1.0 - 2e-4)) / 3)


def test_the_search_spaces_seeds_and_penalty_are_the_documented_ones(tmp_path):
    """docs/study.md, typed in: the log-uniform ranges per direction of each kind (SISO and MIMO the
    same six numbers); held-out scenario i has noise seed seed + 1 + i; the tuning scenarios are the
    nominal one (seed, no delay) and draws seeded from seed + 1000003; a diverged run scores 1 m;
    held_out >= 2."""

    def per_direction(*ranges):
        return {f"{n}_{d}": (lo, hi) for n, lo, hi in ranges for d in "12"}

    esc = per_direction(("c_factor", 0.01, 10.0), ("omega_factor", 0.5, 2.0), ("g", 1e2, 1e7))
    expected = {
        "pd": per_direction(("kp", 1e3, 1e5), ("kd", 20.0, 2000.0)),
        "dither": per_direction(("c_factor", 0.01, 10.0), ("omega_factor", 0.5, 2.0)),
        "siso": esc,
        "mimo": esc,
    }
    got = {kind: {n: (lo, hi) for n, lo, hi in space} for kind, space in comparison.SEARCH_SPACES.items()}
    assert got == expected
    spreads = {"stiffness": 0.5, "delay_steps": (0, 2)}
    held = comparison.draw_scenarios(spreads, 5, seed=7)
    assert [s["seed"] for s in held] == [8, 9, 10, 11, 12]
    tuning = comparison.tuning_scenarios(spreads, 3, seed=7)
    assert tuning[0]["seed"] == 7 and tuning[0].get("delay_steps", 0) == 0 and "stiffness" not in tuning[0]
    assert [s["seed"] for s in tuning[1:]] == [7 + 1_000_003, 7 + 1_000_004]
    assert comparison.PENALTY == 1.0  # m
    with pytest.raises(ValueError, match=r"\[study\] held_out: must be an integer >= 2"):
        load_study_spec(write(tmp_path, SMALL.replace("held_out = 3", "held_out = 1")))


@pytest.mark.slow  # optuna's import alone takes ~1 s
def test_tuning_spends_budget_over_tuning_scenarios_trials_each_scored_by_its_mean(tmp_path):
    """docs/study.md: `budget` runs per tuned controller, budget // tuning_scenarios trials, each
    trial's objective its mean over the same tuning scenarios. The runs are a stub (objective = a
    number per scenario) instead of Dask."""
    import io

    from escmrac.masters.studies import study

    spec = load_study_spec(write(tmp_path, SMALL.replace("budget = 4", "budget = 7")))  # 2 scenarios
    tuning = comparison.tuning_scenarios(spec.spreads, spec.tuning_scenarios, spec.seed)
    score = {s["seed"]: 1e-6 * (i + 1) for i, s in enumerate(tuning)}  # 1 µm and 2 µm

    class Runner:
        workers = 2
        cases = []

        def map(self, cases):
            self.cases += cases
            return [{"objective": score[c["scenario"]["seed"]]} for c in cases]

    runner = Runner()
    _, best, trials = study.tune(spec, spec.controllers[0], {}, {}, runner, io.StringIO())
    assert len(trials) == 7 // 2 and len(runner.cases) == 3 * 2  # 6 of the budget's 7 runs
    for i in range(3):  # every trial on the same two scenarios
        assert [c["scenario"] for c in runner.cases[2 * i : 2 * i + 2]] == tuning
    assert all(objective == pytest.approx(1.5e-6, rel=1e-12) for *_, objective in trials)
    assert best == pytest.approx(1.5e-6, rel=1e-12)


def test_a_study_writes_into_study_name_by_default(tmp_path, monkeypatch):
    """docs/study.md: `--output DIR`, default ./study-<name>."""
    import io

    from escmrac.masters.studies import study

    spec = load_study_spec(write(tmp_path, SMALL))

    def no_cluster(*args, **kw):
        raise OSError("stub: no cluster")

    monkeypatch.setattr(study, "start_client", no_cluster)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OSError, match="stub"):
        study.run_study(spec, log=io.StringIO())
    assert (tmp_path / "study-small").is_dir()


@pytest.mark.slow
def test_a_native_case_the_fmus_refuse_is_an_error_and_the_next_case_runs(tmp_path):
    # an FMU error that is no divergence (a delay beyond the device FMU's 100 steps) stops the
    # study with the FMU's message instead of scoring a "diverged" run; the loaded system it
    # happened on still gives the next case what the independent loop gives
    from escmrac.masters.errors import SimulationError

    archive = native_archive(tmp_path / "native")
    system = {"sha256": hashlib.sha256(archive.read_bytes()).hexdigest(), "path": str(archive)}
    case = {
        "kind": "mimo", "values": {}, "fixed": {}, "device": {}, "stop_time": 2.0, "step_size": 1e-3,
        "contact": (0.5, 1.5), "late": 0.5, "diverged": 5e-3, "system": system,
    }  # fmt: skip
    with pytest.raises(SimulationError, match=r"delay_steps must be in 0\.\.100"):
        comparison.run_case({**case, "scenario": {"seed": 3, "delay_steps": 101}})
    with pytest.raises(ValueError, match="breakaway"):  # the device's own check, before any FMU
        comparison.run_case({**case, "device": {"stiction": [0.5, 0.5]}, "scenario": {"seed": 3}})
    good = {**case, "scenario": {"seed": 3, "delay_steps": 1, "friction": 0.7}}
    native, loop = comparison.run_case(good), comparison.run_case({**good, "engine": "loop"})
    assert not native["diverged"] and native["objective"] == pytest.approx(loop["objective"], rel=1e-9)
