"""``bt-grasp bench``: seeded pick attempts in parallel, the thesis' tables, MPPH, time per stage, plots."""

from bt_grasp.tools.bench.attempt import AttemptResult, AttemptSpec, judge, run_attempt
from bt_grasp.tools.bench.report import build_report, to_markdown, wilson_interval
from bt_grasp.tools.bench.runner import BenchSettings, read_results, run_bench, write_report

__all__ = [
    "AttemptResult", "AttemptSpec", "BenchSettings", "build_report", "judge", "read_results", "run_attempt", "run_bench",
    "to_markdown", "wilson_interval", "write_report",
]
