"""The shipped systems, specified: the port contract, the wiring, the parameter sets and their values.

One definition of what ``ssp/`` holds, read by `writer` (which writes the files) and `packer`
(which packs them with their FMUs): the components' ports (:data:`COMPONENTS`, the port contract of
docs/fmus.md, "Ports and parameters"), the engraving loop's connections, the systems and device
systems, the names of their files, and the parameter values of every set.

Parameter sets (every set binds the controller, the plant and, for the linear environment, the
environment, so each set alone defines the run):

* ``paper-simulation``: Sec. IV-A — the plant/environment split of A (presets.K_P, K_D, M_D,
  K_E, D_E), ω_j and c_j of Sec. IV-A, the documented choices β, q, g, d, â(0), and
  ``auto_phi = true`` (φ_j designed by the FMU for these β, q, ω: design.demodulation_phases).
* ``paper-experiment``: as paper-simulation with Sec. IV-B's q, c and ω (φ redesigned for them
  by ``auto_phi``). These are the device's values (Sec. IV-B): on the simulated Sec. IV-A plant
  the dither alone (g = 0) gives a peak error of 0.77 m and the adaptation diverges (measured
  with masters.monolithic; docs/choices.md says why): the divergence guard stops the run. The
  device systems below carry the experiment's working sets.
* ``siso``: paper-simulation with ``mimo = false`` (the baseline of [10]).
* ``paper-fig3``: paper-simulation started with a 1 mm error in both directions (Fig. 3).

Device systems (:data:`DEVICE_SYSTEMS`): ``engraving_device`` (the ThrustTubeDevice FMU) and
``engraving_hil`` (the ThrustTubeAdapter), with the sets ``paper-experiment`` and
``paper-experiment-siso`` of :func:`experiment_values` (files ``<Component>.device-<set>.ssv``;
the HIL system also binds the hand-written ``*.hil.ssv``).
"""

from __future__ import annotations

import numpy as np

from ...controllers import experiment, presets
from ...fmus import components as registry
from ...fmus.slaves.base import slave_class

START_TIME, STOP_TIME, STEP_SIZE = 0.0, 20.0, 1e-3


_POS, _VEL, _ACC = "m", "m/s", "m/s2"


_STATE = [("x1", _POS), ("v1", _VEL), ("x2", _POS), ("v2", _VEL)]


_REF = [
    ("x1_ref", _POS),
    ("v1_ref", _VEL),
    ("a1_ref", _ACC),
    ("x2_ref", _POS),
    ("v2_ref", _VEL),
    ("a2_ref", _ACC),
]


def declared_ports(component: str) -> tuple[list, list]:
    """(inputs, outputs) of ``component`` as its slave's ``declare()`` gives them (the one
    declaration of every FMU variable), each [(name, unit, type)] in declaration order (unit None:
    dimensionless or none; type, the master's name: Real, Integer, ...)."""
    _, cls = slave_class(registry.COMPONENTS[component].slave_module)
    slave = cls(instance_name="ports", resources=None)
    return tuple(
        [(v.name, v.unit, v.type) for v in slave.variables if v.causality == causality]
        for causality in ("input", "output")
    )


#: The port contract (docs/fmus.md, "Ports and parameters"): component -> (inputs, outputs) of the
#: five of the engraving loop, read off their declarations (`declared_ports`).
COMPONENTS: dict[str, tuple[list, list]] = {
    name: declared_ports(name) for name in registry.slave_modules("engraving")
}


#: The wiring of the engraving loop: (start component, start connector, end component, end connector).
CONNECTIONS: list[tuple[str, str, str, str]] = (
    [("ReferenceSignal", r, "ReferenceModel", r) for r in ("r1", "r2")]
    + [("ReferenceModel", n, "EscMracController", n) for n, _ in _REF]
    + [("Plant", n, "EscMracController", n) for n, _ in _STATE]
    + [("EscMracController", u, "Plant", u) for u in ("u1", "u2")]
    + [("Plant", n, "ContactEnvironment", n) for n, _ in _STATE]
    + [("ContactEnvironment", f, "Plant", f) for f in ("fe1", "fe2")]
)


PARAMETER_SETS = ("paper-simulation", "paper-experiment", "siso", "paper-fig3")


SET_DESCRIPTIONS = {
    "paper-simulation": "Sec. IV-A simulation",
    "paper-experiment": "Sec. IV-B experiment q, c, omega, meant for the device; on the simulated "
    "Sec. IV-A plant the dither alone gives a peak error of 0.77 m and adaptation diverges (docs/ssp.md)",
    "siso": "Sec. IV-A simulation with the SISO ESC-MRAC baseline",
    "paper-fig3": "Sec. IV-A simulation started with a 1 mm position error in both directions, "
    "as Fig. 3 shows",
    "paper-experiment-device": "Sec. IV-B experiment on the ThrustTube device model: the paper's q, c, "
    "omega verbatim, MIMO ESC-MRAC + the fixed-gain PD, g from the documented search "
    "(masters/studies/experiment.py)",
    "paper-experiment-siso": "Sec. IV-B experiment, SISO ESC-MRAC baseline with the same PD, g tuned by the "
    "same documented search (masters/studies/experiment.py)",
}


def set_description(name: str) -> str:
    if name in SET_DESCRIPTIONS:
        return SET_DESCRIPTIONS[name]
    kind = experiment.STUDY_SETS[name][0]
    return (
        f"Sec. IV-B experiment, {kind} tuned by escmrac study examples/study_device.toml "
        "(controllers/experiment.py STUDY_SETS; README: what the study finds)"
    )


#: Initial 1 mm error of the paper-fig3 set (Fig. 3: "the position tracking error ... approaches 1 mm").
FIG3_INITIAL_ERROR = 1e-3  # m


#: FMUs the alternative systems need beyond the five of `fmus.toolchain.build.FMUS`: name -> slave module.
VARIANT_FMUS = registry.slave_modules("variant")


#: The systems in ssp/: file stem -> (FMU file stem per component, components with parameter files).
SYSTEMS = {
    "engraving": (
        {name: name for name in COMPONENTS},
        ("EscMracController", "Plant", "ContactEnvironment"),
        "The engraving task of Sec. IV: reference signal, reference model (5), MIMO ESC-MRAC "
        "controller (8)-(13), impedance-controlled end effector (1) and the linear plasticine contact.",
    ),
    "engraving_unilateral": (
        {**{name: name for name in COMPONENTS}, "ContactEnvironment": "UnilateralContactEnvironment"},
        ("EscMracController", "Plant"),
        "The engraving task with the environment swapped for a stiffer, nonlinear unilateral "
        "contact (escmrac.fmus.models.environment.UnilateralContact): an SSP edit only.",
    ),
}


#: Parameter sets of the device systems (the same names in both, so a run swaps only the .ssp).
EXPERIMENT_SETS = ("paper-experiment", "paper-experiment-siso", *experiment.STUDY_SETS)


_LOOP = {name: COMPONENTS[name] for name in ("ReferenceSignal", "ReferenceModel", "EscMracController")}


def _device_loop(device: str) -> list[tuple[str, str, str, str]]:
    return (
        [("ReferenceSignal", r, "ReferenceModel", r) for r in ("r1", "r2")]
        + [("ReferenceModel", n, "EscMracController", n) for n, _ in _REF]
        + [(device, n, "EscMracController", n) for n, _ in _STATE]
        + [("EscMracController", u, device, u) for u in ("u1", "u2")]
    )


#: file stem -> components {name: (inputs, outputs)}, connections, bound sets, description.
DEVICE_SYSTEMS = {
    "engraving_device": {
        "components": {
            **_LOOP,
            "ThrustTubeDevice": declared_ports("ThrustTubeDevice"),
        },
        "connections": _device_loop("ThrustTubeDevice"),
        "bindings": {c: EXPERIMENT_SETS for c in ("ReferenceModel", "EscMracController", "ThrustTubeDevice")},
        "description": "The experiment of Sec. IV-B in simulation: reference signal, reference model (5), "
        "ESC-MRAC + fixed-gain PD, and the ThrustTube device model engraving plasticine (ThrustTubeDevice: "
        "the physics of the HIL emulator). Same ports as engraving_hil.",
    },
    "engraving_hil": {
        "components": {
            **_LOOP,
            "ThrustTubeAdapter": declared_ports("ThrustTubeAdapter"),
        },
        "connections": _device_loop("ThrustTubeAdapter"),
        "bindings": {c: EXPERIMENT_SETS for c in ("ReferenceModel", "EscMracController")},
        "extra_bindings": {
            "EscMracController": ("resources/EscMracController.hil.ssv",),
            "ThrustTubeAdapter": ("resources/ThrustTubeAdapter.hil.ssv",),
        },
        "description": "Hardware in the loop: the engraving task of Sec. IV-B with Plant + "
        "ContactEnvironment replaced by the ThrustTubeAdapter (UDP to the device or "
        "`escmrac thrusttube-emulator`); run with "
        "`escmrac run ... --parameter-set paper-experiment --realtime` (docs/hil.md).",
    },
}


def device_ssv_file(component: str, parameter_set: str) -> str:
    """Archive path of a device-system parameter file (the set name inside is ``parameter_set``)."""
    return f"resources/{component}.device-{parameter_set}.ssv"


def experiment_values(component: str, parameter_set: str) -> dict[str, float | bool | int]:
    """FMI parameter values of the device experiment sets (docs/choices.md, "Device experiment")."""
    if parameter_set not in EXPERIMENT_SETS:
        raise ValueError(f"unknown device parameter set {parameter_set!r}")
    if component == "ReferenceModel":
        out: dict[str, float | bool | int] = {"prefilter": True}
        for i in range(4):
            for j in range(4):
                out[f"A_star[{i + 1},{j + 1}]"] = float(presets.A_STAR_EXPERIMENT[i, j])
        return out
    if component == "ThrustTubeDevice":
        return {"seed": 0}
    if component != "EscMracController":
        return {}
    if parameter_set in experiment.STUDY_SETS:
        s = experiment.study_settings(parameter_set)
    else:
        s = experiment.settings(parameter_set == "paper-experiment")
    return controller_values(s)


def controller_values(s) -> dict[str, float | bool]:
    """The EscMracController FMU's parameter values of the settings ``s`` (EscMracSettings; φ
    designed by the FMU, ``auto_phi``): the device sets' values, and `escmrac study`'s per run."""
    out: dict[str, float | bool] = {"mimo": bool(s.mimo), "auto_phi": True, "adapt": bool(s.adapt)}
    for name, values, first in (
        ("omega", s.omega, 0),
        ("c", s.c, 0),
        ("g", s.g, 0),
        ("d", s.d, 0),
        ("a_hat_start", s.a_hat_start, 0),
        ("beta", s.beta, 0),
        ("q", s.q, 1),
        ("pd_kp", s.pd_kp, 1),
        ("pd_kd", s.pd_kd, 1),
    ):
        for k, v in enumerate(np.asarray(values, float)):
            out[f"{name}[{k + first}]"] = float(v)
    return out


def ssv_file(component: str, parameter_set: str) -> str:
    """The archive path of one component's parameter file for one set."""
    return f"resources/{component}.{parameter_set}.ssv"


def parameter_values(component: str, parameter_set: str) -> dict[str, float | bool]:
    """The FMI parameter values of ``component`` in ``parameter_set`` (names of the port contract)."""
    if parameter_set not in PARAMETER_SETS:
        raise ValueError(f"unknown parameter set {parameter_set!r}")
    if component == "Plant":
        out: dict[str, float | bool] = {}
        for label, mat in (("M_d", presets.M_D), ("K_D", presets.K_D), ("K_P", presets.K_P)):
            for i in range(2):
                for j in range(2):
                    out[f"{label}[{i + 1},{j + 1}]"] = float(mat[i, j])
        if parameter_set == "paper-fig3":  # x* starts at rest at 0: e(0) = 1 mm per direction
            out["x_start[1]"] = out["x_start[3]"] = FIG3_INITIAL_ERROR
        return out
    if component == "ContactEnvironment":
        return {"k_e": float(presets.K_E), "d_e": float(presets.D_E)}
    if component != "EscMracController":
        return {}
    if parameter_set == "paper-experiment":
        q, c, omega = presets.Q_EXPERIMENT, presets.C_EXPERIMENT, presets.OMEGA_EXPERIMENT
    else:
        q, c, omega = presets.Q_DEFAULT, presets.C_SIMULATION, presets.OMEGA_SIMULATION
    # φ_j: the FMU designs them from β, q, ω at initialization (auto_phi), so a set that changes
    # ω or q gets matching phases; design.demodulation_phases is the same computation.
    out = {"mimo": parameter_set != "siso", "auto_phi": True}
    vectors = (
        ("omega", omega, 0),
        ("c", c, 0),
        ("g", presets.G_DEFAULT, 0),
        ("d", presets.D_DEFAULT, 0),
        ("a_hat_start", presets.A_HAT_START_DEFAULT, 0),
        ("beta", presets.BETA_DEFAULT, 0),
        ("q", q, 1),
    )
    for name, values, first in vectors:
        for k, v in enumerate(np.asarray(values, float)):
            out[f"{name}[{k + first}]"] = float(v)
    return out


HIL_SSD = "engraving_hil.ssd"


MODELICA_SYSTEM = "engraving_modelica"


#: FMI version -> system name.
NATIVE_SYSTEMS = {2: "engraving_native", 3: "engraving_native_fmi3"}


#: FMI version -> SSP version of its native system: the FMI 3.0 one is written as SSP 2.0 (the
#: standard's version for FMI 3.0), though SSP 1.0 could say it (ecos reads only 1.0:
#: :func:`native_ssd` ``ssp_version="1.0"`` gives that twin).
NATIVE_SSP_VERSIONS = {2: "1.0", 3: "2.0"}


#: the shipped systems written as SSP 2.0
SSP2_SYSTEMS = tuple(NATIVE_SYSTEMS[v] for v, ssp in NATIVE_SSP_VERSIONS.items() if ssp == "2.0")


#: The device experiment with the native FMUs (FMI 2.0): ssp/engraving_device_native.ssd.
NATIVE_DEVICE_SYSTEM = "engraving_device_native"
