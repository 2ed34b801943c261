"""Memory: bytes of the training state per seed (parameters, optimiser states, targets, reward
model, buffers), per task and buffer size, and the seed count that fits a card.

Sizes are exact: `jax.eval_shape` of `trainer.init`, nothing allocated. With `--measure` (on a
GPU) it also runs one chunk for `--seeds` vmapped seeds and reads the device's peak bytes in use,
which adds the working memory of the step (activations, sampled batches, the rollout) to the state.
With `--program` it reads XLA's own memory plan of the compiled chunk for `--seeds` seeds (from
shapes only, so on any device, the CPU included), with the state donated, as the command line
runs it, and without: arguments, outputs, the bytes aliased between them, and temporaries.

    python -m experiments.bench_memory --out experiments/results/bench_memory.json
"""

from __future__ import annotations

import argparse

import jax

import piper_jax as pj
from experiments import bench_io
from piper_jax import sharding

COMPONENTS = ("low", "high", "reward", "pebble", "disc", "low_buffer", "high_buffer", "demo_buffer")
CARDS_GB = {"H100 80GB": 80.0, "H200 141GB": 141.0}


def _nbytes(tree) -> int:
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(tree))


def state_bytes(task: str, variant: str, **changes) -> dict:
    """Bytes per seed of each part of the training state."""
    cfg = pj.task_config(task, variant, **changes)
    trainer = pj.make_train(cfg)
    shape = jax.eval_shape(
        trainer.init, jax.random.PRNGKey(0), pj.default_hparams(task, variant, cfg)
    )
    parts = {c: _nbytes(getattr(shape, c)) for c in COMPONENTS if getattr(shape, c) is not None}
    buffers = sum(v for k, v in parts.items() if k.endswith("buffer"))
    total = _nbytes(shape)
    return {
        "task": task,
        "variant": variant,
        "changes": {k: v for k, v in changes.items()},
        "parts_mb": {k: round(v / 1e6, 2) for k, v in parts.items()},
        "networks_mb": round((total - buffers) / 1e6, 2),
        "buffers_mb": round(buffers / 1e6, 2),
        "total_mb_per_seed": round(total / 1e6, 2),
        "seeds_fitting_state_only": {card: int(gb * 1e9 // total) for card, gb in CARDS_GB.items()},
    }


def measure_peak(task: str, variant: str, seeds: int, **changes) -> dict:
    """Peak device bytes after init and one chunk of `seeds` vmapped seeds (GPU only)."""
    cfg = pj.task_config(task, variant, **{"steps_per_chunk": 1, **changes})
    trainer = pj.make_train(cfg)
    keys, hp = bench_io.seed_batch(cfg, seeds)
    state = jax.jit(jax.vmap(trainer.init))(keys, hp)
    donate = True  # as the command line runs the chunk
    chunk = sharding.member_chunk(trainer.run_chunk, donate=donate)
    state, _ = jax.block_until_ready(chunk(state))
    stats = jax.devices()[0].memory_stats() or {}
    return {
        "task": task,
        "variant": variant,
        "seeds": seeds,
        "num_envs": cfg.num_envs,
        "donated": donate,
        "peak_gb": stats.get("peak_bytes_in_use", 0) / 1e9,
        "state_gb": _nbytes(state) / 1e9,
    }


def program_memory(task: str, variant: str, seeds: int, donate: bool, **changes) -> dict:
    """XLA's memory plan of one vmapped chunk program over `seeds` seeds (nothing allocated):
    its peak is about arguments + outputs - aliased + temporaries."""
    cfg = pj.task_config(task, variant, **changes)
    trainer = pj.make_train(cfg)
    keys, hp = bench_io.seed_batch(cfg, seeds)
    state = jax.eval_shape(jax.vmap(trainer.init), keys, hp)
    fn = sharding.member_chunk(trainer.run_chunk, donate=donate)
    stats = fn.lower(state).compile().memory_analysis()
    gb = {
        name: getattr(stats, f"{name}_size_in_bytes") / 1e9
        for name in ("argument", "output", "alias", "temp")
    }
    return {
        "task": task,
        "variant": variant,
        "seeds": seeds,
        "num_envs": cfg.num_envs,
        "donated": donate,
        **{f"{name}_gb": round(v, 6) for name, v in gb.items()},
        "planned_peak_gb": round(gb["argument"] + gb["output"] - gb["alias"] + gb["temp"], 6),
        "state_gb": round(_nbytes(state) / 1e9, 6),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_memory", description=__doc__)
    parser.add_argument(
        "--tasks", nargs="+", default=["maze", "pick_place", "push", "hollow", "kitchen"]
    )
    parser.add_argument("--variant", default="piper")
    parser.add_argument("--buffer-episodes", type=int, nargs="+", default=[0, 1000])
    parser.add_argument("--measure", action="store_true", help="also measure peak (GPU)")
    parser.add_argument(
        "--program", action="store_true", help="XLA's memory plan of the chunk, donated or not"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument(
        "--num-envs", type=int, default=None, help="envs per seed (--measure, --program)"
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    results = bench_io.Results(args.out)
    for task in args.tasks:
        for episodes in args.buffer_episodes:
            changes = {"buffer_episodes": episodes} if episodes else {}
            results.add(state_bytes(task, args.variant, **changes))
        envs = {"num_envs": args.num_envs} if args.num_envs else {}
        if args.measure:
            for seeds in args.seeds:
                results.add(measure_peak(task, args.variant, seeds, **envs))
        if args.program:
            for seeds in args.seeds:
                for donate in (False, True):
                    results.add(program_memory(task, args.variant, seeds, donate, **envs))
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
