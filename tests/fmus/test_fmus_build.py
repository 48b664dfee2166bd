"""`escmrac build`: five FMUs that validate, follow the port contract and are self-contained."""

from __future__ import annotations

import ast
import os
import re
import stat
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from escmrac import cli
from escmrac.controllers import presets
from escmrac.controllers.design import demodulation_phases
from escmrac.fmus.toolchain.build import FMUS, build_fmus

# The port contract of docs/fmus.md (inputs, outputs), FMI names.
CONTRACT = {
    "ReferenceSignal": ([], ["r1", "r2"]),
    "ReferenceModel": (["r1", "r2"], ["x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref"]),
    "Plant": (["u1", "u2", "fe1", "fe2"], ["x1", "v1", "x2", "v2", "a1", "a2"]),
    "ContactEnvironment": (["x1", "v1", "x2", "v2"], ["fe1", "fe2"]),
    "EscMracController": (
        ["x1", "v1", "x2", "v2", "x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref"],
        ["u1", "u2", "J"] + [f"a_hat[{j}]" for j in range(10)] + ["alarm"],
    ),
}


def _m(symbol, rows, cols):
    return [f"{symbol}[{i},{j}]" for i in range(1, rows + 1) for j in range(1, cols + 1)]


PARAMETERS = {
    "ReferenceSignal": ["csv_file"],
    "ReferenceModel": _m("A_star", 4, 4) + _m("B_star", 4, 2) + ["prefilter"],
    "Plant": _m("M_d", 2, 2) + _m("K_D", 2, 2) + _m("K_P", 2, 2) + [f"x_start[{k}]" for k in range(1, 5)],
    "ContactEnvironment": ["k_e", "d_e"],
    "EscMracController": (
        ["mimo"]
        + [f"{p}[{j}]" for p in ("omega", "c", "g", "d", "phi", "a_hat_start") for j in range(10)]
        + [f"beta[{i}]" for i in range(8)]
        + [f"q[{k}]" for k in range(1, 5)]
        + ["auto_phi", "distinct_loops", "u_max", "j_max", "a_hat_max", "adapt"]
        + [f"pd_kp[{i}]" for i in (1, 2)]
        + [f"pd_kd[{i}]" for i in (1, 2)]
    ),
}
FEEDTHROUGH = {"ContactEnvironment", "EscMracController"}
NO_UNIT = {"a_hat_max"}  # a bound on all ten |â_j|, whose units differ


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return build_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="module")
def descriptions(built):
    return {name: read_model_description(path) for name, path in built.items()}


def test_builds_the_five_fmus(built):
    assert set(built) == set(CONTRACT) == set(FMUS)
    for name, path in built.items():
        assert path.name == f"{name}.fmu" and path.is_file()


@pytest.mark.parametrize("name", sorted(CONTRACT))
def test_fmu_validates_with_zero_problems(built, name):
    assert validate_fmu(str(built[name])) == []


@pytest.mark.parametrize("name", sorted(CONTRACT))
def test_ports_and_parameters_follow_the_contract(descriptions, name):
    md = descriptions[name]
    by = lambda c: [v.name for v in md.modelVariables if v.causality == c]  # noqa: E731
    inputs, outputs = CONTRACT[name]
    assert by("input") == inputs
    assert by("output") == outputs
    assert by("parameter") == PARAMETERS[name]
    assert md.coSimulation.modelIdentifier == name
    assert md.coSimulation.needsExecutionTool is False
    assert md.coSimulation.canGetAndSetFMUstate is True
    assert md.coSimulation.canSerializeFMUstate is True
    assert md.coSimulation.canHandleVariableCommunicationStepSize is (name != "EscMracController")


@pytest.mark.parametrize("name", sorted(CONTRACT))
def test_every_variable_is_described(descriptions, name):
    for v in descriptions[name].modelVariables:
        assert v.description, v.name
        if v.type == "Real" and v.name not in NO_UNIT:
            assert v.unit, v.name
        if v.causality in ("parameter", "input"):
            assert v.start is not None, v.name
            assert v.variability == (
                "fixed" if v.causality == "parameter" else "continuous" if v.type == "Real" else "discrete"
            )
        else:
            assert v.initial == "calculated" and v.start is None, v.name
        if v.type in ("Integer", "Boolean", "String"):
            assert v.variability in ("fixed", "discrete"), v.name


@pytest.mark.parametrize("name", sorted(CONTRACT))
def test_model_structure_declares_feedthrough(descriptions, name):
    md = descriptions[name]
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    outputs = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert set(outputs) == set(CONTRACT[name][1])
    initial = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert set(initial) == set(outputs)  # every output is an InitialUnknown
    for out, deps in outputs.items():
        if name == "EscMracController":
            assert deps == inputs
        elif name == "ContactEnvironment":
            d = out[-1]
            assert deps == {f"x{d}", f"v{d}"}
        else:
            assert deps == set(), out  # end-of-step values: no feedthrough at communication points
        assert deps <= initial[out]
    if name == "Plant":
        assert {"u1", "u2", "fe1", "fe2"} <= initial["a1"] and not initial["x1"] & inputs
    if name == "ReferenceModel":
        assert {"r1", "r2"} <= initial["a2_ref"] and not initial["x2_ref"] & inputs


def _starts(md):
    return {v.name: v.start for v in md.modelVariables if v.start is not None}


def test_default_parameters_are_the_presets(descriptions):
    rm, pl = _starts(descriptions["ReferenceModel"]), _starts(descriptions["Plant"])
    ct, env = _starts(descriptions["EscMracController"]), _starts(descriptions["ContactEnvironment"])
    num = lambda s, names: np.array([float(s[n]) for n in names])  # noqa: E731
    assert np.array_equal(num(rm, _m("A_star", 4, 4)), presets.A_STAR_PAPER.ravel())
    assert np.array_equal(num(rm, _m("B_star", 4, 2)), presets.B_STAR_PAPER.ravel())
    for sym, value in (("M_d", presets.M_D), ("K_D", presets.K_D), ("K_P", presets.K_P)):
        assert np.array_equal(num(pl, _m(sym, 2, 2)), value.ravel())
    assert (float(env["k_e"]), float(env["d_e"])) == (presets.K_E, presets.D_E)
    for sym, value in (
        ("omega", presets.OMEGA_SIMULATION),
        ("c", presets.C_SIMULATION),
        ("g", presets.G_DEFAULT),
        ("d", presets.D_DEFAULT),
        ("a_hat_start", presets.A_HAT_START_DEFAULT),
    ):
        assert np.array_equal(num(ct, [f"{sym}[{j}]" for j in range(10)]), value)
    # the designed phases, rounded to 1e-12 rad so that every machine writes the same start values
    phi = demodulation_phases(presets.BETA_DEFAULT, presets.Q_DEFAULT, presets.OMEGA_SIMULATION)
    starts = num(ct, [f"phi[{j}]" for j in range(10)])
    assert np.max(np.abs(starts - phi)) <= 5e-13 and np.array_equal(starts, np.round(starts, 12))
    assert np.array_equal(num(ct, [f"beta[{i}]" for i in range(8)]), presets.BETA_DEFAULT)
    assert np.array_equal(num(ct, [f"q[{k}]" for k in range(1, 5)]), presets.Q_DEFAULT)
    assert float(ct["u_max"]) == np.inf  # written as xs:double "INF"


def test_fmus_are_self_contained(built):
    slave_modules, packages = set(), set()
    for name, path in built.items():
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            module = zf.read("resources/slavemodule.txt").decode().strip()
            slave_modules.add(module)
            assert f"resources/{module}.py" in names
            assert f"binaries/linux64/{name}.so" in names  # the loader
            assert "binaries/linux64/libpythonfmu-export.so" in names  # what it loads
            package = {n.split("/")[1] for n in names if n.startswith("resources/escmrac_")} - {
                f"{module}.py"
            }
            assert len(package) == 1 and re.fullmatch(r"escmrac_[0-9a-f]{12}", next(iter(package))), package
            package = package.pop()
            packages.add(package)
            assert module.endswith(package[len("escmrac") :])
            for needed in (
                "_pythonfmu/fmi2slave.py",
                "__init__.py",
                "fmus/slaves/base.py",
                "controllers/escmrac.py",
                "fmus/models/linear.py",
            ):
                assert f"resources/{package}/{needed}" in names, needed
            # nothing bundled imports a package beyond the stdlib, numpy and the bundle itself
            for arc in (n for n in names if n.endswith(".py")):
                for top in _imported_top_levels(zf.read(arc).decode()):
                    assert top in _ALLOWED_IMPORTS or top in (module, package), (arc, top)
    assert len(slave_modules) == len(built)  # unique slave module names
    assert len(packages) == 1  # one build: one bundle, shared by its FMUs


_ALLOWED_IMPORTS = {"numpy", *sys.stdlib_module_names}


def _imported_top_levels(source: str) -> set[str]:
    tops = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            tops |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            tops.add(node.module.split(".")[0])
    return tops


@pytest.mark.slow
def test_build_command_writes_atomically(tmp_path, capsys):
    out = tmp_path / "fmus"
    assert cli.main(["build", "--output", str(out)]) == 0
    first = {p.name: p.stat().st_ino for p in out.glob("*.fmu")}
    assert {f"{n}.fmu" for n in FMUS} <= set(first)
    assert cli.main(["build", "--output", str(out), "--only", "Plant"]) == 0
    after = {p.name: p.stat().st_ino for p in out.glob("*.fmu")}
    assert set(after) == set(first)
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]  # no temporary files left behind
    assert after["Plant.fmu"] != first["Plant.fmu"]  # replaced (os.replace), others untouched
    assert after["ReferenceModel.fmu"] == first["ReferenceModel.fmu"]
    assert "Plant:" in capsys.readouterr().out


def test_build_command_rejects_a_file_as_output(tmp_path, capsys):
    target = tmp_path / "not_a_folder"
    target.write_text("x")
    assert cli.main(["build", "--output", str(target)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not_a_folder" in err[0] and "not a folder" in err[0]


def test_fmu_and_ssp_files_get_ordinary_permissions(built, tmp_path):
    from escmrac.masters.structure.packer import build_ssp

    mask = os.umask(0o022)
    os.umask(mask)
    ssp = build_ssp(next(iter(built.values())).parent, tmp_path / "engraving.ssp")
    for path in [*built.values(), ssp]:  # mkstemp's 0600 would keep other users (and their tools) out
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask, path
