"""Sweep specs: run sets (grid, lists, random/LHS with a seed, cases), validation errors, the
monolithic parameter table, run identity, and the metrics against independent formulas."""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from escmrac.controllers import presets
from escmrac.controllers.design import demodulation_phases
from escmrac.masters.cosim import algorithm
from escmrac.masters.results import metrics as base_metrics
from escmrac.masters.sweep import spec
from escmrac.masters.sweep.spec import (
    MONOLITHIC_TABLE,
    MetricSettings,
    Window,
    build_scenario,
    load_spec,
    monolithic_namespace,
)


def write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


HEAD = """
[sweep]
engine = "monolithic"
stop_time = 1.5
"""
SAMPLE = '[sample]\nmethod = "random"\ncount = 2\nseed = 0\n[sample.ranges]\n'


def test_grid_is_the_full_product_of_lists_and_ranges(tmp_path):
    spec = load_spec(
        write(
            tmp_path,
            HEAD
            + """
        [grid]
        "ContactEnvironment.k_e" = { start = 1.0, stop = 3.0, num = 5 }
        "ContactEnvironment.d_e" = [0.5, 1.5]
        "EscMracController.g" = { start = 1e6, stop = 1e9, num = 4, scale = "log" }
        """,
        )
    )
    runs = spec.runs()
    assert len(runs) == 5 * 2 * 4
    ks = sorted({r.values["ContactEnvironment.k_e"] for r in runs})
    assert ks == pytest.approx([1.0, 1.5, 2.0, 2.5, 3.0])
    gs = sorted({r.values["EscMracController.g[0]"] for r in runs})
    assert gs == pytest.approx([1e6, 1e7, 1e8, 1e9], rel=1e-12)
    # an array name without index sets all ten g_j
    for r in runs:
        assert len({r.values[f"EscMracController.g[{j}]"] for j in range(10)}) == 1
    assert len({r.run_id for r in runs}) == len(runs)
    # an axis of one point; a log axis may start below 1 (the bounds need only be > 0)
    edge = HEAD + '[grid]\n"ContactEnvironment.k_e" = { start = 1.0, stop = 2.0, num = 1 }\n'
    edge += '"ContactEnvironment.d_e" = { start = 0.25, stop = 0.5, num = 2, scale = "log" }\n'
    runs = load_spec(write(tmp_path, edge, "edge.toml")).runs()
    assert [(r.values["ContactEnvironment.k_e"], r.values["ContactEnvironment.d_e"]) for r in runs] == [
        (1.0, pytest.approx(0.25, rel=1e-12)),
        (1.0, pytest.approx(0.5, rel=1e-12)),
    ]


def test_latin_hypercube_is_stratified_and_seeded(tmp_path):
    text = (
        HEAD
        + """
        [sample]
        method = "latin-hypercube"
        count = 16
        seed = 3
        [sample.ranges]
        "ContactEnvironment.k_e" = { low = 1.0, high = 3.0 }
        "EscMracController.g[0]" = { low = 1e6, high = 1e10, scale = "log" }
        """
    )
    runs = load_spec(write(tmp_path, text)).runs()
    k = np.array([r.values["ContactEnvironment.k_e"] for r in runs])
    g = np.array([r.values["EscMracController.g[0]"] for r in runs])
    # one sample in each of the 16 equal strata of each dimension (the LHS property)
    assert sorted(np.floor((k - 1.0) / 2.0 * 16).astype(int)) == list(range(16))
    assert sorted(np.floor((np.log10(g) - 6) / 4 * 16).astype(int)) == list(range(16))
    again = load_spec(write(tmp_path, text, "same.toml")).runs()
    assert [r.values for r in again] == [r.values for r in runs]
    other = load_spec(write(tmp_path, text.replace("seed = 3", "seed = 4"), "other.toml")).runs()
    assert [r.values for r in other] != [r.values for r in runs]


def test_random_samples_in_range_crossed_with_grid_and_cases(tmp_path):
    spec = load_spec(
        write(
            tmp_path,
            HEAD
            + """
        [parameters]
        "EscMracController.c[0]" = 0.25
        [grid]
        "EscMracController.mimo" = [true, false]
        [sample]
        method = "random"
        count = 3
        seed = 1
        [sample.ranges]
        "ContactEnvironment.d_e" = { low = 0.2, high = 0.4 }
        [[case]]
        stop_time = 1.0
        [[case]]
        stop_time = 2.0
        """,
        )
    )
    runs = spec.runs()
    assert len(runs) == 2 * 2 * 3
    assert all(0.2 <= r.values["ContactEnvironment.d_e"] <= 0.4 for r in runs)
    assert {r.stop_time for r in runs} == {1.0, 2.0}
    assert all(r.values["EscMracController.c[0]"] == 0.25 for r in runs)
    # docs/sweep.md: the parameter columns as written (fixed, case, grid, sample), then the settings
    assert spec.parameter_columns() == [
        "EscMracController.c[0]",
        "stop_time",
        "EscMracController.mimo",
        "ContactEnvironment.d_e",
        "step_size",
    ]
    assert spec.count() == len(runs)
    # docs/sweep.md: numbered in the nesting order cases × grid points × samples (samples fastest)
    assert [r.index for r in runs] == list(range(12))
    assert [r.stop_time for r in runs] == [1.0] * 6 + [2.0] * 6
    assert [r.values["EscMracController.mimo"] for r in runs] == ([True] * 3 + [False] * 3) * 2
    d = [r.values["ContactEnvironment.d_e"] for r in runs]
    assert d[0:3] == d[3:6] == d[6:9] == d[9:12] and len(set(d[0:3])) == 3


def test_a_namespace_takes_fmu_names_outside_the_port_contract():
    # docs/sweep.md: cosim sets any parameter of the archive's FMUs; a Modelica FMU's dotted name
    # (`body.m`) is no contract name, yet the namespace is built and only indexed names form arrays
    ns = spec.Namespace(
        {"Arm.body.m": "Real", "Arm.g[1]": "Real", "Arm.g[2]": "Real", "Arm.k": "Integer"}, "a.ssp"
    )
    assert [(v.name, v.type) for v in ns.resolve("Arm.g")] == [("Arm.g[1]", "Real"), ("Arm.g[2]", "Real")]
    assert [(v.name, v.type) for v in ns.resolve("Arm.k")] == [("Arm.k", "Integer")]
    with pytest.raises(KeyError, match="a.ssp cannot set 'Arm.body'"):
        ns.resolve("Arm.body")


def test_a_sample_range_may_be_a_setting_and_a_log_range_may_start_below_one(tmp_path):
    # docs/sweep.md: settings are varied like parameters; scale = "log" is uniform in the logarithm
    # (low > 0 is all it needs). escmrac-1 "random": default_rng(seed), one dimension after the other
    body = SAMPLE + "stop_time = { low = 1.0, high = 2.0 }\n"
    body += '"ContactEnvironment.k_e" = { low = 0.5, high = 2.0, scale = "log" }\n'
    runs = load_spec(write(tmp_path, HEAD + body)).runs()
    rng = np.random.default_rng(0)
    u_stop, u_k = rng.random(2), rng.random(2)
    assert [r.stop_time for r in runs] == pytest.approx(1.0 + u_stop, rel=1e-12)
    assert [r.values["ContactEnvironment.k_e"] for r in runs] == pytest.approx(0.5 * 4.0**u_k, rel=1e-12)


def test_the_windows_of_a_spec_and_their_defaults(tmp_path):
    # docs/sweep.md: { start, stop } (start 0 and stop the run's end unless given), { last } or
    # { last_fraction } in (0, 1]: the whole run is last_fraction = 1
    body = (
        "[metrics.windows]\nhead = { stop = 0.5 }\ntail = { start = 0.5 }\nwhole = { last_fraction = 1.0 }\n"
    )
    s = load_spec(write(tmp_path, HEAD + body))
    assert s.metrics.windows == (
        Window("head", start=0.0, stop=0.5),
        Window("tail", start=0.5, stop=math.inf),
        Window("whole", last_fraction=1.0),
    )


@pytest.mark.parametrize(
    "body, fragment",
    [
        ('[grid]\n"ContactEnvironment.k_x" = [1.0]', "cannot set 'ContactEnvironment.k_x'"),
        ('[grid]\n"Robot.k_e" = [1.0]', "no component 'Robot'"),
        ('[grid]\n"Plant.x_start[1]" = [0.0]', "cannot set 'Plant.x_start[1]'"),
        ('[grid]\n"EscMracController.mimo" = [1.0]', "is Boolean"),
        ('[grid]\n"ContactEnvironment.k_e" = ["stiff"]', "must be a number"),
        ('[grid]\n"ContactEnvironment.k_e" = []', "empty list"),
        ('[grid]\n"ContactEnvironment.k_e" = [1.0, 1.0]', "repeated value"),
        ('[grid]\n"ContactEnvironment.k_e" = { start = 1, stop = 2 }', "'num': required key missing"),
        (
            '[grid]\n"EscMracController.q" = [[1.0, 2.0]]',
            "needs 4 values (EscMracController.q[1] ... EscMracController.q[4]), got 2",
        ),
        ('[grid]\n"ContactEnvironment.k_e" = [[1.0, 2.0]]', "a scalar parameter takes one value, got a list"),
        ("[grid]\nstep_size = [1e-3, 0.0]", "'step_size': must be a finite number > 0, got 0.0"),
        (
            '[grid]\n"ContactEnvironment.k_e" = { start = 1, stop = 2, num = 2.5 }',
            "'ContactEnvironment.k_e.num': must be",
        ),
        *[
            (
                f'[grid]\n"ContactEnvironment.k_e" = {{ start = {a}, stop = {b}, num = 2, scale = "log" }}',
                "needs start > 0",
            )
            for a, b in ((0.0, 1.0), (1.0, 0.0), (-1.0, 1.0))
        ],
        (
            '[grid]\n"ContactEnvironment.k_e" = { start = 1, stop = 2, num = 2, scale = "cubic" }',
            "'ContactEnvironment.k_e.scale': must be",
        ),
        *[
            (f'{SAMPLE}"ContactEnvironment.k_e" = {{ {rg} }}', fragment)
            for rg, fragment in (
                ("choices = []", "choices must be a non-empty list"),
                ("low = 1.0, high = 1.0", "needs finite low < high"),
                ("low = 1.0, high = inf", "needs finite low < high"),
                ('low = 1.0, high = 2.0, scale = "cubic"', "'ContactEnvironment.k_e.scale': must be"),
                ('low = 0.0, high = 2.0, scale = "log"', 'scale = "log" needs low > 0'),
            )
        ],
        (
            SAMPLE + '"Robot.k_e" = { low = 1.0, high = 2.0 }',
            "[sample.ranges] 'Robot.k_e': no component 'Robot'",
        ),
        (SAMPLE + "algorithm = { low = 0.0, high = 1.0 }", "'algorithm': not a number: use choices"),
        ("[metrics]\nwindows = {}", "'windows': must be a table of named windows"),
        (
            "[metrics]\nwindows = { tail = { last_fraction = 1.5 } }",
            "'tail.last_fraction': must be in (0, 1]",
        ),
        (
            "[metrics]\nwindows = { tail = { last_fraction = 0.0 } }",
            "'tail.last_fraction': must be a finite number > 0",
        ),
        ("[metrics]\nwindows = { mid = { start = 1.0, stop = 1.0 } }", "'mid': needs start < stop"),
        ("[metrics]\nsettling_tolerance = 0.0", "'settling_tolerance': must be a finite number > 0"),
        (
            '[parameters]\n"Plant.K_P[1,2]" = 1.0\n"Plant.K_P[1, 2]" = 2.0',
            "'Plant.K_P[1, 2]': same parameter as 'Plant.K_P[1,2]'",
        ),
        (
            SAMPLE.replace("[sample.ranges]\n", "ranges = {}\n"),
            "'ranges': must be a non-empty table [sample.ranges]",
        ),
        ("[[case]]\n", "[case 1]: empty case"),
        (
            '[[case]]\n"ContactEnvironment.k_x" = 1.0',
            "[case 1] 'ContactEnvironment.k_x': the monolithic engine",
        ),
        (
            '[parameters]\n"ContactEnvironment.k_e" = 1.0\n[[case]]\n"ContactEnvironment.k_e" = 2.0',
            "[case 1] 'ContactEnvironment.k_e': ContactEnvironment.k_e is also set in [parameters]",
        ),
        ('[[case]]\nalgorithm = "jacobi"', "[case 1] 'algorithm': only the cosim engine"),
        ("[metrics]\ndiverged_threshold = -1.0", "'diverged_threshold': must be a finite number > 0"),
        (
            '[grid]\n"ContactEnvironment.k_e" = { start = 1, stop = 2, num = 73 }\n'
            '"ContactEnvironment.d_e" = { start = 1, stop = 2, num = 137 }',
            "the sweep has 10001 runs, more than --max-runs 10000",  # docs/sweep.md: the default 10 000
        ),
        (
            '[parameters]\n"ContactEnvironment.k_e" = 1.0\n[grid]\n"ContactEnvironment.k_e" = [2.0]',
            "also set in [parameters]",
        ),
        ('[parameters]\n"EscMracController.g" = 1e8\n"EscMracController.g[3]" = 1e7', "also set in"),
        ('[sample]\nmethod = "sobol"\ncount = 2\nseed = 0\nranges = {}', "'method': must be"),
        (
            '[sample]\nmethod = "random"\ncount = 2\nseed = 0\n[sample.ranges]\n"EscMracController.mimo" = '
            "{ low = 0, high = 1 }",
            "only Real parameters",
        ),
        ("[metrics]\nwindows = { late = { last = -1.0 } }", "must be a finite number > 0"),
        ('[metrics]\ncompute = ["rms", "joy"]', "'compute': must be a list drawn from"),
        ('[grid]\nalgorithm = ["jacobi"]', "only the cosim engine"),
        ('[grid]\nfault_injection = ["segfault"]', "must be one of none, raise, exit"),
        ("[extra]\nx = 1", "'extra': unknown key"),
        (
            '[[case]]\n"ContactEnvironment.k_e" = 1.0\n[[case]]\n"ContactEnvironment.k_e" = 1.0',
            "runs 0 and 1 have identical parameters",
        ),
    ],
)
def test_bad_specs_name_file_key_and_problem(tmp_path, body, fragment):
    path = write(tmp_path, HEAD + body)
    with pytest.raises(ValueError) as info:
        load_spec(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert fragment in msg, msg
    assert "\n" not in msg


def test_head_errors(tmp_path):
    cases = [
        ("[sweep]\nstop_time = 1.0\n", "the cosim engine (the default) needs the base SSP archive"),
        ('[sweep]\nengine = "fast"\nstop_time = 1.0\n', "must be one of monolithic, cosim"),
        ('[sweep]\nengine = "cosim"\nstop_time = 1.0\n', "needs the base SSP archive"),
        ('[sweep]\nengine = "monolithic"\nstop_time = 0\n', "must be a finite number > 0"),
        ('[sweep]\nengine = "monolithic"\nstop_time = true\n', "'stop_time': must be a number, got True"),
        (
            '[sweep]\nengine = "monolithic"\nstop_time = 1.0\nstep_size = -1e-3\n',
            "'step_size': must be a finite",
        ),
        (
            '[sweep]\nengine = "monolithic"\nstop_time = 1.0\nparameter_set = "siso"\n',
            "a parameter set needs an SSP",
        ),
        (
            '[sweep]\nengine = "monolithic"\nstop_time = 1.0\nparameter_set = 3\n',
            "'parameter_set': must be a string",
        ),
        (
            'parameters = 1\n[sweep]\nengine = "monolithic"\nstop_time = 1.0\n',
            "'parameters': must be a table [parameters]",
        ),
        (
            'case = 1\n[sweep]\nengine = "monolithic"\nstop_time = 1.0\n',
            "'case': must be an array of tables [[case]]",
        ),
        ('[sweep]\nengine = "monolithic"\nstop_time = 1.0\nssp = "nowhere.ssp"\n', "not found"),
        ("[sweep\n", "not valid TOML"),
    ]
    for i, (text, fragment) in enumerate(cases):
        path = write(tmp_path, text, f"h{i}.toml")
        with pytest.raises(ValueError, match=None) as info:
            load_spec(path)
        assert str(info.value).startswith(str(path)) and fragment in str(info.value), str(info.value)


def test_monolithic_table_covers_the_fmu_contract_names():
    ns = monolithic_namespace()
    names = set(ns.variables)
    for j in range(10):
        for p in ("omega", "c", "g", "d", "phi", "a_hat_start"):
            assert f"EscMracController.{p}[{j}]" in names
    assert {f"EscMracController.beta[{i}]" for i in range(8)} <= names
    assert {f"EscMracController.q[{k}]" for k in range(1, 5)} <= names
    assert {f"Plant.{m}[{i},{j}]" for m in ("M_d", "K_D", "K_P") for i in (1, 2) for j in (1, 2)} <= names
    assert {"ContactEnvironment.k_e", "ContactEnvironment.d_e", "EscMracController.mimo"} <= names
    assert set(MONOLITHIC_TABLE) == set(ns.arrays) | {n for n in names if "[" not in n}


def test_build_scenario_puts_each_value_where_the_fmu_would():
    sc = build_scenario(
        {
            "ContactEnvironment.k_e": 2.5,
            "ContactEnvironment.d_e": 0.7,
            "Plant.K_P[1,2]": 0.3,
            "Plant.M_d[2,2]": 1.5,
            "EscMracController.mimo": False,
            "EscMracController.g[4]": 3e7,
            "EscMracController.q[1]": 2.0,
            "EscMracController.beta[5]": 11.0,
            "ReferenceModel.A_star[2,1]": -14.0,
        },
        stop_time=1.0,
        step_size=2e-3,
    )
    assert (sc.k_e, sc.d_e, sc.stop_time, sc.step_size) == (2.5, 0.7, 1.0, 2e-3)
    assert sc.k_p[0, 1] == 0.3 and sc.k_p[1, 0] == presets.K_P[1, 0]
    assert sc.m_d[1, 1] == 1.5 and sc.a_star[1, 0] == -14.0
    c = sc.controller
    assert c.mimo is False and c.g[4] == 3e7 and c.g[3] == presets.G_DEFAULT[3]
    assert c.q[0] == 2.0 and c.q[1] == presets.Q_DEFAULT[1] and c.beta[5] == 11.0
    assert c.phi is None  # auto_phi (the FMU's default): designed from β, q, ω at start
    sc = build_scenario({"EscMracController.auto_phi": False, "EscMracController.phi[2]": 0.1}, 1.0, 1e-3)
    expected = demodulation_phases(presets.BETA_DEFAULT, presets.Q_DEFAULT, presets.OMEGA_SIMULATION)
    assert sc.controller.phi[2] == 0.1
    assert np.allclose(np.delete(sc.controller.phi, 2), np.delete(expected, 2))
    with pytest.raises(ValueError, match="cannot set 'Plant.x_start"):
        build_scenario({"Plant.x_start[1]": 0.0}, 1.0, 1e-3)
    # docs/sweep.md: phi[j] is used only with auto_phi = false; auto_phi = true given explicitly (with a
    # phi and another ω) still designs φ at start (None) from the run's β, q, ω
    given = {
        "EscMracController.auto_phi": True,
        "EscMracController.phi[2]": 0.1,
        "EscMracController.omega[0]": 90.0,
    }
    assert build_scenario(given, 1.0, 1e-3).controller.phi is None


OURS = {
    c: c for c in ("ReferenceSignal", "ReferenceModel", "EscMracController", "Plant", "ContactEnvironment")
}


@pytest.mark.parametrize(
    "components, fragment",
    [
        ({**OURS, "Plant": "PlantModelica"}, "has Plant (PlantModelica):"),
        ({**OURS, "Plant": "UnilateralContactEnvironment"}, "has Plant (UnilateralContactEnvironment):"),
        ({**OURS, "Logger": "Logger"}, "has Logger (Logger):"),
        (
            {k: v for k, v in OURS.items() if k != "ReferenceSignal"},
            "has no others and lacks ReferenceSignal:",
        ),
    ],
)
def test_the_monolithic_engine_refuses_an_ssp_of_other_components(monkeypatch, components, fragment):
    # docs/sweep.md: with ssp the archive must hold exactly our five components (the contact either
    # environment FMU); the archive's reading is replaced, the check on its components is spec.py's
    system = {"components": components, "parameters": {}, "values": {}}
    monkeypatch.setattr(spec, "_open_system", lambda path, parameter_set, check=False: system)
    with pytest.raises(ValueError) as info:
        spec.ssp_namespace(Path("x.ssp"), "monolithic", None)
    assert "the monolithic engine runs only our five components" in str(info.value)
    assert str(info.value).endswith(f'x.ssp {fragment} use engine = "cosim"'), str(info.value)


@pytest.mark.parametrize(
    "model, contact", [("ContactEnvironment", "linear"), ("UnilateralContactEnvironment", "unilateral")]
)
def test_the_monolithic_engine_takes_our_components_and_the_archives_values(monkeypatch, model, contact):
    values = {"ContactEnvironment.k_e": 3.0, "EscMracController.q[2]": 0.1}
    system = {"components": {**OURS, "ContactEnvironment": model}, "parameters": {}, "values": values}
    monkeypatch.setattr(spec, "_open_system", lambda path, parameter_set, check=False: system)
    ns, base, got = spec.ssp_namespace(Path("x.ssp"), "monolithic", None)
    assert (base, got) == (values, contact)
    assert ("ContactEnvironment.depth_scale" in ns.variables) == (contact == "unilateral")
    # a depth_scale bound in the archive: the unilateral model's, no equivalent for the linear one
    values["ContactEnvironment.depth_scale"] = 3e-3
    if contact == "unilateral":
        assert spec.ssp_namespace(Path("x.ssp"), "monolithic", None)[1] == values
    else:
        with pytest.raises(ValueError, match="'ContactEnvironment.depth_scale' of x.ssp has no monolithic"):
            spec.ssp_namespace(Path("x.ssp"), "monolithic", None)


def test_run_id_depends_on_every_input_only(tmp_path):
    a = load_spec(write(tmp_path, HEAD + '[parameters]\n"ContactEnvironment.k_e" = 2\n', "a.toml")).runs()[0]
    b = load_spec(write(tmp_path, HEAD + '[parameters]\n"ContactEnvironment.k_e" = 2.0\n', "b.toml")).runs()[
        0
    ]
    c = load_spec(
        write(tmp_path, HEAD + '[parameters]\n"ContactEnvironment.k_e" = 2.0000001\n', "c.toml")
    ).runs()[0]
    d = load_spec(
        write(
            tmp_path, HEAD.replace("1.5", "1.6") + '[parameters]\n"ContactEnvironment.k_e" = 2.0\n', "d.toml"
        )
    ).runs()[0]
    assert a.run_id == b.run_id  # 2 and 2.0 are the same Real
    assert len({a.run_id, c.run_id, d.run_id}) == 3
    # g as an array name and as ten elements: the same run
    e = load_spec(write(tmp_path, HEAD + '[parameters]\n"EscMracController.g" = 1e8\n', "e.toml")).runs()[0]
    f_text = HEAD + "[parameters]\n" + "".join(f'"EscMracController.g[{j}]" = 1e8\n' for j in range(10))
    f = load_spec(write(tmp_path, f_text, "f.toml")).runs()[0]
    assert e.run_id == f.run_id
    assert all(re.fullmatch(r"[0-9a-f]{16}", r.run_id) for r in (a, c, d, e))  # "the first 16 hex digits"
    # cosim: the algorithm determines the row (the archive's reading replaced: any name is Real)
    (tmp_path / "x.ssp").write_bytes(b"an archive")
    ns = spec.Namespace({"C.k": "Real"}, "x.ssp")
    text = '[sweep]\nssp = "x.ssp"\nstop_time = 1.0\n[grid]\nalgorithm = ["gauss-seidel", "jacobi"]\n'
    cosim = load_spec(
        write(tmp_path, text, "g.toml"), lambda path, engine, parameter_set: (ns, {}, "linear")
    ).runs()
    assert len({r.run_id for r in cosim}) == 2
    # and the archive (its sha256): the same spec on other bytes is another run
    (tmp_path / "y.ssp").write_bytes(b"another archive")
    other = load_spec(
        write(tmp_path, text.replace("x.ssp", "y.ssp"), "g2.toml"), lambda *args: (ns, {}, "linear")
    )
    assert other.ssp_bytes == b"another archive"
    assert {r.run_id for r in other.runs()}.isdisjoint(r.run_id for r in cosim)


def test_an_archive_that_changes_while_the_spec_is_read_is_refused(tmp_path):
    # the workers get the bytes read first; the archive the check read must be those bytes
    (tmp_path / "x.ssp").write_bytes(b"an archive")
    ns = spec.Namespace({"C.k": "Real"}, "x.ssp")

    def reading_while_it_changes(path, engine, parameter_set):
        path.write_bytes(b"another archive")
        return ns, {}, "linear"

    text = '[sweep]\nssp = "x.ssp"\nstop_time = 1.0\n[grid]\n"C.k" = [1.0, 2.0]\n'
    with pytest.raises(ValueError, match="changed while the spec was read"):
        load_spec(write(tmp_path, text), reading_while_it_changes)


def test_an_array_of_one_element_named_without_its_index_takes_a_list_of_one_value(tmp_path):
    # docs/sweep.md: an array name without index, a list gives the elements in order (an FMU's x[1]
    # alone; the archive's reading replaced)
    (tmp_path / "x.ssp").write_bytes(b"an archive")
    ns = spec.Namespace({"C.x[1]": "Real"}, "x.ssp")
    text = '[sweep]\nssp = "x.ssp"\nstop_time = 1.0\n[parameters]\n"C.x" = [3.0]\n'
    (run,) = load_spec(write(tmp_path, text), lambda path, engine, parameter_set: (ns, {}, "linear")).runs()
    assert run.values == {"C.x[1]": 3.0}


def test_an_integer_parameter_takes_whole_numbers_only(tmp_path):
    # docs/sweep.md: seeds of a stochastic component are an axis, "an Integer parameter of its FMU"
    # (the archive's reading replaced); 2.0 is the whole number 2, 1.5 is refused
    (tmp_path / "x.ssp").write_bytes(b"an archive")
    ns = spec.Namespace({"C.seed": "Integer"}, "x.ssp")
    text = '[sweep]\nssp = "x.ssp"\nstop_time = 1.0\n[grid]\n"C.seed" = [1, 2.0, 3]\n'
    runs = load_spec(write(tmp_path, text), lambda path, engine, parameter_set: (ns, {}, "linear")).runs()
    assert [r.values["C.seed"] for r in runs] == [1, 2, 3]
    with pytest.raises(ValueError, match=r"\[grid\] 'C.seed': is Integer, got 1.5"):
        load_spec(
            write(tmp_path, text.replace("3]", "1.5]")),
            lambda path, engine, parameter_set: (ns, {}, "linear"),
        )


def test_metrics_match_independent_formulas():
    rng = np.random.default_rng(0)
    n = 2001
    t = np.arange(n) * 1e-3
    ref = rng.normal(size=(n, 4)) * 1e-3
    state = ref.copy()
    e = np.exp(-t / 0.3)[:, None] * np.array([2e-3, -1e-3])
    state[:, [0, 2]] += e
    u = rng.normal(size=(n - 1, 2))
    cost = rng.random(n - 1)
    ms = MetricSettings(
        windows=(Window("all"), Window("late", last=0.5), Window("mid", start=0.5, stop=1.0)),
        settling_tolerance=1e-4,
        diverged_threshold=1e-2,
    )
    out = ms.evaluate(t, state, ref, u, cost)
    errs = base_metrics.position_errors(state, ref)
    assert out["rms_e_late"] == pytest.approx(base_metrics.rms_error(t, errs, start=1.5), rel=1e-12)
    assert out["rms_e1_mid"] == pytest.approx(np.sqrt(np.mean(e[(t >= 0.5) & (t <= 1.0), 0] ** 2)), rel=1e-12)
    assert out["peak_e_all"] == pytest.approx(base_metrics.peak_error(t, errs), rel=1e-12)
    assert out["peak_e2_all"] == pytest.approx(1e-3, rel=1e-12)
    # |e| = sqrt(5) 1e-3 exp(-t/0.3) ≤ 1e-4 from t = 0.3 ln(sqrt(5) 10) on
    t_settle = 0.3 * math.log(math.sqrt(5) * 10)
    assert out["settling_time"] == pytest.approx(math.ceil(t_settle / 1e-3) * 1e-3, abs=1.1e-3)
    assert out["final_J"] == cost[-1]
    assert out["u_rms_1"] == pytest.approx(np.sqrt(np.mean(u[:, 0] ** 2)))
    assert out["u_rms_2"] == pytest.approx(np.sqrt(np.mean(u[:, 1] ** 2)), rel=1e-12)
    assert out["u_peak"] == np.max(np.abs(u))
    assert out["diverged"] is False and "_why" not in out
    state[1500, 2] = np.nan
    bad = ms.evaluate(t, state, ref, u, cost)
    assert bad["diverged"] is True and "non-finite state at t = 1.5 s" in bad["_why"]
    state[1500, 2] = 0.05
    bad = ms.evaluate(t, state, ref, u, cost)
    assert bad["diverged"] is True and "exceeds diverged_threshold" in bad["_why"]
    # "peak |e| > diverged_threshold": |e| at the threshold (a power of two, exact) is no divergence,
    # and the message names the first sample beyond it
    ref = np.zeros((n, 4))
    state = ref.copy()
    state[1000, 0] = 2.0**-7
    ms = MetricSettings(windows=(Window("all"),), diverged_threshold=2.0**-7)
    assert ms.evaluate(t, state, ref, u, cost)["diverged"] is False
    state[1500, 0] = 2.0**-6
    bad = ms.evaluate(t, state, ref, u, cost)
    assert bad["diverged"] is True and bad["_why"].endswith("at t = 1.5 s"), bad["_why"]


def test_metric_windows_take_the_same_samples_on_times_that_do_not_increase():
    # evaluate slices a window of sorted times and masks any other: both are the samples
    # start - 1e-12 <= t_k <= stop + 1e-12 (times out of order: a trace pasted from two runs)
    rng = np.random.default_rng(1)
    n = 2001
    ref = np.zeros((n, 4))
    state = rng.normal(size=(n, 4)) * 1e-3
    u, cost = np.zeros((n - 1, 2)), np.zeros(n - 1)
    ms = MetricSettings(windows=(Window("mid", start=0.5, stop=1.0), Window("late", last=0.25)))
    back = np.arange(n) * 1e-3
    back[[400, 700]] = back[[700, 400]]  # one sample inside the window, one before it, swapped
    for t in (np.arange(n) * 1e-3, back):
        out = ms.evaluate(t, state, ref, u, cost)
        for name, start, stop in (("mid", 0.5, 1.0), ("late", t[-1] - 0.25, t[-1])):
            sel = (t >= start - 1e-12) & (t <= stop + 1e-12)
            assert out[f"rms_e1_{name}"] == pytest.approx(np.sqrt(np.mean(state[sel, 0] ** 2)), rel=1e-12)
            assert out[f"peak_e2_{name}"] == np.max(np.abs(state[sel, 2]))
            assert out[f"peak_e_{name}"] == pytest.approx(
                np.max(np.hypot(state[sel, 0], state[sel, 2])), rel=1e-12
            )


def test_the_example_spec_is_valid(tmp_path, built_native_ssp):
    from sweep_helpers import example_spec

    spec = load_spec(example_spec(tmp_path, built_native_ssp[2]))
    runs = spec.runs()
    assert len(runs) == 36 and spec.engine == "cosim" and spec.ssp.name == "engraving_native.ssp"
    assert {
        "ContactEnvironment.k_e",
        "ContactEnvironment.d_e",
        "EscMracController.mimo",
        "EscMracController.g",
    } <= set(spec.parameter_columns())


def test_the_algorithms_are_the_masters():
    """One definition (issue 24): a spec accepts exactly the master's algorithms, and names them."""
    assert spec.ALGORITHMS is algorithm.ALGORITHMS


def test_the_documented_defaults_of_a_spec(tmp_path):
    """docs/sweep.md: `name` defaults to the file's stem, `step_size` to 1 ms; `compute` to all
    metrics; the windows to `all` (the whole run) and `late` (the last 25 %)."""
    s = load_spec(write(tmp_path, HEAD, "my-sweep.toml"))
    assert s.name == "my-sweep"
    (run,) = s.runs()
    assert run.step_size == 1e-3 and run.stop_time == 1.5
    assert run.contact == "linear"  # monolithic without an archive: the paper's system, its linear contact
    cols = s.metrics.columns()
    for w in ("all", "late"):
        for stat in ("rms", "peak"):
            assert {f"{stat}_e1_{w}", f"{stat}_e2_{w}", f"{stat}_e_{w}"} <= set(cols), cols
    assert {"settling_time", "final_J", "u_rms_1", "u_rms_2", "u_peak", "diverged"} <= set(cols)
    # no [metrics] and an empty one are the same settings: the example's 1e-4 m and 1e-2 m
    documented = "[metrics]\nsettling_tolerance = 1e-4\ndiverged_threshold = 1e-2\n"
    assert s.metrics == load_spec(write(tmp_path, HEAD + documented, "documented.toml")).metrics
    assert s.metrics == load_spec(write(tmp_path, HEAD + "[metrics]\n", "empty.toml")).metrics
    # the late window is the last quarter: e1 = 1 mm there and 0 before, so its RMS is 1 mm exactly,
    # and the whole run's is 1 mm * sqrt(share of samples in the last quarter)
    n = 2001
    t = np.arange(n) * 1e-3  # 0 .. 2 s: the last 25 % is t >= 1.5 s
    ref = np.zeros((n, 4))
    state = ref.copy()
    state[t >= 1.5 - 1e-12, 0] = 1e-3
    out = s.metrics.evaluate(t, state, ref, np.zeros((n - 1, 2)), np.zeros(n - 1))
    assert out["rms_e1_late"] == pytest.approx(1e-3, rel=1e-12)
    assert out["peak_e1_late"] == 1e-3 and out["rms_e2_late"] == 0.0
    assert out["rms_e1_all"] == pytest.approx(1e-3 * math.sqrt(501 / 2001), rel=1e-12)


def test_settling_time_is_nan_when_never_settled_and_last_fraction_is_the_tail():
    """docs/sweep.md: `settling_time` is NaN if |e| never stays within the tolerance to the end;
    a window `{ last_fraction = f }` is the last f of the run."""
    n = 1001
    t = np.arange(n) * 1e-3  # 0 .. 1 s
    ref = np.zeros((n, 4))
    state = ref.copy()
    state[:, 0] = 1e-3  # |e| = 1 mm throughout: above the 1e-4 m tolerance to the end
    state[t >= 0.9 - 1e-12, 2] = 2e-5  # e2 only in the last 10 %
    ms = MetricSettings(windows=(Window("tail", last_fraction=0.1),), settling_tolerance=1e-4)
    out = ms.evaluate(t, state, ref, np.zeros((n - 1, 2)), np.zeros(n - 1))
    assert math.isnan(out["settling_time"])
    assert out["rms_e2_tail"] == pytest.approx(2e-5, rel=1e-12) and out["peak_e2_tail"] == 2e-5
    state[t >= 0.5 - 1e-12, 0] = 0.0  # within the tolerance from t = 0.5 s on
    out = ms.evaluate(t, state, ref, np.zeros((n - 1, 2)), np.zeros(n - 1))
    assert out["settling_time"] == pytest.approx(0.5, abs=1e-12)


def test_a_window_holds_the_samples_at_its_edges_and_settled_is_within_or_at_the_tolerance():
    """docs/sweep.md: a window [start, stop] holds the samples t_k with start ≤ t_k ≤ stop (its
    edges too) and no other; settling_time is the first t_k after which |e| ≤ settling_tolerance."""
    t = np.arange(11) / 8  # 0, 0.125, ..., 1.25 s: exact binary fractions, so t_k = 0.25 and 0.5 exactly
    ref = np.zeros((11, 4))
    state = ref.copy()
    state[4, 0] = 3e-3  # e1 peaks inside the window at its stop, t = 0.5
    state[8, 0] = 5e-3  # and higher outside it, t = 1.0
    state[2, 2] = 2e-3  # e2 only at the window's start, t = 0.25
    ms = MetricSettings(windows=(Window("mid", start=0.25, stop=0.5),))
    out = ms.evaluate(t, state, ref, np.zeros((10, 2)), np.zeros(10))
    assert (out["peak_e1_mid"], out["peak_e2_mid"]) == (3e-3, 2e-3)
    assert out["rms_e1_mid"] == pytest.approx(3e-3 / math.sqrt(3), rel=1e-12)  # t = 0.25, 0.375, 0.5
    # |e| equal to the tolerance (a power of two: its norm is exact) from t = 0.75 on is settled
    tolerance = 2.0**-10
    state = ref.copy()
    state[:, 0] = np.where(t >= 0.75, tolerance, 1e-2)
    out = MetricSettings(windows=(Window("all"),), settling_tolerance=tolerance).evaluate(
        t, state, ref, np.zeros((10, 2)), np.zeros(10)
    )
    assert out["settling_time"] == 0.75
    out = MetricSettings(windows=(Window("all"),)).evaluate(t, ref, ref, np.zeros((10, 2)), np.zeros(10))
    assert out["settling_time"] == 0.0  # within the tolerance throughout: settled from the first sample


def test_the_run_count_of_a_spec_without_cases_or_samples(tmp_path):
    """docs/sweep.md: the runs are cases × grid points × samples (a missing factor counts as one)."""
    plain = load_spec(
        write(tmp_path, HEAD + '[grid]\n"EscMracController.mimo" = [true, false]\n', "plain.toml")
    )
    assert plain.count() == 2 == len(plain.runs())  # no cases, no samples: one each


def test_a_repeated_run_is_refused_naming_both_runs_and_the_first_four_parameters(tmp_path):
    """docs/sweep.md: a spec that would repeat a run is refused (the message shows the run's
    parameters, the first four, then "...")."""
    case = '[[case]]\n"ContactEnvironment.k_e" = 1.0\n"ContactEnvironment.d_e" = 0.5\n'
    with pytest.raises(
        ValueError,
        match=r"runs 1 and 2 have identical parameters \(ContactEnvironment.k_e=1.0, "
        r"ContactEnvironment.d_e=0.5, stop_time=1.5, step_size=0.001\); a sweep must not repeat",
    ):
        load_spec(
            write(tmp_path, HEAD + '[[case]]\n"ContactEnvironment.k_e" = 2.0\n' + case + case, "four.toml")
        )
    five = case + '"EscMracController.mimo" = false\n'
    with pytest.raises(
        ValueError,
        match=r"runs 0 and 1 have identical parameters \(ContactEnvironment.k_e=1.0, "
        r"ContactEnvironment.d_e=0.5, EscMracController.mimo=False, stop_time=1.5, \.\.\.\)",
    ):
        load_spec(write(tmp_path, HEAD + five + five, "five.toml"))


def test_max_runs_refuses_a_sweep_of_more_runs_only(tmp_path):
    """docs/sweep.md: --max-runs N refuses a sweep of more than N runs (N runs are run)."""
    path = write(tmp_path, HEAD + '[grid]\n"ContactEnvironment.k_e" = [1.0, 2.0, 3.0]\n')
    assert len(load_spec(path, max_runs=3).runs()) == 3
    with pytest.raises(ValueError, match="the sweep has 3 runs, more than --max-runs 2; pass --max-runs 3"):
        load_spec(path, max_runs=2)
