"""The project's components, one entry each: the registry every builder and system reads.

A component is one FMU model with its Python FMU (the slave module whose ``declare()`` is the one
declaration of its variables) and the twins it has: a native C one (``fmus/native/<name>/``, with
what its C sources need beyond the shared ones) and a Modelica one (``fmus/modelica/<file>``).
Its role says where the shipped systems use it:

* ``engraving``: one of the five of the engraving loop (`escmrac build` builds these by default);
* ``variant``: a part of an alternative system (the unilateral contact, the device model);
* ``hil``: the ThrustTube adapter of the hardware-in-the-loop system.

The builders' tables (`build.FMUS`, `native_codegen.MODELS`, `modelica_build.PROJECT_MODELS`, the
system writer's variants and adapter) are all read off :data:`COMPONENTS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

ROLES = ("engraving", "variant", "hil")


@dataclass(frozen=True)
class NativeTwin:
    """What a native model's C sources need beyond the shared ones."""

    accept_nonfinite_inputs: bool = False  # e.g. a controller that raises an alarm on NaN
    extra_sources: tuple[str, ...] = ()  # more .c files (fmus/native/src/ or the model folder)
    extra_headers: tuple[str, ...] = ()  # the headers those need (same places)
    #: libraries to link per OS ("linux", "windows", "darwin"), e.g. {"windows": ("ws2_32",)} for Winsock
    libraries: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def link_flags(self, os_name: str) -> list[str]:
        return [f"-l{lib}" for lib in self.libraries.get(os_name, ())]


@dataclass(frozen=True)
class Component:
    slave_module: str  # the Python FMU's slave class lives here
    role: str
    native: NativeTwin | None = None  # its native C twin, if any
    modelica: str | None = None  # its Modelica twin's file in fmus/modelica/, if any

    def __post_init__(self):
        if self.role not in ROLES:
            raise ValueError(f"role {self.role!r} not in {ROLES}")


_SLAVES = "escmrac.fmus.slaves."

COMPONENTS: dict[str, Component] = {
    "ReferenceSignal": Component(
        _SLAVES + "escmrac_reference_signal", "engraving", NativeTwin(extra_headers=("segments.h",))
    ),
    "ReferenceModel": Component(_SLAVES + "escmrac_reference_model", "engraving", NativeTwin()),
    # NaN/inf measurements raise alarm bit 4 and hold the last u (controllers/escmrac.py)
    "EscMracController": Component(
        _SLAVES + "escmrac_controller",
        "engraving",
        NativeTwin(
            accept_nonfinite_inputs=True,
            extra_sources=("escmrac_core.c",),
            extra_headers=("escmrac_core.h", "escmrac_alarms.h"),
        ),
    ),
    "Plant": Component(_SLAVES + "escmrac_plant", "engraving", NativeTwin(), modelica="Plant.mo"),
    "ContactEnvironment": Component(
        _SLAVES + "escmrac_contact_environment", "engraving", NativeTwin(), modelica="ContactEnvironment.mo"
    ),
    "UnilateralContactEnvironment": Component(
        _SLAVES + "escmrac_unilateral_contact", "variant", NativeTwin()
    ),
    "ThrustTubeDevice": Component(_SLAVES + "escmrac_thrusttube_device", "variant", NativeTwin()),
    # a non-finite u commands zero force and faults (fmus/slaves/escmrac_thrusttube_adapter.py)
    "ThrustTubeAdapter": Component(
        _SLAVES + "escmrac_thrusttube_adapter",
        "hil",
        NativeTwin(
            accept_nonfinite_inputs=True,
            extra_sources=("hil_sha256.c", "hil_protocol.c", "hil_link.c"),
            extra_headers=("hil_sha256.h", "hil_protocol.h", "hil_constants.h", "hil_link.h"),
            libraries={"windows": ("ws2_32",)},
        ),
    ),
}


def slave_modules(role: str) -> dict[str, str]:
    """{name: slave module} of the components of one role, in registry order."""
    if role not in ROLES:
        raise ValueError(f"role {role!r} not in {ROLES}")
    return {name: c.slave_module for name, c in COMPONENTS.items() if c.role == role}


__all__ = ["COMPONENTS", "ROLES", "Component", "NativeTwin", "slave_modules"]
