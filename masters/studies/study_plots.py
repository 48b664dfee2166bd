"""The study's figures: box plots of each metric per controller, Fig. 5(c) (position errors e1, e2
over time on the nominal scenario) of each controller, and MIMO's advantage over the levels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .comparison import METRICS
from .report import metric_label, level_label, advantage_rows

_DIRECTIONS = ("direction 1 (normal)", "direction 2 (parallel)")


def _plt():
    import matplotlib  # the backend is chosen before pyplot loads: files only, no display

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt  # start-up time (matplotlib)

    return plt


def _suffix(level: int, levels: list[dict]) -> str:
    return f"-level{level}" if len(levels) > 1 else ""


def _held(tuned) -> list[dict]:
    """The held-out runs that did not diverge (the table's metrics are over these too)."""
    return [r for r in tuned.runs if not r.get("diverged")]


def boxplots(results, level: int, path: Path) -> Path:
    """Per metric, the spread over the held-out runs that held (log scale: the controllers differ
    by factors); a controller's label counts its diverged runs, which the boxes leave out."""
    plt = _plt()
    here = [t for t in results if t.level == level]
    labels = [
        t.name + (f" ({len(t.runs) - len(_held(t))} div.)" if len(_held(t)) < len(t.runs) else "")
        for t in here
    ]
    fig, axes = plt.subplots(2, 4, figsize=(16, 8))
    for ax, metric in zip(axes.flat, METRICS):
        data = [[r[metric] * 1e6 for r in _held(t) if np.isfinite(r[metric])] or [np.nan] for t in here]
        ax.boxplot(data, tick_labels=labels)
        ax.set_yscale("log")
        ax.set_title(metric_label(metric) + " [µm]", fontsize=10)
        ax.tick_params(axis="x", rotation=60, labelsize=7)
        for label in ax.get_xticklabels():
            label.set_horizontalalignment("right")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.suptitle("Held-out scenarios: tracking error per controller (the runs that held)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure5c(tuned, path: Path) -> Path:
    """Fig. 5(c) of one controller: e_i = x_i − x_i* [m] on the nominal scenario."""
    plt = _plt()
    s = tuned.series
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for row, d in enumerate("12"):
        ax = axes[row]
        ax.plot(s["time"], s[f"e{d}"], "r-", lw=0.8, label=tuned.name)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.set_ylabel(f"$x_{d} - x_{d}^*$ [m]")
        ax.set_title(_DIRECTIONS[row], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Position error, {tuned.name} ({tuned.kind}), nominal scenario")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def advantage_plot(results, levels: list[dict], path: Path) -> Path | None:
    rows = advantage_rows(results)
    rows = [r for r in rows if rows and r["siso"] == rows[0]["siso"]]  # one pair across the levels
    if len(rows) < 2:
        return None
    plt = _plt()
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(8, 4.5))
    # the RMS figures are paired over the scenarios both held; the objective, which counts each
    # diverged run at the 1 m penalty, is in the table (it would flatten every other level here)
    styles = (
        ("contact_rms_1", "rs-"),
        ("contact_rms_2", "mD-"),
        ("late_rms_1", "b^:"),
        ("late_rms_2", "cv:"),
    )
    for i, (metric, style) in enumerate(styles):
        mean = np.array([r[metric] for r in rows]) * 1e6
        err = np.array([[r[metric] - r[f"{metric}_lo"], r[f"{metric}_hi"] - r[metric]] for r in rows]).T * 1e6
        ax.errorbar(x + 0.04 * (i - 1.5), mean, yerr=err, fmt=style, capsize=3, label=metric_label(metric))
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_yscale("symlog", linthresh=10.0)
    ticks = []
    for r in rows:
        pair = [t for t in results if t.level == r["level"] and t.name in (r["siso"], r["mimo"])]
        diverged = [(t.kind.upper(), len(t.runs) - len(_held(t)), len(t.runs)) for t in pair]
        notes = [f"{kind} {n}/{total} div." for kind, n, total in diverged if n]
        ticks.append("\n".join([level_label(levels[r["level"]]), *notes]))
    ax.set_xticks(x, ticks)
    ax.set_xlabel(", ".join(levels[0]))
    ax.set_ylabel("SISO − MIMO [µm] (> 0: MIMO better)")
    ax.set_title("MIMO's advantage over the tuned SISO, 95 % intervals")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(results, levels: list[dict], output: Path) -> list[Path]:
    files = []
    for level in range(len(levels)):
        files.append(boxplots(results, level, output / f"boxplots{_suffix(level, levels)}.png"))
    for t in results:
        if t.series is not None:
            files.append(figure5c(t, output / f"fig5c-{t.name}{_suffix(t.level, levels)}.png"))
    adv = advantage_plot(results, levels, output / "advantage.png")
    return files + ([adv] if adv else [])
