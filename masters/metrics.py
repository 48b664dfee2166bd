"""Tracking metrics of a run: the figures the tests, sweeps and notes quote.

Position error e_i = x_i − x_i* per direction; "|e|" is the Euclidean norm over both directions.
"""

from __future__ import annotations

import numpy as np


def position_errors(state, ref_state) -> np.ndarray:
    """(N, 2) position errors [e1, e2] in m from (N, 4) states."""
    d = np.asarray(state) - np.asarray(ref_state)
    return d[:, [0, 2]]


def peak_error(time, errors, start: float = 0.0) -> float:
    """max_t |e(t)| (norm over directions) for t ≥ start [m]."""
    sel = np.asarray(time) >= start
    return float(np.max(np.linalg.norm(errors[sel], axis=1)))


def rms_error(time, errors, start: float = 0.0, stop: float = np.inf) -> float:
    """sqrt(mean_t |e(t)|²) over start ≤ t ≤ stop [m]."""
    t = np.asarray(time)
    sel = (t >= start) & (t <= stop)
    return float(np.sqrt(np.mean(np.sum(errors[sel] ** 2, axis=1))))


def summary(time, state, ref_state, last: float = 5.0) -> dict:
    e = position_errors(state, ref_state)
    t_end = float(time[-1])
    return {
        "peak_error": peak_error(time, e),
        "rms_error_last": rms_error(time, e, start=t_end - last),
        "rms_error_last_1": rms_error(time, e[:, [0]], start=t_end - last),
        "rms_error_last_2": rms_error(time, e[:, [1]], start=t_end - last),
    }
