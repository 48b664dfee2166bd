"""Algebraic loops under Gauss-Seidel, solved at every macro step by iteration (masters/cosim/loops.py).

Two FMUs of our own close a loop of direct-feedthrough outputs: x = a·y + b + w1·sin(t) and
y = c·x + d + w2·sin(t) (t: the end of the step), whose solution has the closed form
x = (a (d + w2 s) + b + w1 s) / (1 − a c); once with |a c| < 1/2 (the relaxed fixed point
converges alone), once with a c = 1.8 (it diverges: Newton/Broyden). Then a nonlinear one,
x = y + 0.2 + 0.3 sin(t), y = −2 tanh(x), checked on its own equations. Each is solved to 1e-10
at every step, with the sweeps per step in the metadata; a loop without a solution is a failed
run naming the loop, the residual and the time; an FMU that cannot get/set its state is refused
before anything runs, naming it.
"""

from __future__ import annotations

import json
import shutil
import sys
import textwrap
import zipfile
from types import SimpleNamespace as NS

import numpy as np
import pytest
from reference_fmus import write_ssd

from escmrac import cli
from escmrac.masters.cosim import algorithm as alg
from escmrac.masters.cosim.execution import run_system
from escmrac.masters.errors import AlgebraicLoopError, SimulationError

AFFINE = '''
"""Test FMU: y = a u + k tanh(u) + b + w sin(t + h) after a step (direct feedthrough); y = b at t = 0."""
import math

from escmrac.fmus.slaves.base import EscmracSlave


class LoopAffine(EscmracSlave):
    model_identifier = "LoopAffine"
    description = "affine (or tanh) feedthrough for algebraic-loop tests"

    def declare(self):
        self.parameter("a", 0.5, description="gain")
        self.parameter("k", 0.0, description="gain of tanh(u)")
        self.parameter("b", 0.0, description="bias")
        self.parameter("w", 0.0, description="weight of sin(t)")
        self.input("u", 0.0, description="input")
        self.output("y", description="a u + k tanh(u) + b + w sin(t)", feedthrough=("u",), initial=("b",))

    def evaluate(self):
        self.values["y"] = self.values["b"]

    def advance(self, t, h):
        v = self.values
        v["y"] = v["a"] * v["u"] + v["k"] * math.tanh(v["u"]) + v["b"] + v["w"] * math.sin(t + h)
'''

H, STEPS = 0.1, 30


@pytest.fixture(scope="module")
def loop_fmus(tmp_path_factory):
    from escmrac.fmus.toolchain.build import build_fmu

    src = tmp_path_factory.mktemp("loop_src")
    (src / "escmrac_loop_affine.py").write_text(textwrap.dedent(AFFINE))
    sys.path.insert(0, str(src))
    return {"LoopAffine": build_fmu("escmrac_loop_affine", tmp_path_factory.mktemp("loop_fmus"))}


def _system(fmus, comps, links):
    return NS(
        name="loop",
        components=[NS(name=n, fmu_path=fmus[kind], parameters=p) for n, kind, p in comps],
        connections=[
            NS(start_component=a, start_connector=y, end_component=b, end_connector=u, factor=1.0, offset=0.0)
            for a, y, b, u in links
        ],
        default_experiment=NS(start_time=0.0, stop_time=STEPS * H, step_size=H),
    )


LOOP = [("X", "y", "Y", "u"), ("Y", "y", "X", "u")]


def _affine_pair(fmus, a, b, w1, c, d, w2):
    comps = [("X", "LoopAffine", {"a": a, "b": b, "w": w1}), ("Y", "LoopAffine", {"a": c, "b": d, "w": w2})]
    return _system(fmus, comps, LOOP)


@pytest.mark.parametrize("a, c, most", [(0.5, 0.6, 40), (2.0, 0.9, 12)], ids=["fixed-point", "newton"])
def test_a_linear_loop_is_solved_to_its_closed_form_at_every_step(loop_fmus, a, c, most):
    b, w1, d, w2 = 1.0, 0.7, -0.5, 0.4
    r = run_system(_affine_pair(loop_fmus, a, b, w1, c, d, w2), loop_tolerance=1e-11)
    s = np.sin(r.time[1:])
    x = (a * (d + w2 * s) + b + w1 * s) / (1 - a * c)
    y = c * x + d + w2 * s
    assert np.max(np.abs(r["X.y"][1:] - x) / np.maximum(1, np.abs(x))) <= 1e-10
    assert np.max(np.abs(r["Y.y"][1:] - y) / np.maximum(1, np.abs(y))) <= 1e-10
    (report,) = r.metadata["algebraic_loops"]
    assert report["components"] == ["X", "Y"] and report["torn"] == ["Y.y -> X.u"]
    its = report["iterations_per_step"]
    assert len(its) == STEPS and all(2 <= n <= most for n in its), its
    assert report["iterations_max"] == max(its) and r.metadata["loop"] == "python"


def test_the_tolerance_is_the_users(loop_fmus):
    """A looser tolerance stops earlier, and the error follows it."""
    args = (0.5, 1.0, 0.7, 0.6, -0.5, 0.4)
    loose = run_system(_affine_pair(loop_fmus, *args), loop_tolerance=1e-3)
    tight = run_system(_affine_pair(loop_fmus, *args), loop_tolerance=1e-12)
    its = [sum(r.metadata["algebraic_loops"][0]["iterations_per_step"]) for r in (loose, tight)]
    assert its[0] < its[1]
    err = np.max(np.abs(loose["X.y"] - tight["X.y"]))
    assert 1e-12 < err < 1e-2


def test_a_nonlinear_loop_satisfies_its_equations_at_every_step(loop_fmus):
    """x = y + 0.2 + 0.3 sin(t), y = -2 tanh(x): one root per step (x + 2 tanh(x) grows
    strictly), where the fixed-point map's slope -2 sech^2(x) is below -1: Newton's work."""
    comps = [("X", "LoopAffine", {"a": 1.0, "b": 0.2, "w": 0.3}), ("Y", "LoopAffine", {"a": 0.0, "k": -2.0})]
    r = run_system(_system(loop_fmus, comps, LOOP), loop_tolerance=1e-11)
    x, y, s = r["X.y"][1:], r["Y.y"][1:], np.sin(r.time[1:])
    assert np.max(np.abs(x - (y + 0.2 + 0.3 * s))) <= 1e-10
    assert np.max(np.abs(y + 2 * np.tanh(x))) <= 1e-10
    assert np.all(2 / np.cosh(x) ** 2 > 1)
    assert max(r.metadata["algebraic_loops"][0]["iterations_per_step"]) > 2


def test_a_loop_without_solution_is_a_failed_run_naming_loop_residual_and_time(loop_fmus):
    # x = y + 1, y = x: no x satisfies both
    system = _affine_pair(loop_fmus, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0)
    with pytest.raises(SimulationError) as err:
        run_system(system, loop_max_iterations=25)
    msg = str(err.value)
    assert "algebraic loop X.y -> Y.u, Y.y -> X.u: no convergence in 25 iterations at t = 0 s" in msg
    assert "residual 1 " in msg
    assert err.value.result.metadata["status"] == "failed"


def test_an_fmu_on_the_loop_without_get_set_state_is_refused_naming_it(loop_fmus, tmp_path):
    plain = tmp_path / "NoState.fmu"
    with zipfile.ZipFile(loop_fmus["LoopAffine"]) as src, zipfile.ZipFile(plain, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"')
            dst.writestr(info, data)
    fmus = {**loop_fmus, "NoState": plain}
    comps = [("X", "LoopAffine", {}), ("Y", "NoState", {})]
    with pytest.raises(AlgebraicLoopError, match="component Y cannot get and set its FMU state"):
        run_system(_system(fmus, comps, LOOP))
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_a_loop_is_one_unit_of_the_gauss_seidel_order():
    """Outside components keep their place before and after it; the backward link is torn."""
    links = [
        alg.Link("S", "y", "A", "u"),
        alg.Link("A", "y", "B", "u"),
        alg.Link("B", "y", "C", "u"),
        alg.Link("C", "y", "A", "v"),
        alg.Link("C", "z", "T", "u"),
    ]
    sched = alg.gauss_seidel(["T", "C", "B", "A", "S"], links, lambda link: True, solve_loops=True)
    assert sched.order == ("S", "C", "B", "A", "T")
    (loop,) = sched.loops
    assert loop.order == ("C", "B", "A") and loop.links == (1, 2, 3)
    assert loop.tears == frozenset({1, 2})  # A -> B and B -> C run backwards in C, B, A
    with pytest.raises(AlgebraicLoopError):
        alg.gauss_seidel(["T", "C", "B", "A", "S"], links, lambda link: True)


def _loop_ssd(loop_fmus, tmp_path):
    """X.y -> Y.u, Y.y -> X.u as an SSP system folder, 10 steps of 0.1 s."""
    fmu = loop_fmus["LoopAffine"]
    return write_ssd(
        tmp_path / "sys", {"X": fmu, "Y": fmu}, [("X.y", "Y.u"), ("Y.y", "X.u")], stop_time=1.0, step=0.1
    )


def test_escmrac_run_solves_a_loop_and_writes_the_sweeps_per_step(loop_fmus, tmp_path):
    folder = _loop_ssd(loop_fmus, tmp_path)
    out = tmp_path / "out"
    argv = ["run", str(folder), "-o", str(out), "-q", "--loop-tolerance", "1e-12", "--loop-iterations", "60"]
    assert cli.main([*argv, "-s", "X.b=1", "-s", "X.w=0.5"]) == 0
    meta = json.loads((out / "results.json").read_text())
    (report,) = meta["algebraic_loops"]
    assert report["tolerance"] == 1e-12 and report["max_iterations"] == 60
    assert len(report["iterations_per_step"]) == 10 and report["iterations_max"] >= 2
    # x = 0.5 y + 1 + 0.5 sin(t), y = 0.5 x: x = (1 + 0.5 sin(t)) / 0.75
    with np.load(out / "results.npz") as npz:
        t, x = npz["time"][1:], npz["X.y"][1:]
    assert np.max(np.abs(x - (1 + 0.5 * np.sin(t)) / 0.75)) <= 1e-10


def test_a_loaded_system_reports_each_runs_own_sweeps(loop_fmus, tmp_path):
    from escmrac.masters.cosim.loaded import LoadedSystem  # (beside run_system: only this test)

    folder = _loop_ssd(loop_fmus, tmp_path)
    with LoadedSystem(folder) as system:
        first = system.run(start_values={"X.b": 1.0})
        second = system.run(start_values={"X.b": 2.0}, stop_time=0.5)
    assert len(first.metadata["algebraic_loops"][0]["iterations_per_step"]) == 10
    assert len(second.metadata["algebraic_loops"][0]["iterations_per_step"]) == 5
    # x = 0.5 y + b, y = 0.5 x: x = b / 0.75
    assert abs(second["X.y"][-1] - 2.0 / 0.75) <= 1e-9
