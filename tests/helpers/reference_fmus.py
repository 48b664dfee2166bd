"""The Modelica Association's Reference FMUs (../shared/reference-fmus, built, with their license)
as SSP systems, and fmusim's run of one of them: helpers of the any-FMU tests."""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
from native_helpers import run_fmusim

#: every Reference FMU, by FMI version (Clocks: FMI 3.0 scheduled execution only, refused)
FMI2 = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "VanDerPol")
FMI3 = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Roberts", "Stair", "StateSpace", "VanDerPol")


def reference_fmu(version: int, name: str) -> Path:
    """``../shared/reference-fmus/fmi<version>/<name>.fmu`` (ESCMRAC_REFERENCE_FMUS overrides the
    folder); skips where it is absent."""
    root = Path(
        os.environ.get("ESCMRAC_REFERENCE_FMUS")
        or Path(__file__).resolve().parents[3] / "shared" / "reference-fmus"
    )
    path = root / f"fmi{version}" / f"{name}.fmu"
    if not path.is_file():
        pytest.skip(f"{path} not found: ../shared/reference-fmus is only on the developers' and CI machines")
    return path


def write_ssd(
    folder: Path,
    components: dict[str, Path],
    connections=(),
    *,
    stop_time: float,
    step: float,
    start_time: float = 0.0,
    implementation: dict[str, str] | None = None,
) -> Path:
    """An SSP 1.0 system folder ``folder`` (SystemStructure.ssd, the FMUs in resources/):
    ``components`` {name: FMU}, ``connections`` [("A.y", "B.u"), ...]. The connectors of the
    connections are declared without a type (the FMUs' variables give it). ``implementation``:
    {name: "ModelExchange" | "any" | ...} (default "CoSimulation")."""
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    kinds: dict[str, dict[str, str]] = {name: {} for name in components}
    pairs = []
    for a, b in connections:
        (sc, sv), (ec, ev) = a.split(".", 1), b.split(".", 1)
        kinds[sc][sv], kinds[ec][ev] = "output", "input"
        pairs.append((sc, sv, ec, ev))
    elements = []
    for name, fmu in components.items():
        kind = quoteattr((implementation or {}).get(name, "CoSimulation"))
        shutil.copy(fmu, folder / "resources" / f"{name}.fmu")
        connectors = "".join(
            f"<ssd:Connector name={quoteattr(v)} kind={quoteattr(k)}/>" for v, k in kinds[name].items()
        )
        elements.append(
            f'<ssd:Component name="{name}" source="resources/{name}.fmu" implementation={kind}>'
            f"<ssd:Connectors>{connectors}</ssd:Connectors></ssd:Component>"
            if connectors
            else f'<ssd:Component name="{name}" source="resources/{name}.fmu" implementation={kind}/>'
        )
    links = "".join(
        f"<ssd:Connection startElement={quoteattr(sc)} startConnector={quoteattr(sv)} "
        f"endElement={quoteattr(ec)} endConnector={quoteattr(ev)}/>"
        for sc, sv, ec, ev in pairs
    )
    text = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="reference">'
        f'<ssd:System name="reference"><ssd:Elements>{"".join(elements)}</ssd:Elements>'
        + (f"<ssd:Connections>{links}</ssd:Connections>" if links else "")
        + "</ssd:System>"
        f'<ssd:DefaultExperiment startTime="{start_time!r}" stopTime="{stop_time!r}">'
        '<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
        '<osp:Algorithm xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">'
        f'<osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>'
        "</ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>"
        "</ssd:SystemStructureDescription>\n"
    )
    (folder / "SystemStructure.ssd").write_text(text, encoding="utf-8")
    return folder


def fmusim_run(
    fmu: Path,
    out: Path,
    *,
    stop_time: float,
    step: float,
    start_values=None,
    start_time=0.0,
    cvode_tolerance: float | None = None,
):
    """fmusim's co-simulation of ``fmu`` alone: {column: list of cells}, an array's cell split
    into its elements (``y`` -> ``y[1]``, ``y[2]``, ... as the master names them).

    ``cvode_tolerance``: fmusim's Model Exchange run instead, integrated by its CVode (SUNDIALS
    7.3.0, linked into fmusim; its default solver is explicit Euler at the output interval) with
    that relative tolerance. fmusim writes a row before and one after every event; only the rows
    at the communication points are kept, the last of each (the values after an event there)."""
    options = ["--start-time", repr(start_time)]
    if cvode_tolerance is not None:
        options += ["--solver", "cvode", "--tolerance", repr(cvode_tolerance)]
    for name, value in (start_values or {}).items():
        options += ["--start-value", name, str(value)]
    interface = "cs" if cvode_tolerance is None else "me"
    done = run_fmusim(fmu, options, out, stop_time=stop_time, step=step, interface=interface)
    assert done.returncode == 0, done.stdout + done.stderr
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    if cvode_tolerance is not None:
        rows = [rows[0], *_at_communication_points(rows[1:], start_time, step)]
    columns: dict[str, list[str]] = {}
    for j, name in enumerate(rows[0]):
        cells = [r[j] for r in rows[1:]]
        parts = [c.split(" ") if name != "time" else [c] for c in cells]
        width = len(parts[0])
        if width == 1 or any(c.startswith('"') for c in cells):
            columns[name] = cells
        else:
            for i in range(width):
                columns[f"{name}[{i + 1}]"] = [p[i] for p in parts]
    return columns


def assert_equal_to_fmusim(result, want, component: str, *, rtol: float, atol: float) -> int:
    """The master's ``result`` has fmusim's times and, for every numeric column of fmusim's run
    ``want`` (`fmusim_run`) that it recorded as ``component.column``, fmusim's values within
    ``rtol``/``atol``; the number of columns compared (text columns are not)."""
    np.testing.assert_allclose(result.time, as_numbers(want["time"]), rtol=0, atol=1e-12)
    compared = 0
    for column, cells in want.items():
        key = f"{component}.{column}"
        if column == "time" or key not in result.values or result.values[key].dtype.kind in "US":
            continue
        np.testing.assert_allclose(result.values[key], as_numbers(cells), rtol=rtol, atol=atol, err_msg=key)
        compared += 1
    return compared


def as_numbers(cells) -> np.ndarray:
    """fmusim's cells as numbers (Booleans print as 0/1)."""
    return np.array([float(c) for c in cells])


def _at_communication_points(rows, start: float, step: float):
    """The last row at each communication point t_0 + k h (fmusim's event rows between dropped)."""
    kept: dict[int, list[str]] = {}
    for row in rows:
        k = round((float(row[0]) - start) / step)
        if abs(float(row[0]) - (start + k * step)) <= 1e-9 * max(1.0, abs(float(row[0]))):
            kept[k] = row
    return [kept[k] for k in sorted(kept)]
