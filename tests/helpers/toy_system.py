"""A System of the toy FMUs (tests/masters/cosim/conftest.py's ``toy_fmus``), made without an .ssd."""

from __future__ import annotations

from pathlib import Path

from escmrac.masters.structure.reader import Component, Connection, System


def system(toy_fmus, components, connections, stop=1.0, step=0.1) -> System:
    """components: [(name, "ToyClock"|"ToyGain", {params}, step_multiple)], connections: tuples."""
    comps = {
        n: Component(
            name=n,
            source=f"resources/{fmu}.fmu",
            fmu_path=toy_fmus[fmu],
            connectors={},
            parameters=dict(p),
            step_multiple=m,
        )
        for n, fmu, p, m in components
    }
    conns = [Connection(*c) for c in connections]
    return System(
        name="toy",
        source=Path("toy.ssd"),
        components=comps,
        connections=conns,
        start_time=0.0,
        stop_time=stop,
        step_size=step,
        parameter_set=None,
    )
