"""Non-finite numbers (issue 13): NaN, inf and 1e999 parameters (.ssv, -s, a connection's factor
or offset) are refused with a clear error; the Plant refuses an infinite force; a run whose
results stop being finite is a failed run naming the quantity, the time and the component, exit
1, with its samples kept. Real archives, `escmrac run` in a child process, the Plant via fmpy."""

from __future__ import annotations

import json
import math

import pytest
from cli_runs import escmrac, one_error_line, repack

from escmrac.masters.results.files import read_results

SSV = "resources/ContactEnvironment.paper-simulation.ssv"


@pytest.mark.slow
@pytest.mark.parametrize("value", ["NaN", "INF", "-INF", "1e999"])
def test_non_finite_parameter_in_a_parameter_set_is_a_problem(built_ssp, tmp_path, value):
    import zipfile

    with zipfile.ZipFile(built_ssp) as zf:
        ssv = zf.read(SSV).decode().replace('<ssv:Real value="2.0"/>', f'<ssv:Real value="{value}"/>')
    ssp = repack(built_ssp, tmp_path / "nan.ssp", replace={SSV: ssv.encode()})
    out = tmp_path / "o"
    p = escmrac("run", ssp, "-p", "paper-simulation", "-o", out, "-q")
    shown = repr(float(value))
    one_error_line(p, "ContactEnvironment", "'k_e'", f"value {shown} is not a finite number")
    assert not out.exists()
    assert escmrac("validate", ssp).returncode == 1


@pytest.mark.parametrize("value", ["inf", "nan", "1e999", "-inf"])
def test_non_finite_start_value_option_is_refused(built_ssp, tmp_path, value):
    out = tmp_path / "o"
    p = escmrac("run", built_ssp, "-s", f"ContactEnvironment.k_e={value}", "-o", out, "-q")
    one_error_line(p, "component ContactEnvironment", "k_e", "not a finite number")
    assert not out.exists()


def test_infinity_is_accepted_where_the_fmu_default_is_infinite(built_ssp, tmp_path):
    # u_max = INF is the controller's "no saturation" (its declared start value)
    p = escmrac(
        "run",
        built_ssp,
        "-s",
        "EscMracController.u_max=inf",
        "--stop-time",
        "0.01",
        "-o",
        tmp_path / "o",
        "-q",
    )
    assert p.returncode == 0, p.stderr


@pytest.mark.parametrize(
    "attribute", ['factor="NaN" offset="0.0"', 'factor="1.0" offset="INF"', 'factor="1e999" offset="0.0"']
)
def test_non_finite_connection_transformation_is_a_problem(built_ssp, tmp_path, attribute):
    old = (
        '<ssd:Connection startElement="ReferenceSignal" startConnector="r1" '
        'endElement="ReferenceModel" endConnector="r1"/>'
    )

    def edit(text):
        assert old in text
        return text.replace(old, old[:-2] + f"><ssc:LinearTransformation {attribute}/></ssd:Connection>")

    ssp = repack(built_ssp, tmp_path / "factor.ssp", edit=edit)
    one_error_line(
        escmrac("run", ssp, "-o", tmp_path / "o", "-q"),
        "ssd:Connection ReferenceSignal.r1 -> ReferenceModel.r1",
        "must be finite numbers",
    )


@pytest.mark.parametrize("force", ["u1", "u2", "fe1"])
def test_plant_refuses_an_infinite_force_with_a_log_line(built_fmus, force):
    from hardening_fmu import DISCARD, OK, RawFmu

    f = RawFmu(built_fmus["Plant"], "plant")
    try:
        assert (f.setup(), f.enter(), f.exit()) == (OK, OK, OK)
        assert f.set_real(force, math.inf) == OK
        assert f.do_step(0.0, 1e-3) == DISCARD
        assert any(f"{force} = inf is not finite" in m for m in f.logged()), f.messages
        assert f.set_real(force, 0.0) == OK  # the instance stays usable
        assert f.do_step(0.0, 1e-3) == OK
        status, x1 = f.get_real("x1")
        assert status == OK and math.isfinite(x1)
        assert f.terminate() == OK
    finally:
        f.close()


def test_a_run_whose_results_stop_being_finite_fails_and_keeps_its_samples(built_ssp, tmp_path):
    out = tmp_path / "o"  # k_e = 1e300: the contact force overflows once the tool touches
    p = escmrac(
        "run",
        built_ssp,
        "-p",
        "paper-simulation",
        "-s",
        "ContactEnvironment.k_e=1e300",
        "--algorithm",
        "jacobi",
        "--stop-time",
        "3",
        "-o",
        out,
        "-q",
    )
    err = one_error_line(p, "divergence: ", " at t = ", "kept in")
    assert "RuntimeWarning" not in err
    name = err.split("divergence: ")[1].split(" = ")[0]  # Component.variable
    t_fail = float(err.split(" at t = ")[1].split(" s")[0])
    meta = json.loads((out / "results.partial.json").read_text())
    assert meta["status"] == "failed" and name in meta["error"]
    t, cols = read_results(out / "results.partial.npz")
    assert t[-1] == pytest.approx(t_fail) and 0.5 < t_fail < 3.0
    bad = cols[name] if name in cols else None
    if bad is not None:  # the offending sample is the last one kept, the earlier ones are fine
        assert not (abs(bad[-1]) <= 1.0) and all(math.isfinite(x) for x in bad[:-1])
    assert not (out / "results.npz").exists()


def test_gauss_seidel_divergence_is_a_failed_run_too(built_ssp, tmp_path):
    p = escmrac(
        "run",
        built_ssp,
        "-p",
        "paper-simulation",
        "-s",
        "ContactEnvironment.k_e=1e300",
        "--stop-time",
        "3",
        "-o",
        tmp_path / "o",
        "-q",
    )
    one_error_line(p, "divergence: Plant.", " at t = ", "kept in")
