"""The native FMUs' generated files (fmus/native/<Model>/config.h, FMI2.xml, FMI3.xml) and their
declarations: committed files equal what the generator writes, and the native modelDescriptions
(read with fmpy) equal the Python twins' variable by variable."""

from __future__ import annotations

import re

import pytest
from fmpy import read_model_description

from escmrac.fmus.toolchain.build import model_description
from escmrac.fmus.components import COMPONENTS
from escmrac.fmus.toolchain.native_codegen import (
    MODELS,
    NATIVE_DIR,
    c_fields,
    generated_files,
    slave_instance,
)


def test_committed_files_are_what_the_generator_writes():
    for rel, data in generated_files().items():
        path = NATIVE_DIR / rel
        assert path.is_file() and path.read_bytes() == data, (
            f"fmus/native/{rel} is stale: run python -m escmrac.fmus.toolchain.native_codegen"
        )


def _python_description(name, tmp_path):
    from escmrac.fmus.toolchain.build import slave_class

    _, cls = slave_class(COMPONENTS[name].slave_module)
    path = tmp_path / f"{name}_python.xml"
    path.write_bytes(model_description(cls))
    return read_model_description(str(path), validate=False)


def _native_description(name, version):
    return read_model_description(str(NATIVE_DIR / name / f"FMI{version}.xml"), validate=False)


_FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


def _variables(md):
    out = []
    for v in md.modelVariables:
        if v.causality == "independent":
            continue
        out.append(
            (
                v.name,
                v.valueReference,
                _FMI3_TYPES.get(v.type, v.type),
                v.causality,
                v.variability,
                v.initial or ("exact" if v.causality == "parameter" else None),
                v.unit,
                None if v.start is None else str(v.start),
                v.description,
            )
        )
    return out


def _structure(md):
    """{output name: (output dependencies, initial-unknown dependencies)} by variable name."""

    def names(unknown):
        return None if unknown.dependencies is None else sorted(d.name for d in unknown.dependencies)

    outputs = {u.variable.name: names(u) for u in md.outputs}
    initial = {u.variable.name: names(u) for u in md.initialUnknowns}
    return {n: (outputs[n], initial.get(n)) for n in outputs}


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", list(MODELS))
def test_native_variables_equal_the_python_twin(name, version, tmp_path):
    python = _python_description(name, tmp_path)
    native = _native_description(name, version)
    py_vars, nat_vars = _variables(python), _variables(native)
    assert [v[0] for v in nat_vars] == [v[0] for v in py_vars]
    for p, n in zip(py_vars, nat_vars):
        # FMI 2.0 inputs have no `initial`; FMI 3.0 writes none either: compare what both state
        assert n[:5] == p[:5] and n[6:] == p[6:], f"{name} FMI {version}: {n[0]}: {n} != {p}"
    assert _structure(native) == _structure(python)
    assert native.guid != python.guid  # each modelDescription's own fingerprint (test_fmu_guids.py)
    assert native.coSimulation.modelIdentifier == python.coSimulation.modelIdentifier == name


@pytest.mark.parametrize("name", list(MODELS))
def test_config_header_declares_every_variable_once_in_value_reference_order(name):
    text = (NATIVE_DIR / name / "config.h").read_text()
    slave = slave_instance(name)
    enum = re.findall(r"^\s+vr_(\w+) = (\d+),$", text, re.M)
    assert [int(vr) for _, vr in enum] == [v.value_reference for v in slave.variables]
    rows = re.findall(r'^\s+(REAL|INTEGER|BOOLEAN|STRING)\((\d+), "([^"]+)"', text, re.M)
    assert [(int(vr), n) for _, vr, n in rows] == [(v.value_reference, v.name) for v in slave.variables]
    assert [t for t, _, _ in rows] == [v.type.upper() for v in slave.variables]


def test_indexed_names_become_c_arrays():
    from escmrac.fmus.slaves.base import Variable

    vs = [Variable(f"M[{i},{j}]", "Real", "parameter", "fixed", "") for i in (1, 2) for j in (1, 2)]
    vs += [Variable(f"a[{j}]", "Real", "output", "continuous", "") for j in range(3)]
    vs += [Variable("q[2]", "Real", "parameter", "fixed", "")]  # not starting at 0 or 1: a scalar
    vs += [Variable(f"{s}[{i}]", "Real", "parameter", "fixed", "") for i in (1, 2) for s in ("lo", "hi")]
    decls, access = c_fields(vs)
    assert decls == ["double M[2][2];", "double a[3];", "double q_2;", "double lo[2];", "double hi[2];"]
    assert access["hi[2]"] == "hi[1]"  # interleaved declarations still make one array each
    assert access["M[2,1]"] == "M[1][0]" and access["a[2]"] == "a[2]" and access["q[2]"] == "q_2"
