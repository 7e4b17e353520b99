"""``bt-grasp perf``: benchmarks, each side by side with its baseline (:mod:`bt_grasp.tools.perf`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from bt_grasp.tools.cli.common import EXIT_OK, BadInput, number


def add_parser(sub: Any) -> None:
    p = sub.add_parser("perf", help="benchmarks, each side by side with its baseline")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quick", action="store_true", help="smaller workloads (for smoke tests)")
    p.add_argument("--only", action="append", default=None, help="run only this section (repeatable)")
    p.add_argument("--baseline", metavar="REF", default=None,
                   help="the git commit whose code the decisions section measures beside this checkout's ('none': no baseline; "
                        "default: the commit before the decision-time work, none with --quick)")
    p.add_argument("--threads", type=number(int, min=1, max=1024), default=None,
                   help="torch and numba threads of the decisions section's workers (default: the bench's for one worker, every core)")
    p.set_defaults(func=cmd_perf)


def cmd_perf(args: argparse.Namespace) -> int:
    from bt_grasp.tools import perf

    unknown = [name for name in args.only or [] if name not in perf.SECTIONS]
    if unknown:
        raise BadInput(f"--only: unknown section(s) {', '.join(map(repr, unknown))} (known: {', '.join(perf.SECTIONS)})")
    if args.only and len(set(args.only)) != len(args.only):
        raise BadInput("--only: a section given twice")
    baseline = args.baseline if args.baseline is not None else None if args.quick else perf.DECISIONS_BASELINE
    if baseline == "none":
        baseline = None
    if baseline is not None and (not args.only or "decisions" in args.only):
        try:
            baseline = perf.resolve_commit(baseline)
        except ValueError as exc:
            raise BadInput(f"--baseline: {exc}") from None
    figures = perf.run_all(perf.Settings(quick=args.quick, baseline=baseline, threads=args.threads), only=args.only)
    print(json.dumps(figures) if args.json else perf.format_figures(figures))
    return EXIT_OK
