"""`piper-jax compare A B`: do two runs' metrics agree, and where do they first part?

Two runs of one command and key give the same rows bit for bit on the CPU; on a GPU they part
in the last bits unless `--deterministic` was given, and an RL run amplifies that into
different curves. This reads both runs' metrics (plain or gzipped) and reports, per metric, the
largest difference over the rows both have, and the first row (in env steps) where any metric
differs by more than the tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from experiments.errors import UsageError
from experiments.plots import read_metrics

# timings differ between any two runs; they are not what a run computes
VOLATILE = ("wall_time_s", "env_steps_per_s")
KEY = ("env_steps", "variant", "seed")  # what matches a row of one run with the other's
Row = tuple[int, str, int]  # (env steps, variant, seed)


@dataclass(frozen=True)
class Comparison:
    """What `compare` found: rows in both, rows in one only, each metric's largest difference,
    and the first (row, metric) past the tolerance."""

    common: int
    only_a: int
    only_b: int
    largest: dict[str, float]
    first: tuple[Row, str, float, float] | None


def _keyed(rows: list[dict], name: str = "a run") -> dict[Row, dict]:
    """Rows by (env steps, variant, seed); a row without them, or one that repeats, is refused
    (a run's metrics have one row per evaluation and member)."""
    keyed: dict[Row, dict] = {}
    for i, r in enumerate(rows):
        missing = [k for k in KEY if k not in r]
        if missing:
            raise UsageError(f"{name}: metrics row {i + 1} has no {', '.join(missing)}")
        key = tuple(r[k] for k in KEY)
        if key in keyed:
            raise UsageError(f"{name}: two metrics rows for {key[1]} seed {key[2]} at {key[0]:,}")
        keyed[key] = r
    return keyed


def _difference(x, y) -> float:
    """|x - y| for numbers (0 for two NaNs, inf for one); 0 or inf for anything else."""
    if isinstance(x, bool | int | float) and isinstance(y, bool | int | float):
        x, y = float(x), float(y)
        if math.isnan(x) or math.isnan(y):
            return 0.0 if math.isnan(x) and math.isnan(y) else math.inf
        return abs(x - y)
    return 0.0 if x == y else math.inf


def compare(
    rows_a: list[dict], rows_b: list[dict], tolerance: float = 0.0, names=("A", "B")
) -> Comparison:
    """The two runs' rows matched by (env steps, variant, seed), compared metric by metric."""
    a, b = _keyed(rows_a, names[0]), _keyed(rows_b, names[1])
    common = sorted(a.keys() & b.keys())
    largest: dict[str, float] = {}
    first = None
    for key in common:
        for name in sorted((a[key].keys() | b[key].keys()) - set(VOLATILE) - set(KEY)):
            x, y = a[key].get(name), b[key].get(name)
            d = _difference(x, y)
            largest[name] = max(largest.get(name, 0.0), d)
            if first is None and d > tolerance:
                first = (key, name, x, y)
    return Comparison(
        len(common), len(a.keys() - b.keys()), len(b.keys() - a.keys()), largest, first
    )


def run(run_a: str, run_b: str, tolerance: float = 0.0) -> int:
    """Prints the comparison; 0 if the rows agree within `tolerance` (and both have the same
    rows), 1 if not, as `diff` does."""
    try:
        rows_a, rows_b = read_metrics(run_a), read_metrics(run_b)
    except FileNotFoundError as err:
        raise UsageError(f"no metrics in {err.args[0]!r} (compare takes two run folders)") from None
    for run, rows in ((run_a, rows_a), (run_b, rows_b)):
        if not rows:
            raise UsageError(f"no metrics rows in {run!r}")
    c = compare(rows_a, rows_b, tolerance, (run_a, run_b))
    print(f"{c.common} rows in both, {c.only_a} only in {run_a}, {c.only_b} only in {run_b}")
    if c.first is None and (c.only_a or c.only_b or not c.common):
        what = "the rows they share agree" if c.common else "no rows in common"
        print(f"{what}, but the runs hold different rows")
    elif c.first is None:
        print("identical" if not any(c.largest.values()) else f"agree within {tolerance:g}")
    else:
        (steps, variant, seed), name, x, y = c.first
        print(
            f"first difference at {steps:,} env steps, {variant} seed {seed}: {name} {x!r} vs {y!r}"
        )
        worst = sorted(c.largest.items(), key=lambda kv: -kv[1])[:5]
        print("largest differences: " + ", ".join(f"{k} {v:.3g}" for k, v in worst if v > 0))
    return 0 if c.first is None and c.common and not (c.only_a or c.only_b) else 1
