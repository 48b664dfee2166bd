"""Generate what the native FMUs need from the Python slaves' declarations (one declaration per variable).

For each native model (:data:`MODELS`) the slave's ``declare()`` (``fmus/slaves/base.py``) is
the only place a variable is declared. From it this module writes, into
``fmus/native/<Model>/``:

* ``config.h``: model identifier, the FMI 2.0 guid and FMI 3.0 instantiation token (each the fingerprint
  of that version's modelDescription, ``base.model_fingerprint``), the value-reference
  enum (``vr_<name>``, the Python value references), the ``ModelData`` struct of every variable
  (``M_d[1,2]`` becomes ``M_d[0][1]`` of ``double M_d[2][2]``, ``a_hat[3]`` becomes
  ``a_hat[3]``) and the ``MODEL_VARIABLES`` X-macro (value reference, name, causality, field,
  start value) from which ``src/cosimulation.c`` builds its variable table and start values;
* ``FMI2.xml``: the Python modelDescription with the native CoSimulation capabilities and
  ``<SourceFiles>``;
* ``FMI3.xml``: the same variables as FMI 3.0 (``Float64``/``Int32``/``Boolean``/``String``,
  same names and value references; plus the independent variable ``time`` after them).

The files are committed; ``tests/fmus/native/test_native_codegen.py`` fails when they drift.
Regenerate with ``python -m escmrac.fmus.toolchain.native_codegen``.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from xml.etree import ElementTree as ET
from xml.etree.ElementTree import Element, SubElement

from ... import __version__
from . import c_constants
from ..components import COMPONENTS, NativeTwin
from ..models.units import unit_definitions
from ..slaves.base import (
    format_value,
    log_categories_and_experiment,
    model_fingerprint,
    slave_class,
    variable_attributes,
)

NATIVE_DIR = Path(__file__).resolve().parents[1] / "native"


#: Native model name (= Python FMU name) -> what its C sources need (`components.NativeTwin`).
MODELS: dict[str, NativeTwin] = {name: c.native for name, c in COMPONENTS.items() if c.native is not None}

#: Shared sources (fmus/native/src/) compiled into every FMU, beside fmi2Functions.c or fmi3Functions.c.
COMMON_SOURCES = ("cosimulation.c", "zoh.c")
HEADERS = ("model.h", "zoh.h", "stateless.h")
FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
STRING_CAPACITY = 4096  # bytes of a String variable in ModelData (a longer set is refused)

_C_TYPE = {"Real": "double", "Integer": "int32_t", "Boolean": "int", "String": "char"}
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_INDEXED = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\[(\d+)(?:,(\d+))?\]$")


def slave_instance(name: str):
    _, cls = slave_class(COMPONENTS[name].slave_module)
    return cls(instance_name="native-codegen", resources=None)


def model_sources(name: str, fmi_version: int) -> list[str]:
    """The .c files (names inside the FMU's flat ``sources/``) of one FMU."""
    return [f"fmi{fmi_version}Functions.c", *COMMON_SOURCES, "model.c", *MODELS[name].extra_sources]


# -- C fields -------------------------------------------------------------------------------
def _sanitize(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", name).strip("_")


def c_fields(variables) -> tuple[list[str], dict[str, str]]:
    """(struct member declarations, variable name -> C lvalue inside ModelData).

    All variables ``s[i]`` (or ``s[i,j]``) of one base name and type whose indices fill a vector
    (a rectangle) starting at 0 or 1 become one C array, declared where the first one is (the
    variables need not be adjacent: offsets come from ``offsetof``); anything else a scalar member.
    """
    groups: dict[str, list] = {}
    for v in variables:
        m = _INDEXED.match(v.name)
        if m:
            groups.setdefault(m.group(1), []).append(
                (v, tuple(int(g) for g in m.groups()[1:] if g is not None))
            )
    arrays: dict[str, tuple[str, int]] = {}  # base -> (dims, lowest index)
    scalars = {_sanitize(v.name) for v in variables if not _INDEXED.match(v.name)}
    for base, members in groups.items():
        types = {v.type for v, _ in members}
        ranks = {len(k) for _, k in members}
        if len(types) != 1 or len(ranks) != 1 or "String" in types or base in scalars:
            continue
        idx = sorted(k for _, k in members)
        lo = idx[0][0]
        if ranks == {2}:
            rows = sorted({k[0] for k in idx})
            cols = sorted({k[1] for k in idx})
            full = idx == [(r, c) for r in rows for c in cols]
            ok = full and rows == list(range(lo, lo + len(rows))) and cols == list(range(lo, lo + len(cols)))
            dims = f"[{len(rows)}][{len(cols)}]"
        else:
            ok = idx == [(k,) for k in range(lo, lo + len(idx))]
            dims = f"[{len(idx)}]"
        if ok and lo in (0, 1):
            arrays[base] = (dims, lo)
    decls, access, declared = [], {}, set()
    for v in variables:
        m = _INDEXED.match(v.name)
        if m and m.group(1) in arrays:
            base = m.group(1)
            dims, lo = arrays[base]
            if base not in declared:
                declared.add(base)
                decls.append(f"{_C_TYPE[v.type]} {base}{dims};")
            access[v.name] = base + "".join(f"[{int(g) - lo}]" for g in m.groups()[1:] if g is not None)
            continue
        member = _sanitize(v.name)
        decls.append(
            f"char {member}[STRING_CAPACITY];" if v.type == "String" else f"{_C_TYPE[v.type]} {member};"
        )
        access[v.name] = member
    return decls, access


def _c_literal(type_: str, value) -> str:
    if type_ == "Real":
        value = float(value)
        if math.isinf(value):
            return "INFINITY" if value > 0 else "(-INFINITY)"
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    if type_ == "Boolean":
        return "1" if value else "0"
    if type_ == "Integer":
        return str(int(value))
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def config_h(name: str) -> str:
    slave = slave_instance(name)
    variables = slave.variables
    decls, access = c_fields(variables)
    lines = [
        f"/* Generated by escmrac.fmus.toolchain.native_codegen from {COMPONENTS[name].slave_module}"
        " (its declare()):",
        " * do not edit; regenerate with python -m escmrac.fmus.toolchain.native_codegen. */",
        "#ifndef ESCMRAC_CONFIG_H",
        "#define ESCMRAC_CONFIG_H",
        "",
        "#include <math.h>",
        "#include <stdint.h>",
        "",
        f"#define MODEL_IDENTIFIER {name}",
        f'#define MODEL_IDENTIFIER_STRING "{name}"',
        f'#define INSTANTIATION_TOKEN_FMI2 "{_token(name, 2)}"',
        f'#define INSTANTIATION_TOKEN_FMI3 "{_token(name, 3)}"',
        f"#define N_VARIABLES {len(variables)}",
        f"#define STRING_CAPACITY {STRING_CAPACITY}",
        f"#define DEFAULT_STEP_SIZE {_c_literal('Real', slave.default_step)}",
        f"#define ACCEPT_NONFINITE_INPUTS {int(MODELS[name].accept_nonfinite_inputs)}",
        "",
        "typedef enum {",
    ]
    lines += [f"    vr_{_sanitize(v.name)} = {v.value_reference}," for v in variables]
    lines += ["} ValueReference;", "", "typedef struct {"]
    lines += [f"    {d}" for d in decls]
    lines += [
        "} ModelData;",
        "",
        "/* X(value reference, name, causality, ModelData member, start value), one macro per type. */",
        "#define MODEL_VARIABLES(REAL, INTEGER, BOOLEAN, STRING) \\",
    ]
    macro = {"Real": "REAL", "Integer": "INTEGER", "Boolean": "BOOLEAN", "String": "STRING"}
    for v in variables:
        lines.append(
            f'    {macro[v.type]}({v.value_reference}, "{v.name}", CAUSALITY_{v.causality.upper()}, '
            f"{access[v.name]}, {_c_literal(v.type, v.start)}) \\"
        )
    lines += ["", "#endif", ""]
    return "\n".join(lines)


# -- modelDescriptions -------------------------------------------------------------------------
def _token(name: str, version: int) -> str:
    """The guid / instantiationToken of the native FMI ``version`` FMU: its modelDescription's fingerprint."""
    root = ET.fromstring(fmi2_xml(name) if version == 2 else fmi3_xml(name))
    return root.get("guid" if version == 2 else "instantiationToken")


def _tostring(root: Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def fmi2_xml(name: str) -> bytes:
    """The Python twin's FMI 2.0 modelDescription with the native capabilities and sources."""
    slave = slave_instance(name)
    root = slave.to_xml({"canHandleVariableCommunicationStepSize": False})
    root.set("generationTool", f"escmrac {__version__} (native C)")
    del root.attrib["generationDateAndTime"]  # committed file: no build date in it
    cs = root.find("CoSimulation")
    files = SubElement(cs, "SourceFiles")
    for src in model_sources(name, 2):
        SubElement(files, "File", {"name": src})
    root.set("guid", model_fingerprint(root))
    return _tostring(root)


def fmi3_xml(name: str) -> bytes:
    """FMI 3.0 modelDescription: the same variables, value references, units and structure."""
    slave = slave_instance(name)
    variables = slave.variables
    root = Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": name,
            "instantiationToken": "",  # set last: model_fingerprint
            "description": slave.description,
            "author": slave.author,
            "version": slave.version,
            "license": slave.license,
            "generationTool": f"escmrac {__version__} (native C)",
            "variableNamingConvention": "structured",
        },
    )
    SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": name,
            "needsExecutionTool": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            # as the Python twin (the HIL adapter: a device cannot be rolled back)
            "canGetAndSetFMUState": slave.to_xml().find("CoSimulation").get("canGetAndSetFMUstate"),
            "canSerializeFMUState": slave.to_xml().find("CoSimulation").get("canSerializeFMUstate"),
            "providesDirectionalDerivatives": "false",
            "providesAdjointDerivatives": "false",
            "providesPerElementDependencies": "false",
            "canHandleVariableCommunicationStepSize": "false",
            "maxOutputDerivativeOrder": "0",
            "providesIntermediateUpdate": "false",
            "mightReturnEarlyFromDoStep": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "hasEventMode": "false",
            "providesEvaluateDiscreteStates": "false",
        },
    )
    used = sorted({v.unit for v in variables if v.unit is not None} | {"s"})
    unit_definitions(root, used)
    log_categories_and_experiment(root, slave, 3)
    mv = SubElement(root, "ModelVariables")
    for v in variables:
        attrib = variable_attributes(v)
        if v.causality == "parameter":
            attrib["initial"] = "exact"
        elif v.causality == "output":
            attrib["initial"] = "calculated"
        if v.unit is not None:
            attrib["unit"] = v.unit
        if v.causality != "output" and v.type != "String":
            attrib["start"] = format_value(v.type, v.start)
        node = SubElement(mv, _FMI3_TYPE[v.type], attrib)
        if v.causality != "output" and v.type == "String":
            SubElement(node, "Start", {"value": str(v.start)})
    SubElement(
        mv,
        "Float64",
        {
            "name": "time",
            "valueReference": str(len(variables)),
            "causality": "independent",
            "variability": "continuous",
            "unit": "s",
            "description": "simulation time",
        },
    )
    structure = SubElement(root, "ModelStructure")
    by_name = {v.name: v for v in variables}
    outputs = [v for v in variables if v.causality == "output"]
    for v in outputs:
        SubElement(
            structure,
            "Output",
            {"valueReference": str(v.value_reference), "dependencies": _vrs(v.feedthrough, by_name)},
        )
    for v in outputs:
        deps = v.feedthrough if v.initial_dependencies is None else v.initial_dependencies
        SubElement(
            structure,
            "InitialUnknown",
            {"valueReference": str(v.value_reference), "dependencies": _vrs(deps, by_name)},
        )
    root.set("instantiationToken", model_fingerprint(root))
    return _tostring(root)


def _vrs(names, by_name) -> str:
    return " ".join(str(vr) for vr in sorted(by_name[n].value_reference for n in names))


def generated_files(names=None) -> dict[str, bytes]:
    """{path relative to fmus/native/: content} of every generated file."""
    out = {rel: make().encode() for rel, make in c_constants.HEADERS.items()}  # shared facts
    for name in MODELS if names is None else names:
        out[f"{name}/config.h"] = config_h(name).encode()
        out[f"{name}/FMI2.xml"] = fmi2_xml(name)
        out[f"{name}/FMI3.xml"] = fmi3_xml(name)
    return out


def write_generated(native_dir: Path = NATIVE_DIR) -> list[Path]:
    written = []
    for rel, data in generated_files().items():
        path = native_dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.is_file() or path.read_bytes() != data:
            path.write_bytes(data)
            written.append(path)
    return written


if __name__ == "__main__":  # pragma: no cover
    for p in write_generated():
        print(f"wrote {p}")
    sys.exit(0)
