"""How the master names a variable: ``COMPONENT.VARIABLE`` (the keys of `Execution.index`, of a
run's recorded values and of the observers' arguments)."""

from __future__ import annotations

from typing import Any, Mapping


def split_name(key: str, components: Mapping[str, Any]) -> tuple[str, str]:
    """``"Comp.var[3]"`` -> ("Comp", "var[3]"). SSP allows dots in component names (``Env.A``)
    and FMI in variable names, so the component is the longest component name followed by a dot."""
    matches = [c for c in components if key.startswith(f"{c}.") and len(key) > len(c) + 1]
    if not matches:
        if "." not in key.strip("."):
            raise ValueError(f"{key!r}: expected COMPONENT.VARIABLE")
        comp = key.partition(".")[0]
        raise ValueError(f"{key!r}: no component {comp!r} (have {', '.join(components)})")
    comp = max(matches, key=len)
    return comp, key[len(comp) + 1 :]
