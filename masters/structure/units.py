"""Units of SSP (``ssc:Unit``/``ssc:BaseUnit``) and FMI 2.0 (``UnitDefinitions``), and the conversion
between them.

A unit is the SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) with a ``factor`` and
``offset`` such that, as in FMI 2.0 and SSP 1.0,

    value_in_SI = factor · value_in_unit + offset.

Two units are *convertible* when their exponents agree. A value v_s in unit S becomes, in unit E,

    v_e = (f_S / f_E) · v_s + (o_S − o_E) / f_E,

and SSP applies a connection's ``LinearTransformation`` after this conversion
(``ssc:LinearTransformation`` documentation): end = F · v_e + O. :func:`compose` folds both into
one affine map ``end = factor · start + offset``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...fmus.models.units import BASE_UNIT_ORDER

EXPONENTS = BASE_UNIT_ORDER  # SI base units, in SSP's and FMI's order


@dataclass(frozen=True)
class Unit:
    name: str
    exponents: tuple[int, ...] = (0,) * len(EXPONENTS)
    factor: float = 1.0
    offset: float = 0.0

    def dimension(self) -> str:
        """A readable form of the exponents, e.g. ``m.s-1`` (``1`` when dimensionless)."""
        parts = [f"{k}{'' if e == 1 else e}" for k, e in zip(EXPONENTS, self.exponents) if e]
        return ".".join(parts) or "1"

    def same_as(self, other: "Unit") -> bool:
        """The same physical unit, whatever the names (exponents, factor and offset agree)."""
        return (
            self.exponents == other.exponents
            and _close(self.factor, other.factor)
            and _close(self.offset, other.offset)
        )


def _close(a: float, b: float) -> bool:
    return a == b or abs(a - b) <= 1e-12 * max(abs(a), abs(b))


def unit_from_attributes(name: str, attrib) -> Unit:
    """A :class:`Unit` from the attributes of an ``ssc:BaseUnit`` (or FMI ``BaseUnit``) element."""
    exps = tuple(int(attrib.get(k, 0)) for k in EXPONENTS)
    return Unit(name, exps, float(attrib.get("factor", 1.0)), float(attrib.get("offset", 0.0)))


def unit_from_fmpy(unit) -> Unit | None:
    """A :class:`Unit` from an fmpy ``Unit`` of a modelDescription (None without a BaseUnit)."""
    base = getattr(unit, "baseUnit", None)
    if base is None:
        return None
    exps = tuple(int(getattr(base, k, 0) or 0) for k in EXPONENTS)
    return Unit(unit.name, exps, float(base.factor), float(base.offset))


def conversion(start: Unit, end: Unit) -> tuple[float, float]:
    """(factor, offset) taking a value in ``start`` to ``end``; ValueError if not convertible."""
    if start.exponents != end.exponents:
        raise ValueError(
            f"units {start.name!r} ({start.dimension()}) and {end.name!r} ({end.dimension()}) "
            "are not convertible"
        )
    if start.same_as(end):
        return 1.0, 0.0
    return start.factor / end.factor, (start.offset - end.offset) / end.factor


def compose(unit_factor: float, unit_offset: float, factor: float, offset: float) -> tuple[float, float]:
    """One affine map for unit conversion followed by ``end = factor · v + offset``."""
    if unit_factor == 1.0 and unit_offset == 0.0:
        return factor, offset  # keep the user's numbers bit for bit
    return factor * unit_factor, factor * unit_offset + offset
