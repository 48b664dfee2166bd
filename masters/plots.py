"""Figures in the paper's style from recorded runs (matplotlib, Agg backend: files only).

* :func:`figure3` — Fig. 3: state tracking by one controller. Columns: direction 1 (normal),
  direction 2 (parallel). Rows: reference vs measured position [m], reference vs measured
  velocity [m/s], position tracking error [cm], velocity tracking error [cm/s]; a marker
  highlights the initial error value.
* :func:`figure5c` — Fig. 5(c): error between reference and measured position, MIMO ESC-MRAC
  (solid red) and SISO ESC-MRAC (dashed green) on one figure, one panel per direction.

The tracking error is defined as in Sec. IV-B, "the difference between the reference and
measured position": e_i = x_i* − x_i (and ė_i = ẋ_i* − ẋ_i). Inputs are
`escmrac.masters.execution.RunResult` objects (or anything with ``time`` and ``values``)
recording :data:`PLOT_VARIABLES`.
"""

from __future__ import annotations

import os

import numpy as np

#: The recorded variables the figures need (connector names of the port contract, DESIGN.md).
PLANT = "Plant"
REFERENCE = "ReferenceModel"
PLOT_VARIABLES = (
    [f"{PLANT}.{q}{d}" for d in "12" for q in ("x", "v")]
    + [f"{REFERENCE}.{q}{d}_ref" for d in "12" for q in ("x", "v")]
)

_DIRECTIONS = ("direction 1 (normal)", "direction 2 (parallel)")


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _series(result, name: str) -> np.ndarray:
    values = result.values if hasattr(result, "values") else result
    if name not in values:
        raise ValueError(f"the run did not record {name} (needed for the figure)")
    return np.asarray(values[name], dtype=float)


def tracking(result, plant: str = PLANT, reference: str = REFERENCE) -> dict[str, np.ndarray]:
    """{"x1", "x1_ref", "v1", ..., "e1", "de1", ...} from a recorded run (e = reference − measured)."""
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
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    root, ext = os.path.splitext(path)
    tmp = f"{root}.tmp{os.getpid()}{ext}"  # keep the extension: matplotlib picks the format from it
    try:
        fig.savefig(tmp, dpi=150)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path


def figure3(result, path, title: str = "MIMO ESC-MRAC: state tracking") -> str:
    """Write Fig. 3 for ``result`` to ``path`` (format from the extension, e.g. .png, .pdf)."""
    plt = _mpl()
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
        for row, (key, label) in enumerate(((f"e{d}", f"$x_{d}^* - x_{d}$ [cm]"),
                                            (f"de{d}", rf"$\dot x_{d}^* - \dot x_{d}$ [cm/s]")), start=2):
            ax = axes[row, col]
            ax.plot(t, 100 * s[key], "k-", lw=1)
            ax.plot(t[:1], 100 * s[key][:1], "ro", ms=5)  # the initial error value (paper: markers)
            ax.axhline(0.0, color="0.7", lw=0.5)
            ax.set_ylabel(label)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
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
        ax.set_ylabel(f"$x_{d}^* - x_{d}$ [m]")
        ax.set_title(_DIRECTIONS[row], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


__all__ = ["PLOT_VARIABLES", "figure3", "figure5c", "tracking"]
