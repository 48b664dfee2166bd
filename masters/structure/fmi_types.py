"""The one table of FMI variable types: name, FMI get/set functions, C and numpy types, SSP
connector type, and how the master carries a value of it.

The master and the SSP files use FMI 2.0's names for the types FMI 2.0 has (an FMI 3.0
Float64 is a ``Real``, an Int32 an ``Integer``; Boolean and String keep theirs), so the SSP 1.0
connector types (``ssc:Real``/``Integer``/``Boolean``/``String``) read as they always did; the
other FMI 3.0 types keep their own names (``Float32``, ``Int8`` ... ``UInt64``, ``Binary``,
``Enumeration``). SSP 2.0 names its connector types as FMI 3.0 does (``ssc:Float64``,
``ssc:Int32``, ...; the ``ssp2`` column), and keeps 1.0's ``ssc:Real``/``ssc:Integer``:
:func:`ssp_connector_types` maps either version's elements to the master's names.
Every numeric type travels in the master's one float64 value array (exact for
every Float32 and every integer up to 2**53 in magnitude: an Int64/UInt64 beyond that is rounded
to the nearest float64 on its way), so the compiled kernel moves them without Python; String and
Binary values travel as bytes on the Python path of the same loop, and Binary is recorded as
its hex text. ``Clock`` has no row: a clocked FMU is refused (:func:`clocked_variables`).
"""

from __future__ import annotations

import copy
import ctypes
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FmiType:
    """One FMI variable type as the master handles it (see the module docstring)."""

    name: str  #: the master's name ("Real" for Float64, "Integer" for Int32, else FMI 3.0's)
    fmi3: str  #: FMI 3.0 type name (the suffix of fmi3Get<X>/fmi3Set<X>)
    fmi2: str | None  #: FMI 2.0 function suffix (fmi2Get<X>), None: no FMI 2.0 twin
    ctype3: type  #: the C type of one FMI 3.0 value
    kernel: int  #: kernel.c's kind code (KIND_*), -1: the Python path (text types)
    ssp2: str  #: the SSP 2.0 connector type element (ssc:<ssp2>)
    text: bool = False  #: String/Binary: bytes, not numbers

    @property
    def dtype(self) -> np.dtype:
        """The numpy dtype of a buffer of FMI 3.0 values."""
        return np.dtype(self.ctype3)

    @property
    def floating(self) -> bool:
        return self.fmi3 in ("Float32", "Float64")


# kernel.c's kinds (its KIND_* enum, same order)
(
    KIND_FMI2_INT,
    KIND_FLOAT64,
    KIND_FLOAT32,
    KIND_INT8,
    KIND_UINT8,
    KIND_INT16,
    KIND_UINT16,
    KIND_INT32,
    KIND_UINT32,
    KIND_INT64,
    KIND_UINT64,
    KIND_BOOL,
) = range(12)

_c = ctypes
TYPES: dict[str, FmiType] = {
    t.name: t
    for t in (
        FmiType("Real", "Float64", "Real", _c.c_double, KIND_FLOAT64, "Float64"),
        FmiType("Float32", "Float32", None, _c.c_float, KIND_FLOAT32, "Float32"),
        FmiType("Int8", "Int8", None, _c.c_int8, KIND_INT8, "Int8"),
        FmiType("UInt8", "UInt8", None, _c.c_uint8, KIND_UINT8, "UInt8"),
        FmiType("Int16", "Int16", None, _c.c_int16, KIND_INT16, "Int16"),
        FmiType("UInt16", "UInt16", None, _c.c_uint16, KIND_UINT16, "UInt16"),
        FmiType("Integer", "Int32", "Integer", _c.c_int32, KIND_INT32, "Int32"),
        FmiType("UInt32", "UInt32", None, _c.c_uint32, KIND_UINT32, "UInt32"),
        FmiType("Int64", "Int64", None, _c.c_int64, KIND_INT64, "Int64"),
        FmiType("UInt64", "UInt64", None, _c.c_uint64, KIND_UINT64, "UInt64"),
        # FMI 3.0 Enumerations are read and set as Int64 (FMI 3.0 §2.2.6.1), FMI 2.0's as Integer
        FmiType("Enumeration", "Int64", "Integer", _c.c_int64, KIND_INT64, "Enumeration"),
        FmiType("Boolean", "Boolean", "Boolean", _c.c_bool, KIND_BOOL, "Boolean"),
        FmiType("String", "String", "String", _c.c_char_p, -1, "String", text=True),
        FmiType("Binary", "Binary", None, _c.c_void_p, -1, "Binary", text=True),
    )
}

#: FMI 3.0 type name -> the master's name (Enumeration reads as itself, not as its Int64 access)
FMI3_TYPES = {t.fmi3: t.name for t in TYPES.values() if t.name != "Enumeration"}
FMI3_TYPES["Enumeration"] = "Enumeration"

#: types recorded as numbers / as text (Binary as hex)
NUMERIC = tuple(n for n, t in TYPES.items() if not t.text)
TEXT = tuple(n for n, t in TYPES.items() if t.text)


#: SSP 1.0 connector type elements (ssc:<X>) -> the master's name (1.0 has FMI 2.0's types only)
SSP1_CONNECTOR_TYPES = {n: n for n in ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")}
#: SSP 2.0's: each row's ssc:<ssp2> element, and 1.0's ssc:Real and ssc:Integer, which 2.0 keeps
#: (the same IEEE double and 32-bit integer as Float64 and Int32). ssc:Clock has no entry.
SSP2_CONNECTOR_TYPES = {**{t.ssp2: t.name for t in TYPES.values()}, "Real": "Real", "Integer": "Integer"}
#: the master's types an SSP 1.0 file can declare; any other needs SSP 2.0
SSP1_TYPES = tuple(SSP1_CONNECTOR_TYPES)


def ssp_connector_types(version: str) -> dict[str, str]:
    """The connector type elements of SSP ``version`` ("1.0" or "2.0") -> the master's names."""
    return SSP2_CONNECTOR_TYPES if version == "2.0" else SSP1_CONNECTOR_TYPES


def ssp_type_element(name: str, version: str) -> str:
    """The ``ssc:`` element naming the master's type ``name`` in an SSP ``version`` file: 1.0's
    own names in 1.0 (ValueError for a type 1.0 lacks), the FMI 3.0 names (ssc:Float64, ssc:Int32,
    ...) in 2.0."""
    if version == "2.0":
        return fmi_type(name).ssp2
    if name not in SSP1_CONNECTOR_TYPES:
        raise ValueError(f"{name} connectors need SSP 2.0 (SSP 1.0 has {', '.join(SSP1_TYPES)})")
    return name


def fmi_type(name: str) -> FmiType:
    """The row of type ``name`` (the master's name); ValueError naming what is supported."""
    t = TYPES.get(name)
    if t is None:
        raise ValueError(f"type {name} is not supported (the master transfers {', '.join(TYPES)})")
    return t


def getter(name: str, fmi_version: int) -> str:
    """The FMI function reading type ``name``: fmi3Get<X> or fmi2Get<X>."""
    t = fmi_type(name)
    return f"fmi3Get{t.fmi3}" if fmi_version == 3 else f"fmi2Get{_fmi2(t)}"


def setter(name: str, fmi_version: int) -> str:
    """The FMI function setting type ``name``: fmi3Set<X> or fmi2Set<X>."""
    t = fmi_type(name)
    return f"fmi3Set{t.fmi3}" if fmi_version == 3 else f"fmi2Set{_fmi2(t)}"


def _fmi2(t: FmiType) -> str:
    if t.fmi2 is None:
        raise ValueError(f"{t.name} is an FMI 3.0 type: FMI 2.0 has no {t.name} variables")
    return t.fmi2


def fmi2_typed(variable):
    """``variable`` (an fmpy ModelVariable) typed by the master's name: a copy, fmpy's stays as read."""
    if variable.type not in FMI3_TYPES or FMI3_TYPES[variable.type] == variable.type:
        return variable
    variable = copy.copy(variable)
    variable.type = FMI3_TYPES[variable.type]
    return variable


def shape(variable) -> tuple[int, ...]:
    """The dimensions of an (FMI 3.0 array) variable, () for a scalar (fmpy resolves them from
    the fixed sizes and the structural parameters' start values)."""
    return tuple(int(n) for n in (getattr(variable, "shape", None) or ()))


def element_names(name: str, dims: tuple[int, ...]) -> list[str]:
    """``x`` -> ``["x"]``; ``x`` of shape (2,) -> ``["x[1]", "x[2]"]``; (2, 2) -> ``x[1,1]``,
    ``x[1,2]``, ... (FMI's row-major serialization, 1-based as in Modelica)."""
    if not dims:
        return [name]
    return [f"{name}[{','.join(str(i + 1) for i in idx)}]" for idx in np.ndindex(*dims)]


def clocked_variables(model_description) -> list[str]:
    """Names of the FMI 3.0 Clock variables of an FMU (the master refuses clocked FMUs)."""
    return [v.name for v in model_description.modelVariables if v.type == "Clock"]


def clock_refusal(model_description, label: str) -> str | None:
    """The refusal of an FMU with Clock variables (None if it has none)."""
    clocks = clocked_variables(model_description)
    if not clocks:
        return None
    more = f" (and {len(clocks) - 1} more)" if len(clocks) > 1 else ""
    return (
        f"{label} has the FMI 3.0 Clock variable {clocks[0]!r}{more}: clocked and scheduled "
        "execution are not supported by this master"
    )
