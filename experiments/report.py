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


def summarise(runs: list[str]) -> list[dict]:
    """One row per (task, variant): seeds, final success mean/std, env steps, wall time, card."""
    groups: dict[tuple[str, str], list[tuple[dict, dict]]] = defaultdict(list)
    for run in runs:
        record = read_record(run)
        task = record["config"]["task"]
        last: dict[tuple[str, int], dict] = {}
        for row in plots.read_metrics(run):
            key = (row["variant"], row["seed"])
            if key not in last or row["env_steps"] >= last[key]["env_steps"]:
                last[key] = row
        for (variant, _), row in last.items():
            groups[(task, variant)].append((row, record))
    table = []
    for (task, variant), items in sorted(groups.items()):
        success = np.array([row["success"] for row, _ in items])
        table.append(
            {
                "task": task,
                "variant": variant,
                "seeds": len(items),
                "final_success_mean": float(success.mean()),
                "final_success_std": float(success.std()),
                "env_steps": min(row["env_steps"] for row, _ in items),
                "wall_time_s": max(row["wall_time_s"] for row, _ in items),
                "card": sorted({record.get("device", "?") for _, record in items}),
            }
        )
    return table


def markdown(table: list[dict]) -> str:
    lines = [
        "| task | method | seeds | final success (mean +/- std) | env steps per seed | "
        "wall time (s) | card |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in table:
        lines.append(
            f"| {r['task']} | {r['variant']} | {r['seeds']} | "
            f"{r['final_success_mean']:.2f} +/- {r['final_success_std']:.2f} | "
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
