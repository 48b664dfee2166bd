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
    import matplotlib.pyplot as plt

    return plt


def _suffix(level: int, levels: list[dict]) -> str:
    return f"-level{level}" if len(levels) > 1 else ""


def boxplots(results, level: int, path: Path) -> Path:
    plt = _plt()
    here = [t for t in results if t.level == level]
    fig, axes = plt.subplots(2, 4, figsize=(15, 7))
    for ax, metric in zip(axes.flat, METRICS):
        data = [[r[metric] * 1e6 for r in t.runs if np.isfinite(r[metric])] for t in here]
        ax.boxplot(data, tick_labels=[t.name for t in here])
        ax.set_title(metric_label(metric) + " [µm]", fontsize=10)
        ax.tick_params(axis="x", rotation=45, labelsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Held-out scenarios: tracking error per controller")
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
    fig, ax = plt.subplots(figsize=(7, 4))
    for metric, style in (("objective", "ko-"), ("contact_rms_1", "rs--"), ("late_rms_1", "b^:")):
        mean = np.array([r[metric] for r in rows]) * 1e6
        err = np.array([[r[metric] - r[f"{metric}_lo"], r[f"{metric}_hi"] - r[metric]] for r in rows]).T * 1e6
        ax.errorbar(x, mean, yerr=err, fmt=style, capsize=3, label=metric_label(metric))
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xticks(x, [level_label(levels[r["level"]]) for r in rows])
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
