"""Seeds: wall time of whole training runs against the number of vmapped seeds, compile included.

Each row is one `jax.jit(jax.vmap(trainer.train))` call (init, every chunk, the in-jit
evaluations) for `seeds` seeds of `task` at the paper's settings, timed from the first trace to
the result on the host; compile time is also reported apart. Targets (issue #7): 10 seeds of
PIPER at the paper's maze budget (6.75e5 env steps each) in under 3 minutes on one H100/H200,
compile included; all five tasks x 5 seeds in under 15 minutes.

    python -m experiments.bench_seeds --tasks maze --seeds 1 4 10 16 64 --out results.json

With `--chunks N`, each row times N chunks after a warm-up one and projects the whole budget's
wall time (marked `seeds_projected`), so a row at the paper's size fits a 10-minute GPU call.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

import piper_jax as pj
from experiments import bench_io, run_dir
from piper_jax import sharding


def _head(bench: str, trainer: pj.Trainer, seeds: int) -> dict:
    """What both row kinds start with; "env" says which physics (solver settings) was timed."""
    cfg = trainer.config
    return {
        "bench": bench,
        "task": cfg.task,
        "variant": cfg.variant,
        "seeds": seeds,
        "num_envs": cfg.num_envs,
        "env": run_dir.env_config_to_json(trainer.env),
        "env_steps_per_seed": trainer.num_chunks * trainer.env_steps_per_chunk,
    }


def bench(task: str, variant: str, seeds: int, **changes) -> dict:
    """Wall time, compile time and seed-env-steps/s of one whole vmapped run."""
    cfg = pj.task_config(task, variant, **changes)
    trainer = pj.make_train(cfg)
    keys, hp = bench_io.seed_batch(cfg, seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(trainer.train)).lower(keys, hp).compile()
    compile_s = time.perf_counter() - t0
    _, metrics = compiled(keys, hp)
    success = np.asarray(jax.device_get(metrics["eval_success"]))  # [seeds, chunks]
    wall_s = time.perf_counter() - t0
    env_steps = trainer.num_chunks * trainer.env_steps_per_chunk
    return {
        **_head("seeds", trainer, seeds),
        "compile_s": round(compile_s, 1),
        "wall_s_with_compile": round(wall_s, 1),
        "seed_env_steps_per_s": seeds * env_steps / (wall_s - compile_s),
        "final_success_mean": float(success[:, -1].mean()),
        "peak_device_bytes": bench_io.peak_memory_bytes(),
    }


def bench_chunks(task: str, variant: str, seeds: int, chunks: int, **changes) -> dict:
    """Like `bench`, but times only the first `chunks` chunks of the run and projects the
    budget's wall time from them (compile + all chunks at the measured rate): a full-size
    measurement that fits a short GPU call. Buffers are sized for the whole budget, as in a
    real run, so sampling costs what it would."""
    cfg = pj.task_config(task, variant, **changes)
    trainer = pj.make_train(cfg)
    keys, hp = bench_io.seed_batch(cfg, seeds)
    t0 = time.perf_counter()
    init = jax.jit(jax.vmap(trainer.init)).lower(keys, hp).compile()
    state = jax.block_until_ready(init(keys, hp))
    chunk = sharding.member_chunk(trainer.run_chunk).lower(state).compile()
    compile_s = time.perf_counter() - t0
    state, _ = jax.block_until_ready(chunk(state))  # the first chunk: warm-up, not timed
    t1 = time.perf_counter()
    for _ in range(chunks):
        state, metrics = chunk(state)
    jax.block_until_ready(metrics)
    per_chunk = (time.perf_counter() - t1) / chunks
    return {
        **_head("seeds_projected", trainer, seeds),
        "chunks_timed": chunks,
        "chunks_in_budget": trainer.num_chunks,
        "compile_s": round(compile_s, 1),
        "seconds_per_chunk": round(per_chunk, 3),
        "projected_wall_s_with_compile": round(compile_s + per_chunk * trainer.num_chunks, 1),
        "seed_env_steps_per_s": seeds * trainer.env_steps_per_chunk / per_chunk,
        # the process's peak so far: rows run in increasing seeds give each row's own peak
        "peak_device_bytes": bench_io.peak_memory_bytes(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_seeds", description=__doc__)
    parser.add_argument("--tasks", nargs="+", default=["maze"])
    parser.add_argument("--variant", default="piper")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 4, 16, 64])
    parser.add_argument("--num-envs", type=int, default=None)
    parser.add_argument("--total-steps", type=int, default=None, help="default: the paper's")
    parser.add_argument(
        "--chunks",
        type=int,
        default=0,
        help="time only this many chunks after a warm-up one and project the budget (0: whole run)",
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    changes = {}
    if args.num_envs:
        changes["num_envs"] = args.num_envs
    if args.total_steps:
        changes["total_env_steps"] = args.total_steps
    results = bench_io.Results(args.out)
    for task in args.tasks:
        for seeds in args.seeds:
            if args.chunks:
                results.add(bench_chunks(task, args.variant, seeds, args.chunks, **changes))
            else:
                results.add(bench(task, args.variant, seeds, **changes))
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
