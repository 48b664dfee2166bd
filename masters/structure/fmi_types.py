"""FMI 3.0 variable types under the FMI 2.0 names the SSP files and the master use.

SSP 1.0 connectors are typed ``ssc:Real``/``Integer``/``Boolean``/``String`` (FMI 2.0's names);
an FMI 3.0 FMU's Float64, Int32, Boolean and String variables are those types. Other FMI 3.0
types (Float32, Int8..Int64, UInt*, Binary, Clock) keep their names, so a check or the master
refuses them naming the type.
"""

from __future__ import annotations

import copy

#: FMI 3.0 variable types the master transfers -> the FMI 2.0 names used throughout.
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


def fmi2_typed(variable):
    """``variable`` (an fmpy ModelVariable) typed by its FMI 2.0 name: a copy, fmpy's stays as read."""
    if variable.type not in FMI3_TYPES:
        return variable
    variable = copy.copy(variable)
    variable.type = FMI3_TYPES[variable.type]
    return variable
