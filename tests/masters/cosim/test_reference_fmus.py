"""The Modelica Association's Reference FMUs (FMI 2.0 and 3.0) in the master, as a user brings them.

Each one but Clocks runs as the component of an SSP system and must give fmusim's co-simulation
of the same FMU (fmusim: the Reference FMUs' own C host, an independent implementation). Systems
connect them to each other, so every FMI 3.0 type travels between FMUs: two Feedthrough FMUs in a
chain (the second's outputs are the first's inputs, every type: Float32, Float64, Int8 ... UInt64,
Boolean, String, Binary, Enumeration), and two StateSpace FMUs connected by their array
variables (``y`` -> ``u``, three elements), checked against fmpy driving the second one itself.
The numeric types go through the compiled kernel (bit-identical to the Python loop); Clocks is
refused naming its clocked variable. The tests skip with the reason where ../shared is absent.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_fmus import (
    FMI2,
    FMI3,
    assert_equal_to_fmusim,
    fmusim_run,
    reference_fmu,
    write_ssd,
)

from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.results.files import read_results, write_results
from escmrac.masters.structure import reader

#: the Reference FMUs' runs: (start time, stop time, communication step); Roberts starts where
#: its DefaultExperiment does (its equations are singular at t = 0)
#: Roberts' own solver (fixed internal step 1e-3 up to the communication point) answers the 1-ulp
#: differences of the communication points (t_k = t_0 + k h here, fmusim's 0.04001 where
#: t_0 + 4 h is 0.040010000000000004, as doStep's currentCommunicationPoint) with up to 4e-8
#: (absolute, y of order 1) at 12 of 401 points; every other FMU agrees to 1e-12
ATOL = {"Roberts": 5e-8}
RUNS = {"BouncingBall": (0.0, 3.0, 0.01), "VanDerPol": (0.0, 20.0, 0.05), "Roberts": (1e-5, 1e-5 + 4.0, 0.01)}

#: Feedthrough's variables by type: the input its output copies, and a value to set on it
VALUES = {
    "Float32_continuous": 1.25,  # exactly a float32
    "Float64_continuous": -2.125,
    "Float64_discrete": 3.5,
    "Int8": -7,
    "UInt8": 200,
    "Int16": -300,
    "UInt16": 60000,
    "Int32": -70000,
    "UInt32": 4000000000,
    "Int64": -(2**40) - 3,
    "UInt64": 2**50 + 1,
    "Boolean": 1,
    "Enumeration": 2,
}
TEXT_VALUES = {"String": "héllo wörld", "Binary": "0102ff"}


def _run(version: int, name: str, tmp_path, **kw):
    fmu = reference_fmu(version, name)
    start, stop, step = RUNS.get(name, (0.0, 2.0, 0.01))
    folder = write_ssd(tmp_path / "system", {name: fmu}, start_time=start, stop_time=stop, step=step)
    return fmu, (start, stop, step), run_ssp(folder, loop="kernel", **kw)


def _equal_to_fmusim(version: int, name: str, tmp_path, start_values=None):
    fmu, (start, stop, step), result = _run(version, name, tmp_path, start_values=start_values)
    want = fmusim_run(
        fmu,
        tmp_path / "fmusim.csv",
        start_time=start,
        stop_time=stop,
        step=step,
        start_values={k.split(".", 1)[1]: v for k, v in (start_values or {}).items()},
    )
    assert result.complete, result.metadata["error"]
    # the text columns: compared in the Feedthrough tests
    compared = assert_equal_to_fmusim(result, want, name, rtol=1e-12, atol=ATOL.get(name, 1e-12))
    assert compared >= 1, (list(want), list(result.values))
    return result


@pytest.mark.parametrize("name", FMI3)
def test_every_fmi3_reference_fmu_equals_fmusim(name, tmp_path):
    _equal_to_fmusim(3, name, tmp_path)


@pytest.mark.parametrize("name", FMI2)
def test_every_fmi2_reference_fmu_equals_fmusim(name, tmp_path):
    _equal_to_fmusim(2, name, tmp_path)


def test_feedthrough_with_every_type_set_equals_fmusim(tmp_path):
    """Start values of every numeric type reach the FMU and come back out as fmusim shows them."""
    starts = {f"Feedthrough.{t}_input": v for t, v in VALUES.items() if t != "Enumeration"}
    result = _equal_to_fmusim(3, "Feedthrough", tmp_path, start_values=starts)
    assert result.values["Feedthrough.UInt32_output"][-1] == 4000000000
    assert result.values["Feedthrough.Int64_output"][-1] == -(2**40) - 3


def test_statespace_records_one_column_per_element(tmp_path):
    _, _, result = _run(3, "StateSpace", tmp_path)
    assert [k for k in result.values] == ["StateSpace.y[1]", "StateSpace.y[2]", "StateSpace.y[3]"]
    # u = [1, 2, 3] and A, B, C, D identities: y = x + u with x' = x + u, so y_i(t) = i y_1(t)
    y = np.array([result.values[f"StateSpace.y[{i}]"] for i in (1, 2, 3)])
    np.testing.assert_allclose(y[1], 2 * y[0], rtol=1e-13)
    np.testing.assert_allclose(y[2], 3 * y[0], rtol=1e-13)
    paths = write_results(result, str(tmp_path / "out"), formats=("npz", "csv"))
    for fmt in ("npz", "csv"):
        _, cols = read_results(paths[fmt])
        assert list(cols) == list(result.values)
        assert np.array_equal(cols["StateSpace.y[2]"], result.values["StateSpace.y[2]"])


def _feedthrough_chain(tmp_path, types, first: int = 3, **kw):
    """Feedthrough A (FMI ``first``.0) -> Feedthrough B (FMI 3.0), every ``types`` output to its input."""
    folder = write_ssd(
        tmp_path / "chain",
        {"A": reference_fmu(first, "Feedthrough"), "B": reference_fmu(3, "Feedthrough")},
        [(f"A.{t}_output", f"B.{t}_input") for t in types],
        stop_time=0.5,
        step=0.1,
    )
    starts = {f"A.{t}_input": v for t, v in {**VALUES, **TEXT_VALUES}.items() if t in types}
    return run_ssp(folder, start_values=starts, record=[f"B.{t}_output" for t in types], **kw)


def test_every_type_travels_between_two_feedthroughs(tmp_path):
    """A's inputs are set; B's inputs are A's outputs; B's outputs must be the values set, each
    in its type (the Int64/UInt64 values are exact below 2**53), String and Binary included."""
    types = [*VALUES, *TEXT_VALUES]
    result = _feedthrough_chain(tmp_path, types)
    assert result.complete, result.metadata["error"]
    assert result.metadata["loop"] == "python"  # String and Binary: the Python path of the loop
    for t, v in VALUES.items():
        assert result.values[f"B.{t}_output"].tolist() == [float(v)] * 6, t
    assert result.values["B.String_output"].tolist() == ["héllo wörld"] * 6
    assert result.values["B.Binary_output"].tolist() == ["0102ff"] * 6  # recorded as hex
    paths = write_results(result, str(tmp_path / "out"), formats=("npz", "csv"))
    for fmt in ("npz", "csv"):
        _, cols = read_results(paths[fmt])
        assert cols["B.Binary_output"].tolist() == ["0102ff"] * 6, fmt
        assert cols["B.String_output"].tolist() == ["héllo wörld"] * 6, fmt
        assert cols["B.UInt32_output"].tolist() == [4e9] * 6, fmt


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_numeric_types_travel_through_the_kernel_as_in_python(tmp_path, algorithm):
    types = list(VALUES)
    kernel = _feedthrough_chain(tmp_path / "k", types, loop="kernel", algorithm=algorithm)
    python = _feedthrough_chain(tmp_path / "p", types, loop="python", algorithm=algorithm)
    assert kernel.metadata["loop"] == "kernel" and python.metadata["loop"] == "python"
    for t, v in VALUES.items():
        key = f"B.{t}_output"
        assert np.array_equal(kernel.values[key], python.values[key]), key
        assert kernel.values[key][-1] == float(v), key


def test_an_fmi2_feedthrough_feeds_an_fmi3_one(tmp_path):
    """FMI 2.0's Real, Integer, Boolean, String and Enumeration into their FMI 3.0 twins."""
    types = ["Float64_continuous", "Float64_discrete", "Int32", "Boolean", "Enumeration", "String"]
    result = _feedthrough_chain(tmp_path, types, first=2)
    assert result.complete, result.metadata["error"]
    for t in types[:-1]:
        assert result.values[f"B.{t}_output"].tolist() == [float(VALUES[t])] * 6, t
    assert result.values["B.String_output"].tolist() == ["héllo wörld"] * 6


def _statespace_reference(fmu, u_of_step, n_steps: int, h: float) -> np.ndarray:
    """fmpy drives StateSpace alone: u set to u_of_step(k) before step k; y after each step."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(fmu)
    s = FMU3Slave(
        guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="r"
    )
    s.instantiate()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    rows = [s.getFloat64([vr["y"]], 3)]
    for k in range(n_steps):
        s.setFloat64([vr["u"]], list(u_of_step(k)))
        s.doStep(k * h, h)
        rows.append(s.getFloat64([vr["y"]], 3))
    s.terminate()
    s.freeInstance()
    return np.array(rows)


def test_arrays_connect_whole_between_two_statespaces(tmp_path):
    """S1.y -> S2.u (3 elements each). y has direct feedthrough (no dependencies listed), so S1
    steps first and S2's u over [t_k, t_k+1) is S1's y at t_k+1, as in fmpy's own run of S2."""
    fmu = reference_fmu(3, "StateSpace")
    h, n = 0.1, 20
    folder = write_ssd(tmp_path / "ss", {"S1": fmu, "S2": fmu}, [("S1.y", "S2.u")], stop_time=n * h, step=h)
    runs = {}
    for loop in ("kernel", "python"):
        result = run_ssp(folder, loop=loop)
        assert result.metadata["loop"] == loop
        y1 = np.array([result.values[f"S1.y[{i}]"] for i in (1, 2, 3)]).T
        y2 = np.array([result.values[f"S2.y[{i}]"] for i in (1, 2, 3)]).T
        want = _statespace_reference(fmu, lambda k: y1[k + 1], n, h)
        np.testing.assert_allclose(y2[1:], want[1:], rtol=1e-14, atol=0)
        assert np.all(y2[-1] > y1[-1])  # S2 integrates S1's growing output: not a copy of it
        runs[loop] = result
    assert all(np.array_equal(runs["kernel"][k], runs["python"][k]) for k in runs["kernel"].values)


def test_arrays_of_other_dimensions_are_refused(tmp_path):
    ss, ft = reference_fmu(3, "StateSpace"), reference_fmu(3, "Feedthrough")
    folder = write_ssd(
        tmp_path / "ss", {"S": ss, "F": ft}, [("S.y", "F.Float64_continuous_input")], stop_time=1.0, step=0.1
    )
    with pytest.raises(
        ValueError, match=r"S\.y -> F\.Float64_continuous_input: dimensions \[3\] -> \[\] differ"
    ):
        run_ssp(folder)


def test_structural_parameters_are_refused(tmp_path):
    _, _, result = _run(3, "StateSpace", tmp_path)  # the folder exists now
    with pytest.raises(ValueError, match="m is a structural parameter"):
        run_ssp(tmp_path / "system", start_values={"StateSpace.m": 2})


def test_clocks_is_refused_naming_its_clocked_variable(tmp_path):
    fmu = reference_fmu(3, "Clocks")
    folder = write_ssd(tmp_path / "clocks", {"Clocks": fmu}, stop_time=1.0, step=0.1)
    with reader.open_system(folder) as system:
        problems = reader.check_system(system)
    assert any("Clock variable 'inClock1'" in p and "not supported" in p for p in problems), problems
    with pytest.raises(ValueError, match="Clock variable 'inClock1'"):
        run_ssp(folder)
