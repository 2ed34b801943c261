"""What every benchmark script shares: the run's metadata and raw rows saved as they come."""

from __future__ import annotations

import ast
import datetime
import json
import os
import time

import jax

import piper_jax as pj


def run_meta() -> dict:
    """Date, device kind and jax version of this run."""
    dev = jax.devices()[0]
    return {
        "date": datetime.date.today().isoformat(),
        "device": getattr(dev, "device_kind", dev.platform),
        "jax": jax.__version__,
        # flags change what is measured (e.g. command buffers); "" when none were set
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def parse_override(item: str) -> tuple[str, object]:
    """`key=value` -> (key, value as a Python literal where it parses as one)."""
    key, sep, text = item.partition("=")
    if not sep:
        raise SystemExit(f"--env-set expects key=value, got {item!r}")
    try:
        return key, ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return key, text


def peak_memory_bytes() -> int | None:
    """The first device's peak bytes in use so far in this process (None where the backend does
    not report it, e.g. the CPU)."""
    stats = jax.devices()[0].memory_stats()
    return None if not stats else stats.get("peak_bytes_in_use")


def xla_flops(compiled) -> float | None:
    """XLA's FLOP count of a compiled program, or None where the backend gives none. Loops
    are not counted reliably, so count one un-scanned call and multiply."""
    try:
        cost = compiled.cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        return float(cost.get("flops", 0.0)) or None
    except Exception:  # some backends and versions raise instead of returning nothing
        return None


def seed_batch(cfg: pj.TrainConfig, seeds: int) -> tuple[jax.Array, pj.HParams]:
    """Keys and stacked default hparams for `seeds` vmapped copies of `cfg`'s run."""
    hp = pj.stack_hparams([pj.default_hparams(cfg.task, cfg.variant, cfg)] * seeds)
    return jax.random.split(jax.random.PRNGKey(0), seeds), hp


def best_time(fn, *args, repeats: int = 3) -> float:
    """Best wall time of `fn(*args)` over `repeats` runs after one warm-up, results awaited."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


class Results:
    """The rows of one benchmark run: each printed as JSON (unless `echo=False`) and the file
    rewritten after every row, so a run cut short keeps what it measured."""

    def __init__(self, out: str | None, meta: dict | None = None):
        self.out, self.meta, self.rows = out, meta or run_meta(), []
        print(json.dumps(self.meta), flush=True)

    def add(self, row: dict, echo: bool = True) -> dict:
        self.rows.append(row)
        if echo:
            print(json.dumps(row), flush=True)
        if self.out:
            os.makedirs(os.path.dirname(os.path.abspath(self.out)), exist_ok=True)
            with open(self.out, "w") as f:
                json.dump({"meta": self.meta, "rows": self.rows}, f, indent=1)
        return row
