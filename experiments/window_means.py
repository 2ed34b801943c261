"""Means of logged metrics over a window of env steps, per variant and per seed.

`python -m experiments.window_means --run DIR [DIR ...] --from 150000 --to 320000 --keys
success low_subgoal_success high_subgoal_distance` reads each run's metrics (plain or gzipped)
and prints, per run and variant, each key's mean over the seeds' evaluations inside the window,
then each seed's own mean: how RESULTS.md compares methods over a stretch of training rather
than at one evaluation, where a single evaluation of 50 episodes is noisy.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict

from experiments.plots import metrics_file, read_metrics


def window_means(
    rows: list[dict], keys: list[str], start: float, end: float
) -> dict[str, dict[str, dict]]:
    """`{variant: {key: {"mean", "count", "seeds": {seed: mean}}}}` over the rows with `start <=
    env_steps <= end` that log the key; the overall mean weighs every (seed, evaluation) alike.
    Rows without a variant (single-variant runs) count as variant "-"; keys a variant never logs
    in the window are left out."""
    values: dict[str, dict[str, dict[int, list[float]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    keys = list(dict.fromkeys(keys))  # a key named twice counts once
    for row in rows:
        if not start <= row.get("env_steps", -1) <= end:
            continue
        for key in keys:
            value = row.get(key)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if number and math.isfinite(value):
                values[row.get("variant", "-")][key][row.get("seed", 0)].append(float(value))
    out: dict[str, dict[str, dict]] = {}
    for variant, by_key in values.items():
        out[variant] = {}
        for key, by_seed in by_key.items():
            every = [v for seed_values in by_seed.values() for v in seed_values]
            out[variant][key] = {
                "mean": sum(every) / len(every),
                "count": len(every),
                "seeds": {s: sum(v) / len(v) for s, v in sorted(by_seed.items())},
            }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", nargs="+", required=True, help="run folders (metrics.jsonl[.gz])")
    parser.add_argument("--from", dest="start", type=int, default=0, help="first env step")
    parser.add_argument("--to", dest="end", type=int, help="last env step (default: the end)")
    parser.add_argument("--keys", nargs="+", default=["success"], help="metric names")
    parser.add_argument("--json", help="also write the means here")
    args = parser.parse_args(argv)
    end = args.end if args.end is not None else math.inf
    span = f"{args.start:,}-{args.end:,}" if args.end is not None else f"{args.start:,} on"
    if args.start > end:
        print(f"error: --from {args.start} is after --to {args.end}", file=sys.stderr)
        return 2
    result = {}
    for run in args.run:
        rows = read_metrics(run) if metrics_file(run) else []
        if not rows:
            print(f"error: no metrics in {run}", file=sys.stderr)
            return 2
        means = window_means(rows, args.keys, args.start, end)
        result[run] = means
        if not means:
            print(f"{run}: none of {' '.join(args.keys)} logged in env steps {span}")
        for variant, by_key in means.items():
            print(f"{run} [{variant}], env steps {span}:")
            for key in dict.fromkeys(args.keys):
                if key not in by_key:
                    print(f"  {key}: not logged in the window")
                    continue
                m = by_key[key]
                seeds = " ".join(f"{seed}: {v:.3f}" for seed, v in m["seeds"].items())
                print(f"  {key}: {m['mean']:.3f} over {m['count']} evaluations (seeds: {seeds})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
