"""The units of the components' variables: SI base-unit exponents, one table for every writer.

The Python FMUs' and the native FMUs' ``UnitDefinitions``, the Modelica build's unit check and
the SSP files' ``ssc:Unit`` elements all read :data:`UNITS`; the master's unit conversion
(`escmrac.masters.structure.units`) orders exponents by :data:`BASE_UNIT_ORDER`.
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

#: FMI 2.0 / SSP BaseUnit attributes, in the standards' order.
BASE_UNIT_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: Units used by the components: name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m2": {"m": 2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.s/m2": {"kg": 1, "m": -1, "s": -1},  # plasticine ploughing damping per depth
    # ESC compensator gains g_j: units of a_j per J (m²) per second.
    "N/(m3.s)": {"kg": 1, "m": -2, "s": -3},
    "N/m3": {"kg": 1, "m": -2, "s": -2},
    "kg/(m2.s)": {"kg": 1, "m": -2, "s": -1},
}


def base_unit_attributes(name: str) -> dict[str, str]:
    """The ``BaseUnit`` element's attributes of unit ``name`` (KeyError: not in :data:`UNITS`)."""
    exps = UNITS[name]
    return {k: str(exps[k]) for k in BASE_UNIT_ORDER if k in exps}


def unit_definitions(parent: Element, names) -> Element:
    """An FMI ``UnitDefinitions`` element under ``parent``: one ``Unit`` per name, in order."""
    units = SubElement(parent, "UnitDefinitions")
    for name in names:
        SubElement(SubElement(units, "Unit", {"name": name}), "BaseUnit", base_unit_attributes(name))
    return units
