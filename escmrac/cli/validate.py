"""``escmrac validate FILE...``: the parser; the checks are `escmrac.masters.structure.validate`."""

from __future__ import annotations

import sys
from pathlib import Path


def _run(args) -> int:
    from ..masters.structure.validate import check_file

    total = 0
    for path in args.files:
        problems, summary = check_file(path, args.parameter_set)
        for line in problems:
            print(line)
        if not problems:
            print(f"{summary}: OK")
        total += len(problems)
    if total:
        print(f"escmrac validate: {total} problem{'s' if total != 1 else ''} found", file=sys.stderr)
    return 1 if total else 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "validate",
        help="check .ssp/.ssd systems and .fmu files (exit 1 if any problem)",
        description="Check SSP systems (.ssp archive or .ssd file) against their FMUs, and FMUs with "
        "fmpy's validate_fmu. Prints every problem found, one per line; exit status 1 if any.",
    )
    p.add_argument("files", nargs="+", type=Path, metavar="FILE", help=".ssp, .ssd or .fmu file")
    p.add_argument("--parameter-set", metavar="NAME", help="also check that this parameter set exists")
    p.set_defaults(func=_run)
