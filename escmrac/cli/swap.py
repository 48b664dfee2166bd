"""``escmrac swap SSP --component NAME --fmu FILE [--output NEW.ssp]``: the parser; the checked swap
is `escmrac.masters.structure.swap.swap`."""

from __future__ import annotations

import sys
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "swap",
        help="replace one component's FMU in an .ssp, checked",
        description="Replace the FMU of one component of an .ssp archive (e.g. by an FMU exported from "
        "Modelica). The new FMU must offer every connected port of the old one with the same "
        "causality, type and a convertible unit, and every parameter the parameter sets bind; "
        "each mismatch is reported and nothing is written. The new archive is written atomically.",
    )
    p.add_argument("ssp", type=Path, help="the .ssp archive")
    p.add_argument("--component", required=True, help="name of the component to replace")
    p.add_argument("--fmu", required=True, type=Path, help="the new FMU (FMI 2.0 co-simulation)")
    p.add_argument("--output", "-o", type=Path, help="the new .ssp (default: replace SSP in place)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from ..masters.errors import SspError, SwapError
    from ..masters.structure.swap import swap

    try:
        report = swap(args.ssp, args.component, args.fmu, args.output)
    except SwapError as exc:
        for problem in exc.problems:
            print(f"escmrac swap: error: {problem}", file=sys.stderr)
        print(
            f"escmrac swap: refused ({len(exc.problems)} problem{'s' * (len(exc.problems) != 1)}); "
            "nothing written",
            file=sys.stderr,
        )
        return 1
    except SspError as exc:
        print(f"escmrac swap: error: {exc}", file=sys.stderr)
        return 1
    out = args.output or args.ssp
    print(
        f"{out}: {report.notes[0]} ({len(report.ports)} connected ports and "
        f"{len(report.parameters)} bound parameters checked)"
    )
    for note in report.notes[1:]:
        print(f"  note: {note}")
    return 0
