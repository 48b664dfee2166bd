"""`escmrac study SPEC [--output DIR] [--scheduler ADDRESS] [--workers N]`: the fair comparison.

Exit status: 0 when the study ran (diverged runs are results, counted in the table), 1 for a bad
spec or an unreachable scheduler (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import add_cluster_arguments, check_cluster_arguments


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "study",
        help="tune controllers with one budget and compare them on held-out scenarios (TOML spec)",
        description="Tune every controller of a study spec with the same optimizer and budget on the same "
        "objective, run the tuned sets on held-out scenarios of the ThrustTube device and write tables (CSV, "
        "Markdown) with 95 %% intervals and figures. See docs/study.md for the spec format.",
    )
    p.add_argument("spec", type=Path, help="study spec (TOML), e.g. examples/study_device.toml")
    p.add_argument("--output", type=Path, metavar="DIR", help="output folder (default: ./study-<spec name>)")
    add_cluster_arguments(p)
    p.set_defaults(func=_run)
    return p


def _run(args) -> int:
    from ..masters.studies.study import run_study
    from ..masters.studies.study_spec import load_study_spec

    check_cluster_arguments(args)
    spec = load_study_spec(args.spec)
    output, results, wall = run_study(spec, args.output, scheduler=args.scheduler, workers=args.workers)
    runs = sum(t.budget_used + len(t.runs) + 1 for t in results)
    print(f"study {spec.name}: {runs} runs in {wall:.1f} s; table {output / 'table.md'}", file=sys.stderr)
    return 0
