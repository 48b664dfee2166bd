"""The study's files: tables (CSV + Markdown) with 95 % intervals, tuned values (JSON), every run
(CSV), box plots per metric and Fig. 5(c) of each tuned controller (PNG)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

from ..results.files import atomic_write_text
from ...controllers.experiment import tuned_settings
from .comparison import METRIC_DEFINITIONS, METRICS

COLUMNS = ["objective", *METRICS]
#: Confidence level of every interval.
LEVEL = 0.95


def interval(values) -> tuple[float, float, float]:
    """(mean, low, high): the mean and its 95 % t-interval over the finite values (nan if < 2)."""
    v = np.asarray([x for x in values if math.isfinite(x)], float)
    if len(v) < 2:
        return (float(v[0]) if len(v) else math.nan), math.nan, math.nan
    mean = float(v.mean())
    half = float(stats.t.ppf(0.5 + LEVEL / 2, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    return mean, mean - half, mean + half


def tuned_summary(t) -> str:
    """The tuned values in one short line (the full arrays are in tuned.json)."""
    if not t.values:
        return "shipped Sec. IV-B set"
    v = t.values
    if t.kind == "pd":
        return f"Kp=({v['kp_1']:.3g}, {v['kp_2']:.3g}) N/m, Kd=({v['kd_1']:.3g}, {v['kd_2']:.3g}) N s/m"
    text = (
        f"c×({v['c_factor_1']:.3g}, {v['c_factor_2']:.3g}), "
        f"ω×({v['omega_factor_1']:.3g}, {v['omega_factor_2']:.3g})"
    )
    if "g_1" in v:
        text += f", g=({v['g_1']:.3g}, {v['g_2']:.3g})"
    return text


def _um(mean, lo, hi) -> str:
    if not math.isfinite(mean):
        return "–"
    if not math.isfinite(lo):
        return f"{mean * 1e6:.1f}"
    return f"{mean * 1e6:.1f} [{lo * 1e6:.1f}, {hi * 1e6:.1f}]"


def _counted(runs: list[dict], column: str) -> list[dict]:
    """The runs a column's statistics count: all for the objective (a diverged run at PENALTY),
    the runs that held for every other metric (a diverged run's errors are not a tracking figure)."""
    return runs if column == "objective" else [r for r in runs if not r["diverged"]]


def summary_rows(results) -> list[dict]:
    rows = []
    for t in results:
        row = {"level": t.level, "controller": t.name, "kind": t.kind, "tuned": tuned_summary(t)}
        row["budget_used"] = t.budget_used
        row["tuning_objective"] = t.tuning_objective
        row["diverged"] = sum(bool(r["diverged"]) for r in t.runs)
        row["scenarios"] = len(t.runs)
        for c in COLUMNS:
            row[c], row[f"{c}_lo"], row[f"{c}_hi"] = interval(r[c] for r in _counted(t.runs, c))
        rows.append(row)
    return rows


def advantage_rows(results) -> list[dict]:
    """Per level: SISO − MIMO on each held-out scenario (paired; > 0: MIMO better), mean and CI;
    the metrics over the scenarios where both held, the objective over all.

    Pairs each tuned siso controller with the tuned mimo controller of the same name with "siso"
    replaced by "mimo" (siso-tuned-pd with mimo-tuned-pd); where no name pairs, the first tuned
    controller of each kind."""
    rows = []
    for level in sorted({t.level for t in results}):
        for siso, mimo in _siso_mimo_pairs([t for t in results if t.level == level]):
            rows.append(_advantage(level, siso, mimo))
    return rows


def _siso_mimo_pairs(here: list) -> list[tuple]:
    siso = [t for t in here if t.kind == "siso" and t.values]
    mimo = {t.name: t for t in here if t.kind == "mimo" and t.values}
    pairs = [
        (s, mimo[s.name.replace("siso", "mimo")]) for s in siso if s.name.replace("siso", "mimo") in mimo
    ]
    if not pairs and siso and mimo:
        pairs = [(siso[0], next(iter(mimo.values())))]
    return pairs


def _advantage(level: int, siso, mimo) -> dict:
    row = {"level": level, "siso": siso.name, "mimo": mimo.name}
    for c in COLUMNS:
        pairs = zip(siso.runs, mimo.runs)
        diffs = [a[c] - b[c] for a, b in pairs if c == "objective" or not (a["diverged"] or b["diverged"])]
        row[c], row[f"{c}_lo"], row[f"{c}_hi"] = interval(diffs)
    return row


def _write_csv(path: Path, rows: list[dict]) -> Path:
    buf = io.StringIO()
    if rows:
        names = list(dict.fromkeys(k for row in rows for k in row))  # rows of other kinds add columns
        writer = csv.DictWriter(buf, fieldnames=names, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())
    return path


def markdown(spec, results, levels: list[dict]) -> str:
    heads = ["controller", "tuned", "runs", "objective", *(metric_label(m) for m in METRICS), "diverged"]
    lines = [f"# Study {spec.name}", ""]
    lines.append(
        f"{spec.held_out} held-out scenarios, {spec.budget} tuning runs per tuned controller (optuna TPE, "
        f"seed {spec.seed}); {spec.stop_time:g} s at {spec.step_size * 1e3:g} ms; in contact "
        f"{spec.contact[0]:g}–{spec.contact[1]:g} s, late = last {spec.late:g} s. Every figure is the "
        f"mean over the held-out scenarios with its 95 % t-interval, in µm."
    )
    summary = summary_rows(results)
    for level, overrides in enumerate(levels):
        lines += ["", f"## Level {level}: {overrides}" if overrides else "## Results", ""]
        lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        for row in (r for r in summary if r["level"] == level):
            cells = [row["controller"], row["tuned"], str(row["budget_used"])]
            cells += [_um(row[c], row[f"{c}_lo"], row[f"{c}_hi"]) for c in COLUMNS]
            cells.append(f"{row['diverged']}/{row['scenarios']}")
            lines.append("| " + " | ".join(cells) + " |")
    adv = advantage_rows(results)
    if adv:
        lines += ["", "## MIMO's advantage over SISO (SISO − MIMO, paired; > 0: MIMO better), µm", ""]
        heads = ["level", *([next(iter(levels[0]))] if levels[0] else []), "SISO − MIMO", "objective"]
        heads += [metric_label(m) for m in METRICS]
        lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        for row in adv:
            cells = [str(row["level"])]
            if levels[0]:
                cells.append(level_label(levels[row["level"]]))
            cells.append(f"{row['siso']} − {row['mimo']}")
            cells += [_um(row[c], row[f"{c}_lo"], row[f"{c}_hi"]) for c in COLUMNS]
            lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Columns: " + "; ".join(f"{metric_label(k)}: {v}" for k, v in METRIC_DEFINITIONS.items()),
        "",
    ]
    return "\n".join(lines)


def metric_label(metric: str) -> str:
    if metric == "objective":
        return "objective"
    window, stat, d = metric.split("_")
    return f"{window} {'RMS' if stat == 'rms' else 'peak'} e{d}"


def level_label(overrides: dict) -> str:
    return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in overrides.values())


def tuned_json(results) -> dict:
    out = []
    for t in results:
        s = tuned_settings(t.kind, t.values, t.fixed)
        out.append(
            {
                "level": t.level,
                "controller": t.name,
                "kind": t.kind,
                "tuned_values": t.values,
                "fixed": {f"{k}[{i}]": v for (k, i), v in t.fixed.items()},
                "tuning_objective_m": t.tuning_objective,
                "budget_used": t.budget_used,
                "settings": {
                    "mimo": bool(s.mimo),
                    "adapt": bool(s.adapt),
                    "c": np.asarray(s.c, float).tolist(),
                    "omega": np.asarray(s.omega, float).tolist(),
                    "g": np.asarray(s.g, float).tolist() if s.adapt else [0.0] * 10,
                    "pd_kp": list(s.pd_kp),
                    "pd_kd": list(s.pd_kd),
                },
            }
        )
    return {"controllers": out}


def write_all(spec, results, output: Path) -> list[Path]:
    levels = spec.levels
    files = [_write_csv(output / "table.csv", summary_rows(results))]
    md = output / "table.md"
    atomic_write_text(md, markdown(spec, results, levels))
    files.append(md)
    adv = advantage_rows(results)
    if adv:
        files.append(_write_csv(output / "advantage.csv", adv))
    runs = [{"level": t.level, "controller": t.name, **r} for t in results for r in t.runs]
    files.append(_write_csv(output / "runs.csv", runs))
    trials = [
        {"level": t.level, "controller": t.name, "trial": n, "objective": obj, **values}
        for t in results
        for n, values, obj in t.trials
    ]
    files.append(_write_csv(output / "tuning.csv", trials))
    tuned = output / "tuned.json"
    atomic_write_text(tuned, json.dumps(tuned_json(results), indent=2) + "\n")
    files.append(tuned)
    return files
