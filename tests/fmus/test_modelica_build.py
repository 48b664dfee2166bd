"""The Modelica -> FMU path (escmrac.fmus.toolchain.modelica_build): compiled equations, FMUs, step semantics.

References are independent of the generated code: eq. (1) evaluated with numpy, the Python
Plant/ContactEnvironment FMUs (exact zero-order hold), and the RK4 error order.
"""

from __future__ import annotations

import math
import re
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymoca")
pytest.importorskip("casadi")

from escmrac.fmus.toolchain import modelica_build as mb

PLANT_MO = mb.MODELICA_DIR / "Plant.mo"
ENV_MO = mb.MODELICA_DIR / "ContactEnvironment.mo"


@pytest.fixture(scope="module")
def python_fmus(tmp_path_factory) -> dict[str, Path]:
    from escmrac.fmus.toolchain.build import build_fmus

    return build_fmus(tmp_path_factory.mktemp("python_fmus"), ["Plant", "ContactEnvironment"])


class Slave:
    """A minimal fmpy driver: instantiate, set by name, step, get by name."""

    def __init__(self, path: Path, name: str = "s"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, **values):
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, *names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def close(self):
        import gc
        import shutil

        self.fmu.terminate()
        # fmpy's freeInstance() = fmi2FreeInstance + dlclose. Collect the freed slave's reference
        # cycles in between, while the library is loaded: collected after the dlclose, objects
        # the pythonfmu library created crashed a later garbage collection (measured).
        self.fmu.fmi2FreeInstance(self.fmu.component)
        gc.collect()
        self.fmu.freeLibrary()
        shutil.rmtree(self.dir, ignore_errors=True)


def _eq1(m_d, k_d, k_p, x, u):
    """ẍ = M_d^-1 (u − f_e − K_D ẋ − K_P x), x = [x1, v1, x2, v2], u = [u1, u2, fe1, fe2]."""
    pos, vel = np.array([x[0], x[2]]), np.array([x[1], x[3]])
    return np.linalg.solve(m_d, np.array([u[0] - u[2], u[1] - u[3]]) - k_d @ vel - k_p @ pos)


def test_compiled_plant_is_eq1_for_any_matrices():
    ode = mb.compile_modelica(PLANT_MO, "Plant")
    names = [p.name for p in ode.parameters]
    assert names[:12] == [f"{s}[{i},{j}]" for s in ("M_d", "K_D", "K_P") for i in (1, 2) for j in (1, 2)]
    assert names[12:] == [f"x_start[{k}]" for k in range(1, 5)]
    rng = np.random.default_rng(3)
    for _ in range(20):
        m_d = np.eye(2) + 0.3 * rng.normal(size=(2, 2))  # full, non-symmetric inertia
        k_d, k_p = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
        p = [*m_d.ravel(), *k_d.ravel(), *k_p.ravel(), 0, 0, 0, 0]
        x, u = rng.normal(size=4), rng.normal(size=4)
        xdot = np.array(ode.f(x, u, p)).ravel()
        acc = _eq1(m_d, k_d, k_p, x, u)
        assert np.allclose(xdot, [x[1], acc[0], x[3], acc[1]], rtol=1e-12, atol=1e-12)
        y = np.array(ode.g(x, u, p)).ravel()
        assert np.allclose(y, [*x, *acc], rtol=1e-12, atol=1e-12)
    assert np.allclose(np.array(ode.x0([1, 0, 0, 1] + [0] * 8 + [1, 2, 3, 4])).ravel(), [1, 2, 3, 4])


def test_generated_python_matches_casadi_and_needs_only_math():
    ode = mb.compile_modelica(PLANT_MO, "Plant")
    source = mb.slave_script(ode, "PlantModelica")  # runs the build-time check itself
    imports = set(re.findall(r"^\s*(?:from|import) (\S+)", source, re.M))
    assert imports == {"math", "escmrac.fmus.slaves.modelica_ode"}
    namespace = {"_m": math, "_pow": math.pow}
    exec(compile(source.split("SPEC =")[0].split("import ModelicaOdeSlave")[1], "gen", "exec"), namespace)
    x, u, p = [0.1, -0.2, 0.3, 0.4], [1.0, -2.0, 0.5, 0.25], [s.start for s in ode.parameters]
    want = np.array(mb.rk4_function(ode)(x, u, p, 1e-3)).ravel()
    assert np.allclose(namespace["rk4"](x, u, p, 1e-3), want, rtol=1e-14, atol=1e-16)


def test_fmus_validate_and_follow_the_contract(modelica_fmus, python_fmus):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for model in ("Plant", "ContactEnvironment"):
        path = modelica_fmus[model + "Modelica"]
        assert validate_fmu(str(path)) == []
        new = {v.name: v for v in read_model_description(str(path)).modelVariables}
        old = {v.name: v for v in read_model_description(str(python_fmus[model])).modelVariables}
        assert set(new) == set(old) | {"solver_step"}
        for name, v in old.items():  # same causality, type, unit and default as the Python FMU
            assert (new[name].causality, new[name].type, new[name].unit) == (v.causality, v.type, v.unit), (
                name
            )
            if v.causality != "output":
                assert float(new[name].start) == pytest.approx(float(v.start), abs=1e-15), name


def test_output_dependencies_follow_the_step_semantics(modelica_fmus):
    from fmpy import read_model_description

    def structure(path):
        md = read_model_description(str(path))
        names = [v.name for v in md.modelVariables]
        return (
            {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs},
            {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.initialUnknowns},
            names,
        )

    outputs, initial, _ = structure(modelica_fmus["PlantModelica"])
    assert all(deps == [] for deps in outputs.values())  # end-of-step values: no feedthrough
    assert {"u1", "u2", "fe1", "fe2", "M_d[1,1]"} <= set(initial["a1"])
    assert initial["x1"] == ["x_start[1]"]
    outputs, initial, _ = structure(modelica_fmus["ContactEnvironmentModelica"])
    assert outputs == {"fe1": ["v1", "x1"], "fe2": ["v2", "x2"]}  # sampled, direct feedthrough


@pytest.mark.slow
def test_plant_fmu_reproduces_the_python_plant(modelica_fmus, python_fmus):
    """Random held inputs, h = 1 ms, 2000 steps, non-default parameters and initial state."""
    params = {
        "M_d[1,1]": 1.3,
        "M_d[1,2]": 0.2,
        "M_d[2,1]": 0.1,
        "M_d[2,2]": 0.8,
        "K_D[1,2]": 0.7,
        "K_P[2,1]": 1.1,
        "x_start[1]": 1e-3,
        "x_start[4]": -2e-3,
    }
    outs = ("x1", "v1", "x2", "v2", "a1", "a2")
    a, b = Slave(python_fmus["Plant"], "py"), Slave(modelica_fmus["PlantModelica"], "mo")
    rng = np.random.default_rng(7)
    try:
        for s in (a, b):
            s.set(**params)
            s.fmu.enterInitializationMode()
            s.set(u1=0.3, fe2=-0.1)
        assert np.allclose(a.get(*outs), b.get(*outs), rtol=1e-12, atol=1e-15)  # Initialization Mode
        for s in (a, b):
            s.fmu.exitInitializationMode()
        worst = 0.0
        for k in range(2000):
            u = dict(zip(("u1", "u2", "fe1", "fe2"), rng.normal(size=4)))
            for s in (a, b):
                s.set(**u)
                s.fmu.doStep(k * 1e-3, 1e-3)
            worst = max(worst, float(np.max(np.abs(a.get(*outs) - b.get(*outs)))))
        assert worst < 1e-12
    finally:
        a.close()
        b.close()


def _open_loop_error(python_plant, modelica_plant, h, solver_step, steps=50):
    a, b = Slave(python_plant, "py"), Slave(modelica_plant, "mo")
    try:
        b.set(solver_step=solver_step)
        for s in (a, b):
            s.fmu.enterInitializationMode()
            s.fmu.exitInitializationMode()
        err = 0.0
        for k in range(steps):
            for s in (a, b):
                s.set(u1=math.sin(k), u2=math.cos(2 * k), fe1=0.2)
                s.fmu.doStep(k * h, h)
            err = max(err, float(np.max(np.abs(a.get("x1", "x2") - b.get("x1", "x2")))))
        return err
    finally:
        a.close()
        b.close()


@pytest.mark.slow
def test_rk4_error_shrinks_with_the_fourth_power_of_the_internal_step(modelica_fmus, python_fmus):
    """At h = 1 ms the error is at round-off (see test_modelica_cosim); a 0.2 s step shows the order."""
    h = 0.2
    errors = [
        _open_loop_error(python_fmus["Plant"], modelica_fmus["PlantModelica"], h, h / n) for n in (1, 2, 4)
    ]
    print("open-loop max |x error| [m] at internal steps h, h/2, h/4:", errors)
    for coarse, fine in zip(errors, errors[1:]):
        assert 12.0 < coarse / fine < 20.0  # 2^4 = 16


def test_environment_is_a_sampled_feedthrough(modelica_fmus, python_fmus):
    a, b = (
        Slave(python_fmus["ContactEnvironment"], "py"),
        Slave(modelica_fmus["ContactEnvironmentModelica"], "mo"),
    )
    try:
        for s in (a, b):
            s.set(k_e=3.5, d_e=0.4)
            s.fmu.enterInitializationMode()
            s.set(x1=1e-3, v1=2e-3)
            assert np.allclose(s.get("fe1", "fe2"), [3.5e-3 + 0.8e-3, 0.0], rtol=1e-14)
            s.fmu.exitInitializationMode()
        for k in range(100):
            state = dict(x1=1e-3 * k, v1=-2e-4 * k, x2=3e-4 * k, v2=1e-5 * k)
            for s in (a, b):
                s.set(**state)
                s.fmu.doStep(k * 1e-3, 1e-3)
            want = [3.5 * state["x1"] + 0.4 * state["v1"], 3.5 * state["x2"] + 0.4 * state["v2"]]
            assert np.allclose(b.get("fe1", "fe2"), want, rtol=1e-14, atol=1e-18)
            assert np.array_equal(a.get("fe1", "fe2"), b.get("fe1", "fe2")) or np.allclose(
                a.get("fe1", "fe2"), b.get("fe1", "fe2"), rtol=1e-15, atol=1e-18
            )
    finally:
        a.close()
        b.close()


@pytest.mark.slow
def test_fmu_state_rolls_back_exactly(modelica_fmus):
    """Get/set and serialize/deserialize restore the state bit for bit, in this process.

    This test used to run in a child process because it crashed the pytest process in its final
    garbage collection. The cause was pythonfmu 0.7.0's ``findClass``, which drops a borrowed
    reference to the slave module's namespace at every ``fmi2Instantiate``: the generated
    Modelica slave modules hold about five references, so after the other tests' instances this
    one freed the namespace under the live module. ``escmrac.fmus.slaves.base`` gives the
    reference back (``_pin_reexecuted_namespace``, added after this test); test_fmus_memory.py
    reproduces the crash without it. Here: eight instances of one Modelica FMU in this process,
    state calls on each, and the namespace's reference count must not fall.
    """
    import gc

    module = None
    counts = []
    for _ in range(8):  # more instances than the namespace held references
        s = Slave(modelica_fmus["PlantModelica"])
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        s.set(u1=1.0)
        for k in range(10):
            s.fmu.doStep(k * 1e-3, 1e-3)
        state = s.fmu.getFMUstate()
        blob = s.fmu.serializeFMUstate(state)
        for k in range(10, 20):
            s.fmu.doStep(k * 1e-3, 1e-3)
        after = s.get("x1", "v1", "a1").tolist()
        s.fmu.setFMUstate(state)
        for k in range(10, 20):
            s.fmu.doStep(k * 1e-3, 1e-3)
        assert s.get("x1", "v1", "a1").tolist() == after
        restored = s.fmu.deSerializeFMUstate(blob)
        s.fmu.setFMUstate(restored)
        for k in range(10, 20):
            s.fmu.doStep(k * 1e-3, 1e-3)
        assert s.get("x1", "v1", "a1").tolist() == after
        s.fmu.freeFMUstate(restored)
        s.fmu.freeFMUstate(state)
        s.close()
        gc.collect()
        module = module or next(
            m for n, m in sys.modules.items() if n.startswith(mb.module_name("PlantModelica") + "_")
        )  # + the bundle's hash
        counts.append(sys.getrefcount(module.__dict__))
    assert after[0] != 0.0  # the plant moved: the comparison is not between two zeros
    assert counts[-1] >= counts[0], counts  # findClass's decrements are all given back


def test_fmus_are_self_contained(modelica_fmus):
    for identifier, path in modelica_fmus.items():
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            module = zf.read("resources/slavemodule.txt").decode().strip()
            assert module.startswith(mb.module_name(identifier) + "_")  # + the bundle's hash
            package = "escmrac" + module[len(mb.module_name(identifier)) :]
            for needed in (
                f"{module}.py",
                f"{package}/fmus/slaves/modelica_ode.py",
                f"{package}/fmus/slaves/base.py",
                f"{package}/_pythonfmu/fmi2slave.py",
                f"binaries/linux64/{identifier}.so",
            ):
                assert needed in names or f"resources/{needed}" in names, needed
            script = zf.read(f"resources/{package}/_external/{mb.module_name(identifier)}.py").decode()
            assert "casadi" not in script.split('"""', 2)[2]  # code, not the docstring


@pytest.mark.long
@pytest.mark.slow
def test_fmus_run_in_a_fresh_venv_with_only_numpy_and_fmpy(modelica_fmus, minimal_python, tmp_path):
    """Same driver as tests/fmus/test_fmus_venv.py (tests/helpers/venv_driver.py): bit-identical
    outputs there (no escmrac, no CasADi) and here."""
    from venv_driver import DRIVER, run_driver

    fmu_dir = next(iter(modelica_fmus.values())).parent
    python = minimal_python
    script = tmp_path / "drive.py"
    script.write_text(
        DRIVER + "\nimport importlib.util\nassert 'casadi' not in sys.modules\n"
        "assert sys.argv[2:] == ['project'] or importlib.util.find_spec('casadi') is None\n"
    )
    work = tmp_path / "work"
    work.mkdir()
    there = run_driver(python, script, fmu_dir, work)
    assert there["before"] == {"escmrac": False, "scipy": False, "pythonfmu": False}
    assert sorted(there["outputs"]) == sorted(p.name for p in fmu_dir.glob("*.fmu"))
    here = run_driver(sys.executable, script, fmu_dir, work, "project")
    assert here["outputs"] == there["outputs"]


# -- models the builder must refuse, each with a message naming the file and the problem ------
def _write(tmp_path, text, name="M"):
    path = tmp_path / f"{name}.mo"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "body, words",
    [
        ("  Real x(start = 1, fixed = true);\nequation\n  der(x)*der(x) = -x;\n", ["nonlinear", "der(x)"]),
        ("  Real x(start = 1, fixed = true);\n  Real y;\nequation\n  der(x) = -x;\n", ["not balanced"]),
        ("  Real x(start = 1, fixed = true);\nequation\n  der(x) = -x*time;\n", ["time"]),
        ('  output Real y(unit = "furlong");\nequation\n  y = 1;\n', ["unit 'furlong'"]),
    ],
)
def test_builder_refuses_what_it_cannot_do(tmp_path, body, words):
    path = _write(tmp_path, f"model M\n{body}end M;\n")
    with pytest.raises(mb.ModelicaBuildError) as err:
        ode = mb.compile_modelica(path, "M")
        mb.slave_script(ode, "M")
    message = str(err.value)
    assert str(path) in message
    for w in words:
        assert w in message


def test_builder_refuses_unknown_model_and_bad_syntax(tmp_path):
    path = _write(tmp_path, "model M\n  Real x(start = 1, fixed = true);\nequation\n  der(x) = -x;\nend M;\n")
    with pytest.raises(mb.ModelicaBuildError, match="model 'Other' not found"):
        mb.compile_modelica(path, "Other")
    bad = _write(tmp_path, "model B\n  Real x equation der(x) = ;\nend B;\n", "B")
    with pytest.raises(mb.ModelicaBuildError, match="B.mo"):
        mb.compile_modelica(bad, "B")


def test_explicit_and_implicit_forms_compile_to_the_same_fmu_behaviour(tmp_path):
    """der(v) written explicitly (rumoca's accepted form) and M*der(v) = F (implicit) agree."""
    explicit = _write(
        tmp_path,
        "model E\n  parameter Real m = 2;\n  input Real f;\n  output Real x(start = 0, fixed = true);\n"
        "  output Real v(start = 0, fixed = true);\nequation\n  der(x) = v;\n  der(v) = (f - x)/m;\nend E;\n",
        "E",
    )
    (tmp_path / "i").mkdir()
    implicit = _write(
        tmp_path / "i",
        "model I\n  parameter Real m = 2;\n  input Real f;\n  output Real x(start = 0, fixed = true);\n"
        "  output Real v(start = 0, fixed = true);\nequation\n  der(x) = v;\n  m*der(v) = f - x;\nend I;\n",
        "I",
    )
    e, i = mb.compile_modelica(explicit, "E"), mb.compile_modelica(implicit, "I")
    for x, u in (([0.1, 0.2], [1.0]), ([-1.0, 3.0], [0.5])):
        assert np.allclose(np.array(e.f(x, u, [2.0])).ravel(), np.array(i.f(x, u, [2.0])).ravel(), rtol=1e-15)
