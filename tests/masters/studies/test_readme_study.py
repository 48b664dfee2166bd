"""The README's two study tables rerun: `escmrac study examples/study_device.toml` and
`examples/study_coupling.toml` on the native FMUs (the default engine), every figure the README
prints compared with what the study writes, to the README's rounding.

The figures are read from README.md itself (the "Results of the experiment" section), so the
test fails when either the code or the document drifts; the measured side is the study's own
table.csv and advantage.csv (metres), converted here."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest

from escmrac.masters.studies.study import run_study
from escmrac.masters.studies.study_spec import load_study_spec

ROOT = Path(__file__).resolve().parents[3]
CELL = re.compile(r"^(-?[\d.]+(?:e-?\d+)?)(?: \[(-?[\d.]+), (-?[\d.]+)\])?(?: \(penalties\))?$")


def _section() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return text.split("## Results of the experiment", 1)[1].split("\n## ", 1)[0]


def _tables() -> list[list[list[str]]]:
    """Every Markdown table of the section: rows of cells (header first, the --- row dropped)."""
    tables, rows = [], []
    for line in _section().splitlines() + [""]:
        if line.startswith("|"):
            cells = [
                c.strip().replace("−", "-").replace("**", "") for c in line.strip().strip("|").split("|")
            ]
            if not set("".join(cells)) <= set("-"):
                rows.append(cells)
        elif rows:
            tables.append(rows)
            rows = []
    return tables


def _column(header: str) -> str:
    """README column -> the study's metric key (``contact RMS e1`` -> ``contact_rms_1``)."""
    if header == "objective":
        return "objective"
    m = re.fullmatch(r"(contact|late) (RMS|peak) e(\d)", header)
    assert m, f"unknown README column {header!r}"
    return f"{m.group(1)}_{m.group(2).lower()}_{m.group(3)}"


def _resolution(number: str) -> float:
    """The last printed digit's value: 627 -> 1, 44.6 -> 0.1, 1.3e5 -> 1e4."""
    mantissa, _, exponent = number.partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def _check(cell: str, row: dict, key: str, where: str) -> int:
    """The printed mean [lo, hi] (µm) against the study's row (m); returns the figures checked."""
    m = CELL.match(cell)
    assert m, f"{where}: cannot read {cell!r}"
    checked = 0
    for printed, suffix in zip(m.groups(), ("", "_lo", "_hi")):
        if printed is None:
            continue
        measured = float(row[key + suffix]) * 1e6
        tolerance = 0.5 * _resolution(printed) * (1 + 1e-6) + 1e-9
        assert abs(measured - float(printed)) <= tolerance, (
            f"{where} {key}{suffix}: README {printed}, the study {measured:.4g} µm"
        )
        checked += 1
    return checked


def _study(spec_name: str, tmp_path) -> Path:
    spec = load_study_spec(ROOT / "examples" / spec_name)
    assert spec.engine == "native"
    output, _, _ = run_study(spec, tmp_path / spec.name, workers=2)
    return output


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.long
@pytest.mark.slow
def test_readme_device_study_table_is_what_the_study_writes(tmp_path):
    output = _study("study_device.toml", tmp_path)
    table = {r["controller"]: r for r in _rows(output / "table.csv")}
    readme = next(t for t in _tables() if t[0][0] == "controller")
    header, checked = readme[0], 0
    for cells in readme[1:]:
        name = re.match(r"[\w-]+", cells[0]).group(0)
        row = table[name]
        for head, cell in zip(header[1:], cells[1:]):
            if head == "diverged":
                assert cell == f"{row['diverged']}/{row['scenarios']}", (name, cell)
            else:
                checked += _check(cell, row, _column(head), name)
    assert len(readme) - 1 == len(table) and checked > 150
    # the tuned PD the README (and examples/study_coupling.toml) states
    pd = next(
        c for c in json.loads((output / "tuned.json").read_text())["controllers"] if c["controller"] == "pd"
    )
    kp = re.search(r"K_p = \(([\d.e]+), ([\d.e]+)\) N/m, K_d = \(([\d.]+), ([\d.]+)\)", _section())
    for printed, key in zip(kp.groups(), ("kp_1", "kp_2", "kd_1", "kd_2")):
        assert pd["tuned_values"][key] == pytest.approx(float(printed), rel=5e-3), key


@pytest.mark.long
@pytest.mark.slow
def test_readme_coupling_study_table_is_what_the_study_writes(tmp_path):
    output = _study("study_coupling.toml", tmp_path)
    advantage = _rows(output / "advantage.csv")
    diverged = {(r["level"], r["controller"]): r["diverged"] for r in _rows(output / "table.csv")}
    readme = next(t for t in _tables() if t[0][0].startswith("coupling"))
    header, checked = readme[0], 0
    assert len(readme) - 1 == len(advantage) == 4
    for level, (cells, row) in enumerate(zip(readme[1:], advantage)):
        assert row["level"] == str(level) and (row["siso"], row["mimo"]) == ("siso", "mimo")
        for head, cell in zip(header[1:], cells[1:]):
            if head.startswith("diverged"):
                assert cell == f"{diverged[(str(level), 'siso')]}, {diverged[(str(level), 'mimo')]} /20"
            elif cell == "MIMO diverged":  # the paired objective carries MIMO's penalties
                assert int(diverged[(str(level), "mimo")]) > 0 and float(row["objective"]) < -0.1
            else:
                checked += _check(cell, row, _column(head), f"level {level}")
    assert checked > 50
