"""Controller settings of the device experiment (Sec. IV-B): the paper's q, c, ω verbatim and the
shipped choices (presets ``*_EXPERIMENT``, docs/choices.md "Device experiment").

The gains g_j come from the documented grid search of `escmrac.masters.studies.experiment` (rerun it with
``python -m escmrac.masters.studies.experiment``); :data:`G_SEARCH_RESULT` is its result.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import presets
from .escmrac import EscMracSettings

#: Result of the search: (g for the loops of u1, g for the loops of u2) per controller.
G_SEARCH_RESULT = {"mimo": (1e4, 3e4), "siso": (1e4, 3e4)}


#: The sets `escmrac study examples/study_device.toml` tuned (seed 0; its tuned.json), shipped in
#: the device systems under their own names: name -> (kind, tuned values, fixed settings), the
#: arguments of :func:`tuned_settings`. How they compare on held-out scenarios: the README.
STUDY_SETS: dict[str, tuple[str, dict, dict]] = {
    # rounded to 3 digits (the tuner's optimum is flat beyond them)
    "study-pd": ("pd", {"kp_1": 6.97e4, "kp_2": 4.72e4, "kd_1": 63.6, "kd_2": 24.1}, {}),
    "study-siso": (  # siso-tuned-pd: SISO ESC-MRAC on study-pd's PD
        "siso",
        {"c_factor_1": 0.304, "c_factor_2": 3.68, "omega_factor_1": 0.851, "omega_factor_2": 1.59}
        | {"g_1": 2.85e5, "g_2": 1.17e3},
        {("pd_kp", 0): 6.97e4, ("pd_kp", 1): 4.72e4, ("pd_kd", 0): 63.6, ("pd_kd", 1): 24.1},
    ),
    "study-mimo": (  # mimo-tuned-pd: MIMO ESC-MRAC on study-pd's PD
        "mimo",
        {"c_factor_1": 0.125, "c_factor_2": 4.59, "omega_factor_1": 0.901, "omega_factor_2": 1.10}
        | {"g_1": 7.72e3, "g_2": 1.40e5},
        {("pd_kp", 0): 6.97e4, ("pd_kp", 1): 4.72e4, ("pd_kd", 0): 63.6, ("pd_kd", 1): 24.1},
    ),
}


def gains(g_u1: float, g_u2: float) -> np.ndarray:
    return np.array([g_u1] * 5 + [g_u2] * 5, float)


def settings(mimo: bool, g=None) -> EscMracSettings:
    """The controller of the device experiment: Sec. IV-B q, c, ω verbatim + the shipped choices."""
    g = gains(*G_SEARCH_RESULT["mimo" if mimo else "siso"]) if g is None else np.asarray(g, float)
    return EscMracSettings(
        mimo=mimo,
        omega=presets.OMEGA_EXPERIMENT.copy(),
        c=presets.C_EXPERIMENT.copy(),
        q=presets.Q_EXPERIMENT.copy(),
        g=g,
        beta=presets.BETA_EXPERIMENT.copy(),
        a_hat_start=presets.A_HAT_START_EXPERIMENT.copy(),
        pd_kp=presets.PD_KP_EXPERIMENT,
        pd_kd=presets.PD_KD_EXPERIMENT,
    )


def _per_direction(values: dict, name: str) -> np.ndarray:
    """Ten values, u1's loops from ``name_1`` and u2's from ``name_2``."""
    return np.repeat([values[f"{name}_1"], values[f"{name}_2"]], 5)


def tuned_settings(kind: str, values: dict, fixed: dict | None = None) -> EscMracSettings:
    """EscMracSettings of a controller ``kind`` (pd | dither | siso | mimo) with tuned ``values``
    ({} = the shipped Sec. IV-B set of that kind): K_p, K_d as ``kp_1``, ``kp_2``, ``kd_1``, ``kd_2``
    [N/m, N s/m]; factors ``c_factor_d``, ``omega_factor_d`` on the Sec. IV-B c and ω and gains
    ``g_d`` for the loops of u_d (d = 1: j = 0..4, d = 2: j = 5..9). ``fixed`` {(name, index):
    value} holds single settings after that (e.g. {("c", 3): 0.0}). `escmrac study` tunes these
    (docs/study.md)."""
    s = settings(mimo=kind != "siso")
    if kind == "pd":
        s = replace(s, c=np.zeros(10), adapt=False)
        if values:
            s = replace(s, pd_kp=(values["kp_1"], values["kp_2"]), pd_kd=(values["kd_1"], values["kd_2"]))
    elif kind == "dither":
        s = replace(s, adapt=False)
    if kind != "pd" and values:
        s = replace(
            s,
            c=s.c * _per_direction(values, "c_factor"),
            omega=s.omega * _per_direction(values, "omega_factor"),
        )
        if kind in ("siso", "mimo"):
            s = replace(s, g=_per_direction(values, "g"))
    for (name, index), value in (fixed or {}).items():
        array = np.array(getattr(s, name), float)
        array[index] = value
        s = replace(s, **{name: tuple(array) if name.startswith("pd_") else array})
    return s


def study_settings(name: str) -> EscMracSettings:
    """EscMracSettings of the shipped study set ``name`` (:data:`STUDY_SETS`)."""
    kind, values, fixed = STUDY_SETS[name]
    return tuned_settings(kind, values, fixed)
