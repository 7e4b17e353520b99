"""The bench's report: the thesis' tables from the attempts' records, as a dict, markdown, and plots.

* per object (Table 3.4's form): attempts, successes, grasp failures,
  recognition failures, wrong objects, and other failures by error code;
* overall success with a 95% Wilson interval, and MPPH (mean picks per hour
  = success rate x attempts per hour) with the split of an attempt's time
  into sensing, computation, arm motion and gripper, less what ran at the same
  time as a motion (:mod:`~bt_grasp.tools.bench.timeline`; Table 3.5's form);
* the limit (:mod:`~bt_grasp.tools.bench.limit`): the mean least time of the
  same attempts' arm and gripper at the hardware's published limits, the MPPH
  at it (the same success rate), and MPPH as a fraction of it (the mean limit
  over the mean attempt);
* time per stage: median and 95th percentile;
* the other objects moved per attempt (in a bin, or 3 cm or more from where
  they lay: :func:`~bt_grasp.tools.bench.attempt.others_moved`), their mean
  and distribution, and the attempts skipped because their target was never
  placed (``not_placed``: counted apart, not in the success rate);
* with several trees, one side-by-side table (Table 4.1's form).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.tools.bench.attempt import MOVED_DISTANCE, NOT_PLACED
from bt_grasp.tools.bench.timeline import COMPUTE_STAGES, MOTION_STAGES

#: The stages that decide the grasp (the thesis' computation: detection to IK, motion planning excluded).
DECISION_STAGES = ("detect", "generate", "filter", "collision", "ik")
STAGE_ORDER = ("observe", "detect", "generate", "filter", "collision", "ik", "plan", "motion", "gripper")
KNOWN_OUTCOMES = ("success", "grasp_failure", "recognition_failure", "wrong_object")


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a success proportion (0, 0 for n = 0)."""
    if n == 0:
        return 0.0, 0.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _moved(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The other objects moved per attempt: mean, distribution (count moved to attempts), and the mean put in a bin."""
    moved = [int(r.get("others_moved", 0)) for r in records]
    return {"mean": float(np.mean(moved)) if moved else 0.0, "distribution": {str(k): v for k, v in sorted(Counter(moved).items())},
            "binned_mean": float(np.mean([int(r.get("others_binned", 0)) for r in records])) if records else 0.0}


def _tree_report(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    skipped = [r for r in records if r["outcome"] == NOT_PLACED]
    redrawn = sum(1 for r in records if r.get("draws", 1) > 1 and r["outcome"] != NOT_PLACED)
    records = [r for r in records if r["outcome"] != NOT_PLACED]
    objects = sorted({r["object"] for r in records})
    per_object = {}
    for obj in objects:
        rs = [r for r in records if r["object"] == obj]
        outcomes = Counter(r["outcome"] for r in rs)
        per_object[obj] = {
            "attempts": len(rs),
            "success": outcomes["success"],
            "grasp_failure": outcomes["grasp_failure"],
            "recognition_failure": outcomes["recognition_failure"],
            "wrong_object": outcomes["wrong_object"],
            "other": {k: v for k, v in sorted(outcomes.items()) if k not in KNOWN_OUTCOMES},
        }
    n = len(records)
    successes = sum(1 for r in records if r["outcome"] == "success")
    lo, hi = wilson_interval(successes, n)
    def mean(key: str) -> float:
        return float(np.mean([r.get(key, 0.0) for r in records])) if n else 0.0

    sensing, computation, motion, hidden = mean("sensing_s"), mean("computation_s"), mean("motion_s"), mean("hidden_s")
    # records of a bench before the arm's share was recorded: all of their motion is the arm's
    arm = float(np.mean([r.get("arm_s", r["motion_s"]) for r in records])) if n else 0.0
    attempt = sensing + computation + motion - hidden
    limit = {"arm": mean("limit_arm_s"), "gripper": mean("limit_gripper_s"), "total": mean("limit_s")}
    rate = successes / n if n else 0.0
    stages = {}
    for stage in STAGE_ORDER:
        values = [r["stages"].get(stage, 0.0) for r in records if stage in r["stages"]]
        if values:
            stages[stage] = {"median_s": float(np.median(values)), "p95_s": float(np.percentile(values, 95))}
    computation_per_attempt = [r["computation_s"] for r in records]
    decision = [sum(r["stages"].get(k, 0.0) for k in DECISION_STAGES) for r in records]
    return {
        "attempts": n,
        "successes": successes,
        "success_rate": rate,
        "success_ci95": [lo, hi],
        "mpph": rate * 3600.0 / attempt if attempt > 0 else 0.0,
        "mpph_limit": rate * 3600.0 / limit["total"] if limit["total"] > 0 else 0.0,
        "fraction_of_limit": limit["total"] / attempt if attempt > 0 and limit["total"] > 0 else 0.0,
        "attempt_time_s": {"sensing": sensing, "computation": computation, "motion": motion, "arm": arm, "gripper": motion - arm,
                           "hidden": hidden, "total": attempt},
        "limit_s": limit,
        "median_computation_s": float(np.median(computation_per_attempt)) if n else 0.0,
        "median_decision_s": float(np.median(decision)) if n else 0.0,
        "stages": stages,
        "per_object": per_object,
        "others_moved": _moved(records),
        "skipped_not_placed": len(skipped),
        "redrawn": redrawn,
    }


def build_report(records: Sequence[dict[str, Any]], settings: dict[str, Any]) -> dict[str, Any]:
    """The report of a bench: one section per tree, in the order of ``settings['trees']``."""
    trees = [Path(t).stem for t in settings["trees"]]
    return {"settings": settings, "trees": {t: _tree_report([r for r in records if r["tree"] == t]) for t in trees}}


def _md(text: Any) -> str:
    """A user's string (a tree's or a class' name, a scene path) in a markdown table cell or heading: one line, its
    control characters escaped, ``|`` escaped so that it cannot add cells, ``<`` and ``>`` as entities (no HTML)."""
    from bt_grasp.tree.text import printable

    return printable(text).replace("\\", "\\\\").replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;")


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def to_markdown(report: dict[str, Any]) -> str:
    """The report as markdown tables."""
    s = report["settings"]
    lines = [f"# bt-grasp bench: {_md(s['scene'])}, objects {_md(s['objects'])}, {s['trials_per_object']} attempts per object, seed {s['seed']}"
             + (f", through the twin of {_md(s['cell'])} (real time: the times are the wall clock's)" if s.get("cell") else ""), ""]
    if report.get("lost_attempts"):
        lines += [f"**{report['lost_attempts']} attempt(s) lost** (their worker died or they timed out on every try; listed in "
                  "failures.jsonl, and a rerun with the same --out tries them again): the tables count the others only.", ""]
    for tree, r in report["trees"].items():
        lo, hi = r["success_ci95"]
        t = r["attempt_time_s"]
        lines += [
            f"## {_md(tree)}", "",
            f"Success {r['successes']}/{r['attempts']} = {_pct(r['success_rate'])} (95% CI {_pct(lo)} to {_pct(hi)}); "
            f"MPPH {r['mpph']:.0f}; {_limit_text(r)}; median computation per attempt {1000 * r['median_computation_s']:.1f} ms "
            f"(detection to IK: {1000 * r['median_decision_s']:.1f} ms; the rest is motion planning)", "",
            *_moved_lines(r),
            "| object | attempts | success | grasp failure | recognition failure | wrong object | other |",
            "|---|---|---|---|---|---|---|",
        ]
        for obj, o in r["per_object"].items():
            other = ", ".join(f"{_md(k)} {v}" for k, v in o["other"].items()) or "-"
            lines.append(f"| {_md(obj)} | {o['attempts']} | {o['success']} | {o['grasp_failure']} | {o['recognition_failure']} | {o['wrong_object']} | {other} |")
        lim = r["limit_s"]
        lines += [
            "", "| time per attempt, mean s | sensing | computation | arm motion | gripper (arm still) | hidden (ran during a motion) | total |",
            "|---|---|---|---|---|---|---|",
            f"| measured | {t['sensing']:.3f} | {t['computation']:.3f} | {t['arm']:.3f} | {t['gripper']:.3f} | "
            f"-{t['hidden']:.3f} | {t['total']:.3f} |",
            f"| at the limit | - | - | {lim['arm']:.3f} | {lim['gripper']:.3f} | - | {lim['total']:.3f} |",
            "", "| stage | median, ms | 95th percentile, ms |", "|---|---|---|",
        ]
        for stage, v in r["stages"].items():
            kind = "sim" if stage in MOTION_STAGES else "frames" if stage == "observe" else "wall" if stage in COMPUTE_STAGES else ""
            lines.append(f"| {_md(stage)} ({kind}) | {1000 * v['median_s']:.1f} | {1000 * v['p95_s']:.1f} |")
        lines.append("")
    if len(report["trees"]) > 1:
        lines += ["## Comparison", "",
                  "| tree | success | 95% CI | MPPH | MPPH at the limit | fraction of the limit | median computation, ms |",
                  "|---|---|---|---|---|---|---|"]
        for tree, r in report["trees"].items():
            lo, hi = r["success_ci95"]
            lines.append(f"| {_md(tree)} | {_pct(r['success_rate'])} | {_pct(lo)} to {_pct(hi)} | {r['mpph']:.0f} | {_limit_mpph(r)} | "
                         f"{_fraction(r)} | {1000 * r['median_computation_s']:.1f} |")
        lines += ["", "| tree | sensing, s | computation, s | arm motion, s | gripper (arm still), s | hidden, s | total, s | "
                  "limit: arm, s | limit: gripper, s | limit, s |", "|---|---|---|---|---|---|---|---|---|---|"]
        for tree, r in report["trees"].items():
            t, lim = r["attempt_time_s"], r["limit_s"]
            lines.append(f"| {_md(tree)} | {t['sensing']:.3f} | {t['computation']:.3f} | {t['arm']:.3f} | "
                         f"{t['gripper']:.3f} | -{t['hidden']:.3f} | {t['total']:.3f} | {lim['arm']:.3f} | "
                         f"{lim['gripper']:.3f} | {lim['total']:.3f} |")
        objects = sorted({o for r in report["trees"].values() for o in r["per_object"]})
        lines += ["", "| object | " + " | ".join(map(_md, report["trees"])) + " |", "|---|" + "---|" * len(report["trees"])]
        for obj in objects:
            cells = []
            for r in report["trees"].values():
                o = r["per_object"].get(obj)
                cells.append(f"{o['success']}/{o['attempts']}" if o else "-")
            lines.append(f"| {_md(obj)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _limit_mpph(r: dict[str, Any]) -> str:
    """MPPH at the limit, or ``-`` for records that have none (a bench from before the limit was recorded)."""
    return f"{r['mpph_limit']:.0f}" if r["mpph_limit"] else "-"


def _fraction(r: dict[str, Any]) -> str:
    """MPPH as a fraction of the MPPH at the limit, or ``-``."""
    return _pct(r["fraction_of_limit"]) if r["fraction_of_limit"] else "-"


def _limit_text(r: dict[str, Any]) -> str:
    """The sentence's part on the limit: the MPPH at it and the fraction of it reached."""
    if not r["mpph_limit"]:
        return "no limit recorded"
    return (f"MPPH at the limit {_limit_mpph(r)} (the arm and gripper at their published limits through the same poses, "
            f"sensing and computation hidden), {_fraction(r)} of it")


def _moved_lines(r: dict[str, Any]) -> list[str]:
    """The report's lines on the other objects moved, and on attempts re-drawn or skipped for a target not placed."""
    m = r.get("others_moved")
    lines = []
    if m is not None:
        spread = ", ".join(f"{k}: {v}" for k, v in m["distribution"].items()) or "none"
        lines.append(f"Other objects moved per attempt (ended in a bin, or {100 * MOVED_DISTANCE:g} cm or more from where they lay): "
                     f"mean {m['mean']:.2f} (attempts by objects moved: {spread}); of them in a bin: mean {m['binned_mean']:.2f}")
    if r.get("skipped_not_placed") or r.get("redrawn"):
        lines.append(f"Target not placed (it left the workspace as the scene settled): {r.get('redrawn', 0)} attempt(s) on a scene drawn "
                     f"again; {r.get('skipped_not_placed', 0)} skipped, in no draw (not counted above)")
    return [line for text in lines for line in (text, "")]


def _save(fig: Any, path: Path) -> Path:
    """Write a figure to ``path`` and close it; the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_plots(records: Sequence[dict[str, Any]], report: dict[str, Any], out: Path) -> list[Path]:
    """``cumulative_successes.png`` (per object, against attempt number) and ``stage_times.png``; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for tree in report["trees"]:
        rs = [r for r in records if r["tree"] == tree and r["outcome"] != NOT_PLACED]
        fig, ax = plt.subplots(figsize=(6, 4))
        for obj in sorted({r["object"] for r in rs}):
            ordered = sorted((r for r in rs if r["object"] == obj), key=lambda r: r["index"])
            ax.step(range(1, len(ordered) + 1), np.cumsum([r["outcome"] == "success" for r in ordered]), where="post", label=obj)
        ax.set_xlabel("attempt")
        ax.set_ylabel("cumulative successes")
        ax.set_title(f"{tree}: successes per object")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        paths.append(_save(fig, out / f"cumulative_successes_{tree}.png"))
        stages = report["trees"][tree]["stages"]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        names = list(stages)
        ax.bar(names, [1000 * stages[n]["median_s"] for n in names], label="median")
        ax.scatter(names, [1000 * stages[n]["p95_s"] for n in names], color="black", marker="_", s=200, label="95th percentile", zorder=3)
        ax.set_ylabel("ms per attempt")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_title(f"{tree}: time per stage (motion: simulated; computation: wall)")
        ax.legend(fontsize=7)
        paths.append(_save(fig, out / f"stage_times_{tree}.png"))
    return paths


def sweep_markdown(sweep: dict[str, Any]) -> str:
    """A sweep (:func:`~bt_grasp.tools.bench.runner.run_sweep`) as a markdown table per tree."""
    s, name = sweep["settings"], sweep["parameter"]
    lines = [f"# bt-grasp bench sweep of {_md(name)}: {_md(s['scene'])}, {s['trials_per_object']} attempts per object, seed {s['seed']}", ""]
    for tree, rs in sweep["trees"].items():
        lines += [f"## {_md(tree)}", "", f"| {_md(name)} | success | 95% CI | median generation, ms | median detection to IK, ms | MPPH |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {_md(r['value'])} | {r['successes']}/{r['attempts']} = {100 * r['success_rate']:.1f}% | "
                  f"{100 * r['success_ci95'][0]:.1f}-{100 * r['success_ci95'][1]:.1f}% | {1000 * r['median_generate_s']:.1f} | "
                  f"{1000 * r['median_decision_s']:.1f} | {r['mpph']:.0f} |" for r in rs]
        lines.append("")
    return "\n".join(lines)


def write_sweep_plots(sweep: dict[str, Any], out: Path) -> list[Path]:
    """``sweep_TREE.png``: success (with its 95% interval) against the median generation time of each value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for tree, rs in sweep["trees"].items():
        fig, ax = plt.subplots(figsize=(6, 4))
        t = [1000 * r["median_generate_s"] for r in rs]
        rate = np.array([100 * r["success_rate"] for r in rs])
        ci = np.array([[100 * r["success_ci95"][0] for r in rs], [100 * r["success_ci95"][1] for r in rs]])
        ax.errorbar(t, rate, yerr=[rate - ci[0], ci[1] - rate], marker="o", capsize=3)
        for x, y, r in zip(t, rate, rs):
            ax.annotate(f"{sweep['parameter']}={r['value']}", (x, y), textcoords="offset points", xytext=(4, -12), fontsize=7)
        ax.set_xlabel("median generation time per attempt, ms")
        ax.set_ylabel("success, %")
        ax.set_ylim(0, 100)
        ax.set_title(f"{tree}: success against the generator's budget")
        ax.grid(alpha=0.3)
        paths.append(_save(fig, out / f"sweep_{tree}.png"))
    return paths
