"""``escmrac design SSP [-p SET]``: the paper's tuning check; the library is `escmrac.masters.studies.design_check`."""

from __future__ import annotations

from pathlib import Path


def _run(args) -> int:
    from ..masters.studies.design_check import design_reports, summary_line

    reports = design_reports(args.ssp, args.parameter_set)
    for report in reports:
        print("\n".join(report.lines()))
    print(summary_line(reports))
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "design",
        help="check a parameter set against the paper's tuning procedure (E Hurwitz, P1, condition (28))",
        description="For each parameter set of the system (or only --parameter-set): step (i) E of (17) "
        "Hurwitz, step (ii) P1 from E^T P1 + P1 E = -I, and the residual of condition (28) with w2 = 1, "
        "P2 = I (and the best scalar P2 scale); then which sets satisfy (28).",
    )
    p.add_argument(
        "ssp", type=Path, metavar="SSP", help=".ssp archive, .ssd file or folder with SystemStructure.ssd"
    )
    p.add_argument("--parameter-set", "-p", metavar="NAME", help="check only this parameter set")
    p.set_defaults(func=_run)
