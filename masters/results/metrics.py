"""Tracking metrics of a run: the figures the tests, sweeps and notes quote.

Position error e_i = x_i − x_i* per direction; "|e|" is the Euclidean norm of the error vector
[e1, e2] (both directions at once), so "peak |e|" is max_t sqrt(e1² + e2²), not the larger of the
two peaks. :data:`DEFINITIONS` says so wherever the figures are printed or stored.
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


#: What each key of :func:`summary` means (printed with the figures, stored in results.json).
DEFINITIONS = {
    "peak_error": "peak |e| [m], |e| = norm of the error vector [e1, e2] = sqrt(e1^2 + e2^2)",
    "rms_error_last": "RMS of |e| over the last {last:g} s [m]",
    "rms_error_last_1": "RMS of e1 (direction 1, normal) over the last {last:g} s [m]",
    "rms_error_last_2": "RMS of e2 (direction 2, parallel) over the last {last:g} s [m]",
}

_LABELS = {
    "peak_error": "peak |e|",
    "rms_error_last": "RMS |e| last {last:g} s",
    "rms_error_last_1": "RMS e1 last {last:g} s",
    "rms_error_last_2": "RMS e2 last {last:g} s",
}


#: The late window [s] of the RMS figures (the last 5 s of a run, as in the README's table).
LAST = 5.0


def window(time, last: float = LAST) -> float:
    """The late window a run of these sample times has: ``last``, or the whole run if it is shorter."""
    return min(last, float(time[-1]) - float(time[0]))


def summary(time, state, ref_state, last: float = LAST) -> dict:
    e = position_errors(state, ref_state)
    t_end = float(time[-1])
    return {
        "peak_error": peak_error(time, e),
        "rms_error_last": rms_error(time, e, start=t_end - last),
        "rms_error_last_1": rms_error(time, e[:, [0]], start=t_end - last),
        "rms_error_last_2": rms_error(time, e[:, [1]], start=t_end - last),
    }


#: The components whose x1, v1, x2, v2 are the measured state, in the order looked for: the
#: simulated plant, the device model, the HIL adapter (the device's sensors).
MEASURED = ("Plant", "ThrustTubeDevice", "ThrustTubeAdapter")


def run_summary(result, last: float = LAST, plant: str | None = None, reference: str = "ReferenceModel"):
    """:func:`summary` of a recorded run, or None when it did not record the measured states
    (of ``plant``; default: the first of `MEASURED` recorded) and the ReferenceModel's."""
    plant = plant or next((m for m in MEASURED if f"{m}.x1" in result.values), None)
    if plant is None:
        return None
    names = [
        f"{c}.{q}{d}{suffix}"
        for c, suffix in ((plant, ""), (reference, "_ref"))
        for d in "12"
        for q in ("x", "v")
    ]
    if not all(n in result.values for n in names) or len(result.time) == 0:
        return None
    cols = [np.asarray(result.values[n], dtype=float) for n in names]
    return summary(result.time, np.column_stack(cols[:4]), np.column_stack(cols[4:]), last=last)


def metrics_record(summ: dict, last: float = LAST) -> dict:
    """The results.json entry: {"values": summ [m], "definitions": {key: meaning}}."""
    return {"values": dict(summ), "definitions": {k: DEFINITIONS[k].format(last=last) for k in summ}}


def format_summary(summ: dict, last: float = LAST) -> str:
    """One line of the figures in mm, saying what |e| is."""
    figures = ", ".join(f"{_LABELS[k].format(last=last)} {v * 1e3:.4f} mm" for k, v in summ.items())
    return f"{figures} (|e| = norm of the error vector [e1, e2])"
