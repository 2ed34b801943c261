"""Success curves in the paper's style: mean +/- std over seeds against environment steps."""

from __future__ import annotations

import json
import os
from collections import defaultdict

import numpy as np


def read_metrics(run_dir: str) -> list[dict]:
    """The rows of `run_dir/metrics.jsonl`."""
    with open(os.path.join(run_dir, "metrics.jsonl")) as f:
        return [json.loads(line) for line in f if line.strip()]


def curves(rows: list[dict]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """variant -> (env steps, mean success, std success) over seeds."""
    by = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by[r["variant"]][r["env_steps"]].append(r["success"])
    out = {}
    for variant, points in by.items():
        steps = np.array(sorted(points))
        vals = [np.asarray(points[s]) for s in steps]
        out[variant] = (
            steps,
            np.array([v.mean() for v in vals]),
            np.array([v.std() for v in vals]),
        )
    return out


def _steps_label(x: float, _pos: int) -> str:
    """Tick text for an env-step count: 0, 500, 50k, 1.5M (full numbers overlap)."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:g}{suffix}"
    return f"{x:g}"


def success_plot(run_dirs: list[str], path: str, title: str | None = None) -> bool:
    """Writes the success plot of one or more runs; False if matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker
    except ImportError:
        print("matplotlib is not installed (pip install 'piper-jax[plot]'): no plot written")
        return False
    rows = [r for d in run_dirs for r in read_metrics(d)]
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for variant, (steps, mean, std) in sorted(curves(rows).items()):
        ax.plot(steps, mean, label=variant)
        ax.fill_between(steps, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), alpha=0.25)
    ax.set(xlabel="environment steps (per seed)", ylabel="success rate", ylim=(-0.02, 1.02))
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(_steps_label))
    if title:
        ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True
