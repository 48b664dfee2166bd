"""The ThrustTubeDevice FMU (fmus/slaves/escmrac_thrusttube_device.py) through fmpy against the
numpy device model it wraps, stepped the same way (an independent host: no master code)."""

import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from escmrac.fmus.hil.device import DeviceParameters, ThrustTubeDevice

PORTS = ("x1", "v1", "x2", "v2", "f1", "f2")


def test_device_fmu_is_valid_and_has_the_adapters_ports(built_fmus):
    fmu = built_fmus["ThrustTubeDevice"]
    assert validate_fmu(str(fmu)) == []
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    causes = {v.name: v.causality for v in md.modelVariables}
    assert [n for n in ("u1", "u2") if causes.get(n) == "input"] == ["u1", "u2"]
    assert all(causes.get(n) == "output" for n in PORTS)


def test_device_fmu_matches_the_device_model_step_for_step(built_fmus):
    h, n = 1e-3, 400
    times = np.arange(n) * h
    u1 = 6.0 * np.sin(2 * np.pi * times)  # into the plasticine and back
    u2 = np.where(times < 0.2, 3.0, -0.5)  # breaks away, then a force below breakaway
    signal = np.array(list(zip(times, u1, u2)), dtype=[("time", float), ("u1", float), ("u2", float)])
    res = simulate_fmu(
        str(built_fmus["ThrustTubeDevice"]),
        stop_time=n * h,
        step_size=h,
        output_interval=h,
        input=signal,
        start_values={"seed": 7, "plasticine_tilt": 0.01},
    )
    from dataclasses import replace

    from escmrac.fmus.models.plasticine import PlasticineParameters

    dev = ThrustTubeDevice(replace(DeviceParameters(), plasticine=PlasticineParameters(tilt=0.01)), seed=7)
    expected = [dev.measure()]
    for k in range(n):
        dev.set_force(u1[k], u2[k])
        dev.advance(h)
        expected.append(dev.measure())
    got = np.column_stack([res[p] for p in PORTS])
    # fmpy's input is interpolated; at the communication points it equals the samples above
    np.testing.assert_allclose(got, np.array(expected)[: len(got)], rtol=1e-9, atol=1e-12)
    assert dev.contact.plastic_depth > 0
    np.testing.assert_allclose(res["groove"][-1], dev.contact.plastic_depth, rtol=1e-9)


def test_parameter_values_are_what_the_slave_reads_back_as_the_device():
    # the values a master sets for a DeviceParameters (escmrac study's runs) make the slave build
    # exactly that device: every field differs from its default, so a swapped or missed one fails
    from dataclasses import asdict

    from escmrac.fmus.models.plasticine import PlasticineParameters
    from escmrac.fmus.toolchain.native_codegen import slave_instance
    from escmrac.fmus.slaves.escmrac_thrusttube_device import parameter_values

    d, c = DeviceParameters(), PlasticineParameters()
    bump = lambda v: tuple(bump(x) for x in v) if isinstance(v, tuple) else v * 1.37 + 0.011  # noqa: E731
    fields = {k: bump(v) for k, v in asdict(d).items() if k not in ("plasticine", "travel")}
    p = DeviceParameters(
        **fields,
        travel=((-0.03, 0.025), (-0.12, 0.09)),
        plasticine=PlasticineParameters(**{k: bump(v) for k, v in asdict(c).items()}),
    )
    slave = slave_instance("ThrustTubeDevice")
    values = parameter_values(p)
    assert set(values) <= set(slave.values)
    slave.values.update(values)
    assert slave.device_parameters() == p
    assert slave.device_parameters() != d
