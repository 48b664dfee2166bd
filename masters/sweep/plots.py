"""Summary plots of a sweep's results table (results.csv).

* `plot_late_rms`: the late RMS tracking error |e| of MIMO and SISO ESC-MRAC over the material's
  stiffness k_e and damping d_e (one heat map per controller, shared log colour scale). Where
  other parameters vary too, each cell is the median over them; diverged and failed runs are left
  out (the cell says how many runs it holds).
* `plot_diverged_share`: the share of diverged runs over the ESC gain g (MIMO and SISO).

    python -m escmrac.masters.sweep.plots sweep-example/results.csv   # or escmrac sweep ... --plots
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ...fmus.atomic import write_atomic
from .runner import read_table

K_E = "ContactEnvironment.k_e"
D_E = "ContactEnvironment.d_e"
MIMO = "EscMracController.mimo"


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _mimo_label(value) -> str:
    return {True: "MIMO", False: "SISO"}.get(value, "MIMO (default)" if value in ("", None) else str(value))


def _gain_column(rows) -> str | None:
    """The column holding g: the array name `EscMracController.g` or else the first `g[j]`."""
    cols = list(rows[0]) if rows else []
    if "EscMracController.g" in cols:
        return "EscMracController.g"
    for c in cols:
        if c.startswith("EscMracController.g["):
            return c
    return None


def _scalar(v):
    return v[0] if isinstance(v, list) and v else v


def _modes(rows):
    return sorted({r.get(MIMO, "") for r in rows}, key=lambda m: (m is not True, str(m)))


def late_rms_grid(rows, metric: str = "rms_e_late"):
    """(k_e values, d_e values, {mimo: (median grid [d_e, k_e], run counts)}) of the ok runs."""
    if not rows or metric not in rows[0]:
        raise ValueError(f"the table has no column {metric!r}")
    ks = sorted({r[K_E] for r in rows if _finite(r.get(K_E))})
    ds = sorted({r[D_E] for r in rows if _finite(r.get(D_E))})
    if not ks or not ds:
        raise ValueError(f"the late-RMS plot needs {K_E} and {D_E} as columns of the table (vary them)")
    grids = {}
    for mode in _modes(rows):
        grid = np.full((len(ds), len(ks)), np.nan)
        counts = np.zeros((len(ds), len(ks)), int)
        for i, d in enumerate(ds):
            for j, k in enumerate(ks):
                vals = [
                    r[metric]
                    for r in rows
                    if r.get(K_E) == k
                    and r.get(D_E) == d
                    and r.get(MIMO, "") == mode
                    and r.get("status") == "ok"
                    and _finite(r.get(metric))
                ]
                counts[i, j] = len(vals)
                if vals:
                    grid[i, j] = float(np.median(vals))
        grids[mode] = (grid, counts)
    return ks, ds, grids


def diverged_share(rows, column: str | None = None):
    """(column, {mimo: (g values, share diverged)}) over the runs that finished (ok or diverged)."""
    column = column or _gain_column(rows)
    if column is None or column not in rows[0]:
        raise ValueError(
            "the diverged-share plot needs the gain g as a column (vary EscMracController.g "
            "or EscMracController.g[j])"
        )
    out = {}
    for mode in _modes(rows):
        finished = [
            r
            for r in rows
            if r.get(MIMO, "") == mode
            and r.get("status") in ("ok", "diverged")
            and _finite(_scalar(r.get(column)))
        ]
        gs = sorted({_scalar(r[column]) for r in finished})
        out[mode] = (
            gs,
            [
                float(np.mean([r["status"] == "diverged" for r in finished if _scalar(r[column]) == g]))
                for g in gs
            ],
        )
    return column, out


def plot_late_rms(rows, path, metric: str | None = None):
    """Heat maps of `metric` (default rms_e_late) over (k_e, d_e), one per controller (mimo)."""
    import matplotlib  # start-up time (matplotlib)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # start-up time (matplotlib)
    from matplotlib import patheffects  # start-up time (matplotlib)

    metric = metric or next(
        (c for c in rows[0] if c.startswith("rms_e_") and c.endswith("late")), "rms_e_late"
    )
    ks, ds, grids = late_rms_grid(rows, metric)
    modes = list(grids)
    finite = np.concatenate([g[np.isfinite(g)] for g, _ in grids.values()])
    if finite.size == 0:
        raise ValueError(f"no run finished ok with a finite {metric}: nothing to plot")
    vmin, vmax = float(finite.min()), float(finite.max())
    if vmax <= vmin:
        vmax = vmin * 1.01 + 1e-30
    fig, axes = plt.subplots(
        1, len(modes), figsize=(4.2 * len(modes) + 1, 3.8), squeeze=False, constrained_layout=True
    )
    norm = matplotlib.colors.LogNorm(vmin=vmin, vmax=vmax) if vmin > 0 else None
    for ax, mode in zip(axes[0], modes):
        grid, counts = grids[mode]
        im = ax.imshow(grid, origin="lower", aspect="auto", norm=norm, cmap="viridis")
        ax.set_xticks(range(len(ks)), [f"{k:g}" for k in ks])
        ax.set_yticks(range(len(ds)), [f"{d:g}" for d in ds])
        ax.set_xlabel("stiffness k_e [N/m]")
        ax.set_ylabel("damping d_e [N s/m]")
        ax.set_title(_mimo_label(mode))
        for i in range(len(ds)):
            for j in range(len(ks)):
                text = f"{grid[i, j] * 1e3:.3g} mm\n(n={counts[i, j]})" if counts[i, j] else "none ok"
                ax.text(
                    j,
                    i,
                    text,
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="w",
                    path_effects=[patheffects.withStroke(linewidth=1.5, foreground="k")],
                )
    fig.colorbar(im, ax=axes[0].tolist(), label=f"{metric} [m]")
    fig.suptitle(f"{metric}: median over other parameters, ok runs only", fontsize=9)
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=120), suffix=Path(path).suffix)
    plt.close(fig)
    return Path(path)


def plot_diverged_share(rows, path, column: str | None = None):
    """Share of diverged runs (of those that finished: ok or diverged) over the gain g."""
    import matplotlib  # start-up time (matplotlib)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # start-up time (matplotlib)

    column, shares = diverged_share(rows, column)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for (mode, (gs, share)), marker in zip(shares.items(), "os^v"):
        ax.plot(gs, np.array(share) * 100, marker=marker, label=_mimo_label(mode))
    if all(g > 0 for gs, _ in shares.values() for g in gs):
        ax.set_xscale("log")
    ax.set_ylim(-5, 105)
    ax.set_xlabel(f"{column} (ESC gain g)")
    ax.set_ylabel("diverged runs [%]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=120), suffix=Path(path).suffix)
    plt.close(fig)
    return Path(path)


def summary_plots(table, out_dir) -> list[Path]:
    """Every summary plot the table has the columns for; returns the files written."""
    rows = read_table(table)
    if not rows:
        raise ValueError(f"{table}: the results table has no rows")
    out_dir = Path(out_dir)
    written = []
    cols = set(rows[0])
    if K_E in cols and D_E in cols:
        written.append(plot_late_rms(rows, out_dir / "late_rms_mimo_siso.png"))
    if _gain_column(rows):
        written.append(plot_diverged_share(rows, out_dir / "diverged_share_over_g.png"))
    if not written:
        print(
            f"{table}: no summary plot applies (vary {K_E} and {D_E}, or EscMracController.g)",
            file=sys.stderr,
        )
    return written


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m escmrac.masters.sweep.plots", description=__doc__.split("\n")[0]
    )
    p.add_argument("table", type=Path, help="results.csv of a sweep")
    p.add_argument("--output", type=Path, help="directory for the PNGs (default: the table's)")
    args = p.parse_args(argv)
    try:
        for path in summary_plots(args.table, args.output or args.table.parent):
            print(path)
    except (ValueError, OSError) as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
