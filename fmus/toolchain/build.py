"""Build the escmrac FMI 2.0 co-simulation FMUs (`escmrac build [--output DIR]`).

Each FMU is a pythonfmu FMU assembled here rather than by `pythonfmu build`, so that the
modelDescription is complete (units, ModelStructure/Outputs dependencies, InitialUnknowns:
see `escmrac.fmus.slaves.base`) and the archive is self-contained:

    modelDescription.xml
    binaries/linux64/<id>.so                            the loader (toolchain.python_loader): finds
                                                        and starts Python, forwards to ...
    binaries/linux64/libpythonfmu-export.so             the FMI guard (toolchain.guard: state machine,
                                                        FMU-state tokens, refusals as fmi2Error) ...
    binaries/linux64/libpythonfmu-export.pythonfmu.so   ... in front of pythonfmu's Python-embedding library
    binaries/win64/<id>.dll                             pythonfmu's library for Windows
    resources/slavemodule.txt                           the slave module's name
    resources/guid.txt                                  the modelDescription's guid (the C guard checks it)
    resources/<slave>_<hash>.py                         the slave module (a stub, toolchain.bundle)
    resources/escmrac_<hash>/...                        the project code and pythonfmu's runtime,
                                                        under a name unique to their content

so an FMU runs wherever Python with numpy is installed, in any host, beside any other FMU.
Files are written atomically (`escmrac.fmus.atomic`: temporary file in the target folder, then
`os.replace`).

A full build also writes the native (C) twins, FMI 2.0 and FMI 3.0, into ``native/fmi2/`` and
``native/fmi3/`` of the same folder (`escmrac.fmus.toolchain.native_build`).

Other code builds FMUs with :func:`build_fmus` (the five components) or :func:`build_fmu`
(any slave module deriving from `escmrac.fmus.slaves.base.EscmracSlave`).
"""

from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pythonfmu

from ..atomic import write_atomic
from .bundle import make_bundle, stub_module
from . import guard
from ..components import slave_modules
from .native_build import build_native_fmus
from .native_codegen import MODELS as NATIVE_MODELS
from .python_loader import REAL_LIBRARY, loader_binary
from ..slaves.base import slave_class

#: FMU name -> slave module (each with a unique module name).
FMUS: dict[str, str] = slave_modules("engraving")  # the five of the engraving loop: name -> slave module

DEFAULT_OUTPUT = Path("build") / "fmus"


#: The file in resources/ holding the FMU's guid: toolchain/guard/fmi2_guard.c refuses another (hosts such as
#: fmpy.simulate_fmu unzip resources/ and binaries/ only, not modelDescription.xml).
GUID_FILE = "guid.txt"


def model_description(cls) -> bytes:
    """modelDescription.xml of a slave class (start values from a fresh instance)."""
    instance = cls(instance_name="build", resources=None)
    root = instance.to_xml()
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _binaries(model_identifier: str) -> list[tuple[Path, str]]:
    """(pythonfmu library, archive name): linux64 keeps it under its own name behind the loader
    (:mod:`~escmrac.fmus.toolchain.python_loader`), the others as ``<id>`` (their builds link Python)."""
    root = Path(pythonfmu.__file__).parent / "resources" / "binaries"
    out = []
    for lib in sorted(root.rglob("*")):
        if lib.suffix in (".so", ".dll", ".dylib"):
            platform = lib.parent.relative_to(root).as_posix()
            if platform == "linux64":  # the loader finds REAL_LIBRARY: the guard, pythonfmu's beside it
                out.append((lib, f"binaries/{platform}/{guard.real_name(REAL_LIBRARY)}"))
                continue
            out.append((lib, f"binaries/{platform}/{model_identifier}{lib.suffix}"))
    if not out:
        raise OSError(f"{root}: no pythonfmu binaries found")
    return out


def build_fmu(
    module_name: str,
    output_dir: str | os.PathLike = DEFAULT_OUTPUT,
    extra_resources: dict[str, Path] | None = None,
) -> Path:
    """Build the FMU of one slave module; returns the path of `<modelIdentifier>.fmu`.

    ``extra_resources`` maps archive names under ``resources/`` to additional files to bundle.
    """
    module, cls = slave_class(module_name)
    identifier = cls.model_identifier or cls.__name__
    xml = model_description(cls)
    bundle = make_bundle(module_name, Path(module.__file__))
    slave_name, stub = stub_module(bundle, cls.__name__, identifier)  # pythonfmu imports it by this name
    generated = {f"resources/{slave_name}.py": stub.encode("utf-8")}
    generated.update({f"resources/{arc}": data for arc, data in bundle.files.items()})
    entries = [(Path(src), f"resources/{arc}") for arc, src in (extra_resources or {}).items()]
    entries += _binaries(identifier)
    loader = loader_binary()
    guarded = guard.guard_binary()
    dest = Path(output_dir) / f"{identifier}.fmu"

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            zf.writestr("resources/slavemodule.txt", slave_name)
            zf.writestr(f"resources/{GUID_FILE}", ET.fromstring(xml).get("guid"))
            info = zipfile.ZipInfo(f"binaries/linux64/{identifier}.so", time.localtime()[:6])
            info.external_attr = 0o755 << 16  # rwxr-xr-x when extracted with permissions
            zf.writestr(info, loader, zipfile.ZIP_DEFLATED)
            info = zipfile.ZipInfo(f"binaries/linux64/{REAL_LIBRARY}", time.localtime()[:6])
            info.external_attr = 0o755 << 16
            zf.writestr(info, guarded, zipfile.ZIP_DEFLATED)
            for arc, data in generated.items():
                zf.writestr(arc, data)
            for src, arc in entries:
                zf.write(src, arc)

    write_atomic(dest, write)
    return dest


def build_fmus(
    output_dir: str | os.PathLike = DEFAULT_OUTPUT, names=None, native: bool | None = None
) -> dict[str, Path]:
    """Build the five component FMUs (or those in `names`); returns {FMU name: path}.

    With ``native`` (default: when every FMU is built) the native twins are written beside them
    (`escmrac.fmus.toolchain.native_build`): ``output_dir/native/fmi2/<Name>.fmu`` and
    ``output_dir/native/fmi3/<Name>.fmu``; :func:`native_fmu_paths` lists them.
    """
    build_native = names is None if native is None else native
    names = list(FMUS) if names is None else list(names)
    unknown = [n for n in names if n not in FMUS]
    if unknown:
        raise ValueError(f"unknown FMU(s) {unknown}; known: {', '.join(FMUS)}")
    built = {name: build_fmu(FMUS[name], output_dir) for name in names}
    if build_native:
        twins = [n for n in NATIVE_MODELS if n in names or names == list(FMUS)]
        if twins:
            build_native_fmus(output_dir, twins)
    return built


def native_fmu_paths(output_dir: str | os.PathLike = DEFAULT_OUTPUT) -> dict[str, Path]:
    """{"native/fmi<v>/<Name>": path} of the native FMUs :func:`build_fmus` wrote into output_dir."""
    root = Path(output_dir) / "native"
    return {
        p.relative_to(root.parent).with_suffix("").as_posix(): p for p in sorted(root.glob("fmi[23]/*.fmu"))
    }
