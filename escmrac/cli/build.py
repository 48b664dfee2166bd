"""``escmrac build [--output DIR] [--only NAME ...]``: the parser; the builders are
`escmrac.fmus.toolchain.build` (FMUs) and `escmrac.masters.structure.writer` (the .ssp systems)."""

from __future__ import annotations

from pathlib import Path

from ..fmus.toolchain.build import DEFAULT_OUTPUT, FMUS


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "build",
        help="write the FMUs and pack the SSP systems",
        description="Write ReferenceSignal, ReferenceModel, Plant, "
        "ContactEnvironment and EscMracController as FMI 2.0 co-simulation FMUs; "
        "without --only also the variant FMUs (unilateral contact, ThrustTubeAdapter, "
        "Modelica Plant and ContactEnvironment when pymoca is installed), the native (C) "
        "twins (OUTPUT/native/fmi2, OUTPUT/native/fmi3) and the "
        "systems as .ssp archives (build/ssp/ by default, OUTPUT/ssp/ with --output).",
    )
    p.add_argument(
        "--output", "-o", type=Path, default=DEFAULT_OUTPUT, help=f"output folder (default: {DEFAULT_OUTPUT})"
    )
    p.add_argument("--only", nargs="+", metavar="NAME", choices=list(FMUS), help="build only these FMUs")
    p.set_defaults(func=_run)


def _run(args) -> int:
    if args.output.exists() and not args.output.is_dir():
        raise ValueError(f"{args.output}: output exists and is not a folder")
    from ..fmus.toolchain.build import build_fmu, build_fmus, native_fmu_paths

    built = build_fmus(args.output, args.only)
    if not args.only:  # the native twins and the FMUs of the other systems too: every FMU written is listed
        from ..masters.structure import packer, systems

        built |= native_fmu_paths(args.output)
        built |= packer.build_variant_fmus(args.output)
        built["ThrustTubeAdapter"] = build_fmu(packer.ADAPTER_MODULE, args.output)
    for name, path in built.items():
        print(f"{name}: {path}")
    if not args.only:  # pack the SSP systems from these FMUs
        from ..fmus.toolchain import modelica_build

        ssp_dir = DEFAULT_OUTPUT.parent / "ssp" if args.output == DEFAULT_OUTPUT else args.output / "ssp"
        for name, path in packer.pack_all_ssp(args.output, ssp_dir).items():
            print(f"{name}.ssp: {path}")
        print(f"engraving_hil.ssp: {packer.pack_hil_ssp(args.output, ssp_dir / 'engraving_hil.ssp')}")
        for name, path in packer.build_native_ssp(args.output, ssp_dir).items():
            print(f"{name}.ssp: {path}")
        try:  # Plant, ContactEnvironment from Modelica, where the compiler is installed
            modelica_build.require_compiler()
        except modelica_build.ModelicaBuildError as exc:
            print(f"Modelica FMUs skipped: {exc}")
            return 0
        for identifier, path in modelica_build.build_modelica_fmus(args.output).items():
            print(f"{identifier}: {path}")
        name = systems.MODELICA_SYSTEM
        print(f"{name}.ssp: {packer.build_modelica_ssp(args.output, ssp_dir / f'{name}.ssp')}")
    return 0
