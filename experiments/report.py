"""`piper-jax report`: collect sweeps into `experiments/results/<task>/` with a plot per task and
a table of final success (mean +/- std over seeds) per task and method.

Only small files are copied (each run's `metrics.jsonl`, or `metrics.jsonl.gz`, and
`config.json`, never checkpoints).
The table also gives each run's wall time (its last metrics row) and the card it ran on.

    piper-jax report runs/sweep_a runs/sweep_b --out experiments/results
"""

from __future__ import annotations

import json
import os
import shutil
from collections import defaultdict

import numpy as np

from experiments import plots
from experiments.errors import UsageError


def find_runs(roots: list[str]) -> list[str]:
    """Every run directory (one holding its metrics and `config.json`) under `roots`."""
    found = []
    for root in roots:
        hits = [
            d
            for d, _, files in os.walk(root)
            if plots.holds_metrics(files) and "config.json" in files
        ]
        if not hits:
            raise UsageError(f"{root!r} holds no run directory (no metrics.jsonl)")
        found.extend(sorted(hits))
    return found


def read_record(run: str) -> dict:
    """A run folder's config.json."""
    with open(os.path.join(run, "config.json")) as f:
        return json.load(f)


def largest_fall(success: list[float]) -> float:
    """How far one seed's success curve (in env-step order) ever fell below its best earlier
    evaluation: 0 for a curve that never falls. A final value hides a run that learned, lost it
    and half recovered: the training instability the paper says its target networks reduce
    (its PIPER-No-Target ablation)."""
    best, fall = float("-inf"), 0.0
    for value in success:
        best = max(best, value)
        fall = max(fall, best - value)
    return fall


def summarise(runs: list[str], until: int | None = None) -> list[dict]:
    """One row per (task, variant): seeds, final success mean/std, the mean over seeds of each
    seed's largest fall (`largest_fall`), env steps, wall time, card; with `until`, of the
    evaluations at or before that many env steps only (a run past the budget read at it)."""
    groups: dict[tuple[str, str], list[tuple[dict, dict, float]]] = defaultdict(list)
    for run in runs:
        record = read_record(run)
        task = record["config"]["task"]
        # (variant, seed) -> env steps -> row; of two rows at one env step (a resumed run's
        # repeat) the later in the file counts
        curves: dict[tuple[str, int], dict[int, dict]] = defaultdict(dict)
        for row in plots.read_metrics(run):
            if until is None or row["env_steps"] <= until:
                curves[(row["variant"], row["seed"])][row["env_steps"]] = row
        for (variant, _), by_step in curves.items():
            rows = [by_step[steps] for steps in sorted(by_step)]
            fall = largest_fall([row["success"] for row in rows])
            groups[(task, variant)].append((rows[-1], record, fall))
    table = []
    for (task, variant), items in sorted(groups.items()):
        success = np.array([row["success"] for row, _, _ in items])
        table.append(
            {
                "task": task,
                "variant": variant,
                "seeds": len(items),
                "final_success_mean": float(success.mean()),
                "final_success_std": float(success.std()),
                "largest_fall_mean": float(np.mean([fall for _, _, fall in items])),
                "env_steps": min(row["env_steps"] for row, _, _ in items),
                "wall_time_s": max(row["wall_time_s"] for row, _, _ in items),
                "card": sorted({record.get("device", "?") for _, record, _ in items}),
            }
        )
    return table


def markdown(table: list[dict]) -> str:
    lines = [
        "| task | method | seeds | final success (mean +/- std) | largest fall (mean) | "
        "env steps per seed | wall time (s) | card |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        lines.append(
            f"| {r['task']} | {r['variant']} | {r['seeds']} | "
            f"{r['final_success_mean']:.2f} +/- {r['final_success_std']:.2f} | "
            f"{r['largest_fall_mean']:.2f} | "
            f"{r['env_steps']:,} | {r['wall_time_s']:.0f} | {', '.join(r['card'])} |"
        )
    return "\n".join(lines) + "\n"


def run(roots: list[str], out: str) -> int:
    """Copies the runs' small files into `out/<task>/`, plots each task, writes the summary."""
    runs = find_runs(roots)
    by_task: dict[str, list[str]] = defaultdict(list)
    source: dict[str, str] = {}  # destination folder -> the run copied there
    for run_dir in runs:
        record = read_record(run_dir)
        task = record["config"]["task"]
        name = "+".join(sorted({m[0] for m in record["members"]}))
        host = record.get("host", {"index": 0, "count": 1})
        if host["count"] > 1:  # one folder per host of a multi-host run
            name = f"{name}-host{host['index']}"
        dest = os.path.join(out, task, name)
        if dest in source:  # one would overwrite the other's files
            raise UsageError(
                f"{source[dest]!r} and {run_dir!r} are both {task}/{name}: report them with "
                "separate --out folders"
            )
        source[dest] = run_dir
        os.makedirs(dest, exist_ok=True)
        metrics = os.path.basename(plots.metrics_file(run_dir))
        if not os.path.samefile(run_dir, dest):
            for other in set(plots.METRICS_FILES) - {metrics}:  # else it would be read instead
                if os.path.exists(os.path.join(dest, other)):
                    os.remove(os.path.join(dest, other))
        for f in (metrics, "config.json"):
            src, dst = os.path.join(run_dir, f), os.path.join(dest, f)
            if not (os.path.exists(dst) and os.path.samefile(src, dst)):  # report in place
                shutil.copy(src, dst)
        by_task[task].append(dest)
    for task, dirs in sorted(by_task.items()):
        plots.success_plot(dirs, os.path.join(out, task, "success.png"), title=task)
    table = summarise([d for dirs in by_task.values() for d in dirs])
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(table, f, indent=1)
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write(markdown(table))
    print(markdown(table), end="")
    print(f"wrote {len(runs)} runs of {len(by_task)} task(s) under {out}")
    return 0
