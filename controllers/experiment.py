"""Controller settings of the device experiment (Sec. IV-B): the paper's q, c, ω verbatim and the
shipped choices (presets ``*_EXPERIMENT``, docs/choices.md "Device experiment").

The gains g_j come from the documented grid search of `escmrac.masters.studies.experiment` (rerun it with
``python -m escmrac.masters.studies.experiment``); :data:`G_SEARCH_RESULT` is its result.
"""

from __future__ import annotations

import numpy as np

from . import presets
from .escmrac import EscMracSettings

#: Result of the search: (g for the loops of u1, g for the loops of u2) per controller.
G_SEARCH_RESULT = {"mimo": (1e4, 3e4), "siso": (1e4, 3e4)}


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
