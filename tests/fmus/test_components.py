"""The component registry (`escmrac.fmus.components`): every entry points at what exists, every
slave module of the package is registered, and the builders' tables are read off it."""

from __future__ import annotations

from pathlib import Path

import pytest

from escmrac.fmus import components
from escmrac.fmus.toolchain import build, modelica_build, native_codegen
from escmrac.fmus.slaves.base import slave_class
from escmrac.masters.structure import packer, systems

FMUS_DIR = Path(components.__file__).resolve().parent
NOT_COMPONENTS = {"base", "modelica_ode", "__init__"}  # the slaves' shared base, the Modelica runtime


@pytest.mark.parametrize("name", list(components.COMPONENTS))
def test_each_entry_names_its_slave_and_twins(name):
    c = components.COMPONENTS[name]
    _, cls = slave_class(c.slave_module)
    assert cls.__name__ == name  # pythonfmu names the FMU after its class
    if c.native is not None:
        assert (FMUS_DIR / "native" / name / "model.c").is_file()
    if c.modelica:
        assert (FMUS_DIR / "modelica" / c.modelica).is_file()


def test_every_slave_module_is_registered():
    registered = {c.slave_module.rsplit(".", 1)[1] for c in components.COMPONENTS.values()}
    modules = {p.stem for p in (FMUS_DIR / "slaves").glob("*.py")} - NOT_COMPONENTS
    assert modules == registered


def test_the_builders_tables_come_from_the_registry():
    by_role = {role: components.slave_modules(role) for role in components.ROLES}
    assert build.FMUS == by_role["engraving"] and len(build.FMUS) == 5
    assert systems.VARIANT_FMUS == by_role["variant"]
    assert packer.ADAPTER_MODULE == next(iter(by_role["hil"].values()))
    assert set(native_codegen.MODELS) == {n for n, c in components.COMPONENTS.items() if c.native}
    assert dict(modelica_build.PROJECT_MODELS) == {
        n: c.modelica for n, c in components.COMPONENTS.items() if c.modelica
    }


def test_an_unknown_role_is_refused():
    with pytest.raises(ValueError, match="role 'plant' not in"):
        components.Component("x", "plant")
    with pytest.raises(ValueError, match="role 'x' not in"):
        components.slave_modules("x")
