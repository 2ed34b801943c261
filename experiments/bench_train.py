"""Trainer throughput: SAC updates/s against vmapped seeds and precision, and whole training steps.

1. SAC updates: one level's `sac.update` (actor + twin critics, the paper's 3 x 512, batch 1024) in
   a jitted scan, vmapped over 1, 8, 64 seeds, at matmul precision "highest" (true float32) and
   "default" (TF32 on Hopper), and "bf16" (bfloat16 compute, float32 parameters). FLOPs per
   update are XLA's count of the compiled program; the card's matmul rate is measured in the
   same run (an 8192^3 product, bf16 and f32).
2. Training steps: `run_chunk` of the paper's maze configuration (HIER), vmapped over seeds:
   env steps/s per seed and summed over seeds, compile time apart.

    python -m experiments.bench_train --seeds 1 8 64 --out experiments/results/bench_train.json
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

import piper_jax as pj
from experiments import bench_io
from piper_jax import sac, sharding


def _timed(fn, *args, repeats: int = 3) -> tuple[float, float, object]:
    """(compile seconds, best run seconds, compiled) of a jitted `fn(*args)`."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    return compile_s, bench_io.best_time(compiled, *args, repeats=repeats), compiled


def matmul_rate(dtype, n: int = 8192) -> float:
    """Measured FLOP/s of an n^3 matrix product in `dtype`."""
    a = jax.random.normal(jax.random.PRNGKey(0), (n, n), dtype)
    b = jax.random.normal(jax.random.PRNGKey(1), (n, n), dtype)
    fn = lambda a, b: (a @ b).sum()
    _, best, _ = _timed(fn, a, b, repeats=5)
    return 2 * n**3 / best


def bench_updates(
    seeds: int,
    precision: str,
    updates: int = 50,
    batch: int = 1024,
    hidden: tuple[int, ...] = (512, 512, 512),
) -> dict:
    """Seed-updates/s of one SAC level (maze low level sizes) vmapped over `seeds`."""
    spec = sac.SACSpec(
        obs_size=113,
        goal_size=3,
        action_size=4,
        hidden=hidden,
        activation="relu",
        gamma=0.99,
        q_min=-100.0,
        q_max=0.0,
        norm_eps=0.01,
        norm_clip=5.0,
        obs_clip=200.0,
        dtype="bfloat16" if precision == "bf16" else "float32",
    )
    hp = pj.default_hparams("maze")

    def run(key):
        state = sac.init(spec, key, hp.entropy_coef)
        k = jax.random.split(key, 4)
        tr = sac.Transition(
            obs=jax.random.normal(k[0], (batch, 113)),
            goal=jax.random.normal(k[1], (batch, 3)),
            action=jax.random.uniform(k[2], (batch, 4), minval=-1, maxval=1),
            reward=-jnp.ones((batch,)),
            next_obs=jax.random.normal(k[3], (batch, 113)),
        )

        def body(s, kk):
            s, m = sac.update(spec, s, tr, kk, hp, jnp.float32(0.0))
            return s, m["critic_loss"]

        return jax.lax.scan(body, state, jax.random.split(key, updates))[1]

    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    with jax.default_matmul_precision("default" if precision == "bf16" else precision):
        compile_s, best, _ = _timed(jax.vmap(run), keys)
        flops = _single_update_flops(spec, hp, batch)
    rate = seeds * updates / best
    return {
        "bench": "sac_update",
        "seeds": seeds,
        "precision": precision,
        "batch": batch,
        "compile_s": round(compile_s, 2),
        "seed_updates_per_s": rate,
        "flops_per_update": flops,
        "achieved_flops": flops * rate if flops else None,
    }


def _single_update_flops(spec: sac.SACSpec, hp, batch: int) -> float | None:
    """XLA's FLOP count of one un-scanned, un-vmapped `sac.update` (loops are not counted
    reliably by the cost analysis, so the update is compiled on its own)."""
    state = jax.eval_shape(lambda: sac.init(spec, jax.random.PRNGKey(0), hp.entropy_coef))
    tr = sac.Transition(
        obs=jax.ShapeDtypeStruct((batch, spec.obs_size), jnp.float32),
        goal=jax.ShapeDtypeStruct((batch, spec.goal_size), jnp.float32),
        action=jax.ShapeDtypeStruct((batch, spec.action_size), jnp.float32),
        reward=jax.ShapeDtypeStruct((batch,), jnp.float32),
        next_obs=jax.ShapeDtypeStruct((batch, spec.obs_size), jnp.float32),
    )
    fn = lambda s, t, k: sac.update(spec, s, t, k, hp, jnp.float32(0.0))
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    return bench_io.xla_flops(jax.jit(fn).lower(state, tr, key).compile())


def bench_training(
    seeds: int, precision: str, chunk_steps: int = 4, variant: str = "piper", **changes
) -> dict:
    """Env steps/s of the paper's maze training step (PIPER by default), vmapped over `seeds`."""
    if precision == "bf16":
        changes = {**changes, "compute_dtype": "bfloat16"}
    else:
        changes = {**changes, "matmul_precision": precision}
    cfg = pj.task_config(
        "maze", variant, steps_per_chunk=chunk_steps, total_env_steps=10**6, **changes
    )
    trainer = pj.make_train(cfg)
    keys, hp = bench_io.seed_batch(cfg, seeds)
    # the config carries the precision into every traced function
    state = jax.jit(jax.vmap(trainer.init))(keys, hp)
    t0 = time.perf_counter()
    compiled = sharding.member_chunk(trainer.run_chunk).lower(state).compile()
    compile_s = time.perf_counter() - t0
    state, _ = jax.block_until_ready(compiled(state))
    t0 = time.perf_counter()
    state, _ = jax.block_until_ready(compiled(state))
    run_s = time.perf_counter() - t0
    per_seed = trainer.env_steps_per_chunk / run_s
    return {
        "bench": "train_step",
        "task": "maze",
        "variant": variant,
        "num_envs": cfg.num_envs,
        "seeds": seeds,
        "precision": precision,
        "compile_s": round(compile_s, 2),
        "env_steps_per_s_per_seed": per_seed,
        "seed_env_steps_per_s": per_seed * seeds,
        "training_steps_per_s": chunk_steps / run_s,
        "grad_steps_per_training_step": cfg.updates_per_episode * cfg.num_envs,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_train", description=__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--train-seeds", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--precisions", nargs="+", default=["highest", "default", "bf16"])
    parser.add_argument(
        "--train-precisions",
        nargs="+",
        default=None,
        help="training-step rows; default: --precisions",
    )
    parser.add_argument("--variants", nargs="+", default=["piper", "hier"])
    parser.add_argument("--num-envs", type=int, default=1, help="envs per seed in training")
    parser.add_argument("--hidden", type=int, nargs="+", default=[512, 512, 512])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--updates", type=int, default=50)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    hidden = tuple(args.hidden)
    meta = bench_io.run_meta()
    if jax.default_backend() == "gpu":
        meta["matmul_bf16_flops"] = matmul_rate(jnp.bfloat16)
        with jax.default_matmul_precision("highest"):
            meta["matmul_f32_highest_flops"] = matmul_rate(jnp.float32)
        with jax.default_matmul_precision("default"):
            meta["matmul_f32_default_flops"] = matmul_rate(jnp.float32)
    results = bench_io.Results(args.out, meta)
    for precision in args.precisions:
        for seeds in args.seeds:
            results.add(bench_updates(seeds, precision, args.updates, args.batch, hidden))
    small = (
        {}
        if hidden == (512, 512, 512)
        else {
            "hidden": hidden,
            "reward_hidden": hidden,
            "low_batch_size": args.batch,
            "demo_batch_size": min(128, args.batch // 2),
        }
    )
    for variant in args.variants:
        for precision in args.train_precisions or args.precisions:
            for seeds in args.train_seeds:
                results.add(
                    bench_training(
                        seeds, precision, variant=variant, num_envs=args.num_envs, **small
                    )
                )
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
