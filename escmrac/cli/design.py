"""``escmrac design SSP [-p SET] [--w2 W,...] [--p2 identity|search]``: the paper's tuning check;
the library is `escmrac.masters.studies.design_check`."""

from __future__ import annotations

import argparse

from . import add_system_argument


def _weights(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of numbers: {text!r}") from None
    if len(values) != 10:
        raise argparse.ArgumentTypeError(f"10 comma-separated weights (one per loop), got {len(values)}")
    return values


def _run(args) -> int:
    from ..masters.studies.design_check import design_reports, summary_line

    reports = design_reports(args.ssp, args.parameter_set, w2=args.w2, p2=args.p2)
    for report in reports:
        print("\n".join(report.lines()))
    print(summary_line(reports))
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "design",
        help="check a parameter set against the paper's tuning procedure (E Hurwitz, P1, condition (28)), "
        "the averaged ESC and the ω set",
        description="For each parameter set of the system (or only --parameter-set): step (i) E of (17) "
        "with the controller's fixed-gain PD folded in (and the raw E of β, labelled), step (ii) P1 from "
        "E^T P1 + P1 E = -I, the residual of condition (28) with the given w2 and P2; the averaged ESC "
        "(each loop's rate and the averaged system's eigenvalues, regressors along the reference); "
        "repeated frequencies and intermodulation triads of the ω set; then which sets satisfy (28).",
    )
    add_system_argument(p)
    p.add_argument("--parameter-set", "-p", metavar="NAME", help="check only this parameter set")
    p.add_argument(
        "--w2",
        type=_weights,
        metavar="W0,...,W9",
        help="w2 of (28): 10 comma-separated weights, one per loop (dimensionless; default 1 each)",
    )
    p.add_argument(
        "--p2",
        choices=("identity", "search"),
        default="identity",
        help="P2 of (28): identity (default) or search a diagonal positive P2 that satisfies (28)",
    )
    p.set_defaults(func=_run)
