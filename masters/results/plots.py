"""Figures in the paper's style from recorded runs (matplotlib, Agg backend: files only).

* :func:`figure3` — Fig. 3: state tracking by one controller. Columns: direction 1 (normal),
  direction 2 (parallel). Rows: reference vs measured position [m], reference vs measured
  velocity [m/s], position tracking error [m], velocity tracking error [m/s]; a red dot marks
  the initial error e(0) (legend: "initial error (t = 0)"). The title names MIMO or SISO from
  the run's ``EscMracController.mimo``.
* :func:`figure5c` — Fig. 5(c): error between reference and measured position, MIMO ESC-MRAC
  (solid red) and SISO ESC-MRAC (dashed green) on one figure, one panel per direction.
* :func:`figure5ab` — Fig. 5(a)/(b): reference signal r_i (dotted black), reference position
  x_i* (dashed blue) and measured position x_i (solid red) of one controller, per direction.
* :func:`figure_estimates` — the ten parameter estimates â_j(t) (loops of u1 and of u2).

The measured side is the component ``Plant``, ``ThrustTubeDevice`` or ``ThrustTubeAdapter``,
whichever the run recorded. A failed (diverged) run plots too: non-finite samples and samples
beyond ``PLOT_LIMIT`` are left out (matplotlib cannot scale axes to 1e307).

The tracking error is defined as in Sec. IV-B, "the difference between the reference and
measured position": e_i = x_i* − x_i (and ė_i = ẋ_i* − ẋ_i). Inputs are
`escmrac.masters.cosim.execution.RunResult` objects (or anything with ``time`` and ``values``)
recording :data:`PLOT_VARIABLES`.
"""

from __future__ import annotations

import os

import numpy as np

from ...fmus.atomic import write_atomic
from .metrics import MEASURED  # the measured side of the loop, in the order looked for

#: The recorded variables the figures need (connector names of the port contract, docs/fmus.md).
PLANT = "Plant"
REFERENCE = "ReferenceModel"
PLOT_VARIABLES = [f"{PLANT}.{q}{d}" for d in "12" for q in ("x", "v")] + [
    f"{REFERENCE}.{q}{d}_ref" for d in "12" for q in ("x", "v")
]

_DIRECTIONS = ("direction 1 (normal)", "direction 2 (parallel)")
#: Samples with a larger magnitude are not drawn (a diverged run's last samples).
PLOT_LIMIT = 1e6


def _mpl():
    import matplotlib  # start-up time (matplotlib: ~0.5 s), only when a figure is drawn

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt  # start-up time, as matplotlib

    return plt


def _series(result, name: str) -> np.ndarray:
    values = result.values if hasattr(result, "values") else result
    if name not in values:
        raise ValueError(f"the run did not record {name} (needed for the figure)")
    a = np.asarray(values[name], dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(np.abs(a) <= PLOT_LIMIT, a, np.nan)  # nan: not drawn


def measured_component(result) -> str:
    """The recorded measured side: Plant, ThrustTubeDevice or ThrustTubeAdapter."""
    values = result.values if hasattr(result, "values") else result
    for name in MEASURED:
        if f"{name}.x1" in values:
            return name
    raise ValueError(
        f"the run recorded none of {', '.join(f'{m}.x1' for m in MEASURED)} (needed for the figure)"
    )


def tracking(result, plant: str | None = None, reference: str = REFERENCE) -> dict[str, np.ndarray]:
    """{"x1", "x1_ref", "v1", ..., "e1", "de1", ...} from a recorded run (e = reference − measured)."""
    plant = plant or measured_component(result)
    out = {"time": np.asarray(result.time, dtype=float)}
    for d in "12":
        for q in ("x", "v"):
            out[f"{q}{d}"] = _series(result, f"{plant}.{q}{d}")
            out[f"{q}{d}_ref"] = _series(result, f"{reference}.{q}{d}_ref")
        out[f"e{d}"] = out[f"x{d}_ref"] - out[f"x{d}"]
        out[f"de{d}"] = out[f"v{d}_ref"] - out[f"v{d}"]
    return out


def _save(fig, path) -> str:
    path = os.fspath(path)
    ext = os.path.splitext(path)[1]  # kept by the temporary file: matplotlib picks the format from it
    try:
        write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=150), suffix=ext)
    finally:
        _mpl().close(fig)
    return path


def controller_label(result) -> str:
    """ "MIMO ESC-MRAC" or "SISO ESC-MRAC" from the run's EscMracController.mimo start value
    (the FMU's default is MIMO), or "" when the run has no such controller."""
    start = getattr(result, "metadata", {}).get("start_values", {})
    components = getattr(result, "metadata", {}).get("components", {})
    if "EscMracController.mimo" in start:
        return "MIMO ESC-MRAC" if start["EscMracController.mimo"] else "SISO ESC-MRAC"
    return "MIMO ESC-MRAC" if "EscMracController" in components else ""


def figure3(result, path, title: str | None = None) -> str:
    """Write Fig. 3 for ``result`` to ``path`` (format from the extension, e.g. .png, .pdf).

    The title names the controller the run used (:func:`controller_label`) unless given. All
    panels are in m and m/s (the errors on a scientific axis); a red dot marks each error at
    t = 0, the initial error e(0) = x*(0) − x(0) that the adaptation starts from.
    """
    plt = _mpl()
    if title is None:
        title = f"{controller_label(result) or 'closed loop'}: state tracking"
    s = tracking(result)
    t = s["time"]
    fig, axes = plt.subplots(4, 2, figsize=(10, 10), sharex=True)
    for col, d in enumerate("12"):
        ax = axes[0, col]
        ax.plot(t, s[f"x{d}_ref"], "b--", label=f"$x_{d}^*$")
        ax.plot(t, s[f"x{d}"], "r-", lw=1, label=f"$x_{d}$")
        ax.set_ylabel("position [m]")
        ax.set_title(_DIRECTIONS[col])
        ax.legend(loc="best", fontsize=8)
        ax = axes[1, col]
        ax.plot(t, s[f"v{d}_ref"], "b--", label=rf"$\dot x_{d}^*$")
        ax.plot(t, s[f"v{d}"], "r-", lw=1, label=rf"$\dot x_{d}$")
        ax.set_ylabel("velocity [m/s]")
        ax.legend(loc="best", fontsize=8)
        for row, (key, label) in enumerate(
            ((f"e{d}", f"$x_{d}^* - x_{d}$ [m]"), (f"de{d}", rf"$\dot x_{d}^* - \dot x_{d}$ [m/s]")), start=2
        ):
            ax = axes[row, col]
            ax.plot(t, s[key], "k-", lw=1, label="error")
            ax.plot(t[:1], s[key][:1], "ro", ms=5, label="initial error (t = 0)")
            ax.axhline(0.0, color="0.7", lw=0.5)
            ax.set_ylabel(label)
            ax.legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))  # one notation in every panel
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def figure5c(mimo, siso, path, title: str = "Position error: MIMO vs SISO ESC-MRAC") -> str:
    """Write Fig. 5(c): e_i = x_i* − x_i of MIMO (solid red) and SISO (dashed green) runs."""
    plt = _mpl()
    a, b = tracking(mimo), tracking(siso)
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for row, d in enumerate("12"):
        ax = axes[row]
        ax.plot(a["time"], a[f"e{d}"], "r-", lw=1, label="MIMO ESC-MRAC")
        ax.plot(b["time"], b[f"e{d}"], "g--", lw=1, label="SISO ESC-MRAC")
        ax.axhline(0.0, color="0.7", lw=0.5)
        _direction_panel(ax, row, f"$x_{d}^* - x_{d}$ [m]")
    return _finish_directions(fig, axes, title, path)


def figure5ab(result, path, title: str) -> str:
    """Write Fig. 5(a) (MIMO) or 5(b) (SISO): r_i, x_i* and x_i per direction [m]."""
    plt = _mpl()
    s = tracking(result)
    t = s["time"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for row, d in enumerate("12"):
        ax = axes[row]
        key = f"ReferenceSignal.r{d}"
        values = result.values if hasattr(result, "values") else result
        if key in values:
            ax.plot(t, _series(result, key), "k:", lw=1.2, label=f"$r_{d}$ (reference signal)")
        ax.plot(t, s[f"x{d}_ref"], "b--", lw=1, label=f"$x_{d}^*$ (reference position)")
        ax.plot(t, s[f"x{d}"], "r-", lw=0.8, label=f"$x_{d}$ (measured position)")
        _direction_panel(ax, row, "position [m]")
    return _finish_directions(fig, axes, title, path)


def _direction_panel(ax, row: int, ylabel: str) -> None:
    """One direction's panel of Fig. 5: label, title, grid, legend, one y notation."""
    ax.set_ylabel(ylabel)
    ax.set_title(_DIRECTIONS[row], fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))


def _finish_directions(fig, axes, title: str, path) -> str:
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def figure_estimates(result, path, title: str = "Parameter estimates") -> str:
    """Write the ten estimates â_j(t) (``EscMracController.a_hat[j]``): j = 0..4 (u1), 5..9 (u2)."""
    plt = _mpl()
    t = np.asarray(result.time, dtype=float)
    regressors = ("x1", "ẋ1", "z1", "x2", "ẋ2", "x2", "ẋ2", "z2", "x1", "ẋ1")
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for row, js in enumerate((range(5), range(5, 10))):
        ax = axes[row]
        for j in js:
            ax.plot(
                t,
                _series(result, f"EscMracController.a_hat[{j}]"),
                lw=1,
                label=rf"$\hat a_{j}$ ({regressors[j]})",
            )
        ax.set_ylabel(f"estimates in u{row + 1}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7, ncol=5)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


__all__ = [
    "PLOT_VARIABLES",
    "controller_label",
    "figure3",
    "figure5ab",
    "figure5c",
    "figure_estimates",
    "measured_component",
    "tracking",
]
