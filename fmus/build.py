"""Build the escmrac FMI 2.0 co-simulation FMUs (`escmrac build [--output DIR]`).

Each FMU is a pythonfmu FMU assembled here rather than by `pythonfmu build`, so that the
modelDescription is complete (units, ModelStructure/Outputs dependencies, InitialUnknowns:
see `escmrac.fmus.slaves.base`) and the archive is self-contained:

    modelDescription.xml
    binaries/linux64/<id>.so, binaries/win64/<id>.dll   pythonfmu's Python-embedding library
    resources/slavemodule.txt                           the slave module's name
    resources/<slave module>.py                         the slave (unique module name)
    resources/pythonfmu/*.py                            pythonfmu itself (the FMU needs no install)
    resources/escmrac/...                               the project code the slave imports

so an FMU runs wherever Python with numpy is installed. Files are written atomically
(temporary file in the target folder, then `os.replace`).

Other code builds FMUs with :func:`build_fmus` (the five components) or :func:`build_fmu`
(any slave module deriving from `escmrac.fmus.slaves.base.EscmracSlave`).
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

#: FMU name -> slave module (each with a unique module name).
FMUS: dict[str, str] = {
    "ReferenceSignal": "escmrac.fmus.slaves.escmrac_reference_signal",
    "ReferenceModel": "escmrac.fmus.slaves.escmrac_reference_model",
    "Plant": "escmrac.fmus.slaves.escmrac_plant",
    "ContactEnvironment": "escmrac.fmus.slaves.escmrac_contact_environment",
    "EscMracController": "escmrac.fmus.slaves.escmrac_controller",
}

#: Packages bundled into every FMU: package -> which of its modules (None: all *.py).
BUNDLED_PACKAGES: dict[str, tuple[str, ...] | None] = {
    "escmrac": ("__init__",),
    "escmrac.controllers": None,
    "escmrac.fmus": ("__init__",),
    "escmrac.fmus.models": None,
    # modelica_ode too: pythonfmu puts the first FMU's resources first on sys.path, so every FMU
    # in a process imports the bundle of the first one loaded.
    "escmrac.fmus.slaves": ("__init__", "base", "modelica_ode"),
}

DEFAULT_OUTPUT = Path("build") / "fmus"


def slave_class(module_name: str):
    """The one EscmracSlave subclass defined in `module_name`."""
    from escmrac.fmus.slaves.base import EscmracSlave

    module = importlib.import_module(module_name)
    classes = [obj for obj in vars(module).values()
               if inspect.isclass(obj) and issubclass(obj, EscmracSlave) and obj is not EscmracSlave
               and obj.__module__ == module.__name__]
    if len(classes) != 1:
        raise ValueError(f"{module_name}: expected exactly one EscmracSlave subclass, found {len(classes)}")
    return module, classes[0]


def model_description(cls) -> bytes:
    """modelDescription.xml of a slave class (start values from a fresh instance)."""
    instance = cls(instance_name="build", resources=None)
    root = instance.to_xml()
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _bundle_files() -> list[tuple[Path, str]]:
    """(source file, archive name under resources/) for the project code and pythonfmu."""
    import pythonfmu

    files = []
    for package, modules in BUNDLED_PACKAGES.items():
        folder = Path(importlib.import_module(package).__file__).parent
        names = sorted(p.stem for p in folder.glob("*.py")) if modules is None else modules
        prefix = package.replace(".", "/")
        for name in names:
            src = folder / f"{name}.py"
            if not src.is_file():
                raise OSError(f"{src}: bundled module missing")
            files.append((src, f"{prefix}/{name}.py"))
    pfmu = Path(pythonfmu.__file__).parent
    files += [(p, f"pythonfmu/{p.name}") for p in sorted(pfmu.glob("*.py"))]
    return files


def _binaries(model_identifier: str) -> list[tuple[Path, str]]:
    import pythonfmu

    root = Path(pythonfmu.__file__).parent / "resources" / "binaries"
    out = []
    for lib in sorted(root.rglob("*")):
        if lib.suffix in (".so", ".dll", ".dylib"):
            platform = lib.parent.relative_to(root).as_posix()
            out.append((lib, f"binaries/{platform}/{model_identifier}{lib.suffix}"))
    if not out:
        raise OSError(f"{root}: no pythonfmu binaries found")
    return out


def _write_atomic(dest: Path, write) -> None:
    """Call write(tmp_path) then move the result over dest in one step."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_fmu(module_name: str, output_dir: str | os.PathLike = DEFAULT_OUTPUT,
              extra_resources: dict[str, Path] | None = None) -> Path:
    """Build the FMU of one slave module; returns the path of `<modelIdentifier>.fmu`.

    ``extra_resources`` maps archive names under ``resources/`` to additional files to bundle.
    """
    module, cls = slave_class(module_name)
    identifier = cls.model_identifier or cls.__name__
    script = Path(module.__file__)
    slave_name = module_name.rsplit(".", 1)[-1]  # the FMU imports it as a top-level module
    xml = model_description(cls)
    entries = [(script, f"resources/{slave_name}.py")]
    entries += [(src, f"resources/{arc}") for src, arc in _bundle_files()]
    entries += [(Path(src), f"resources/{arc}") for arc, src in (extra_resources or {}).items()]
    entries += _binaries(identifier)
    dest = Path(output_dir) / f"{identifier}.fmu"

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            zf.writestr("resources/slavemodule.txt", slave_name)
            for src, arc in entries:
                zf.write(src, arc)

    _write_atomic(dest, write)
    return dest


def build_fmus(output_dir: str | os.PathLike = DEFAULT_OUTPUT, names=None) -> dict[str, Path]:
    """Build the five component FMUs (or those in `names`); returns {FMU name: path}."""
    names = list(FMUS) if names is None else list(names)
    unknown = [n for n in names if n not in FMUS]
    if unknown:
        raise ValueError(f"unknown FMU(s) {unknown}; known: {', '.join(FMUS)}")
    return {name: build_fmu(FMUS[name], output_dir) for name in names}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("build", help="write the FMUs and pack the SSP systems",
                              description="Write ReferenceSignal, ReferenceModel, Plant, "
                              "ContactEnvironment and EscMracController as FMI 2.0 co-simulation FMUs; "
                              "without --only also the variant FMUs (unilateral contact, ThrustTubeAdapter, "
                              "Modelica Plant and ContactEnvironment when pymoca is installed) and the "
                              "systems as .ssp archives (build/ssp/ by default, OUTPUT/ssp/ with --output).")
    p.add_argument("--output", "-o", type=Path, default=DEFAULT_OUTPUT,
                   help=f"output folder (default: {DEFAULT_OUTPUT})")
    p.add_argument("--only", nargs="+", metavar="NAME", choices=list(FMUS),
                   help="build only these FMUs")
    p.set_defaults(func=_run)


def _run(args) -> int:
    if args.output.exists() and not args.output.is_dir():
        raise ValueError(f"{args.output}: output exists and is not a folder")
    for name, path in build_fmus(args.output, args.only).items():
        print(f"{name}: {path}")
    if not args.only:  # pack the SSP systems from these FMUs (escmrac.masters.ssp_write)
        from escmrac.masters.ssp_write import build_all_ssp

        ssp_dir = DEFAULT_OUTPUT.parent / "ssp" if args.output == DEFAULT_OUTPUT else args.output / "ssp"
        for name, path in build_all_ssp(args.output, ssp_dir).items():
            print(f"{name}.ssp: {path}")
        from escmrac.masters.thrusttube_emulator import build_hil_ssp  # ThrustTubeAdapter + HIL system

        print(f"engraving_hil.ssp: {build_hil_ssp(args.output, ssp_dir / 'engraving_hil.ssp')}")
        from escmrac.fmus.modelica_build import build_for_cli  # Plant, ContactEnvironment from Modelica

        build_for_cli(args.output, ssp_dir)
    return 0


if __name__ == "__main__":  # pragma: no cover
    from escmrac.cli import main

    sys.exit(main(["build", *sys.argv[1:]]))
