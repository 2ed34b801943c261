"""Stages: where a training step's time goes (simulation, reward model, SAC), timed in isolation.

For one configuration and `--seeds` vmapped seeds, each stage is jitted on its own and timed
after a warm-up, on a state whose buffers have been filled by a few real training steps:

- rollout: `num_envs` episodes of both levels acting (the simulation, with the policies' forward
  passes, and the labels' inputs collected);
- insert: normaliser statistics and the ring buffers;
- reward: `reward_steps` reward-model updates (sampling pairs, PiL labels with V_L, the
  Bradley-Terry step), PIPER variants only;
- sac: `grad_steps` gradient steps of both levels (HER sampling, learned-reward relabelling,
  critic and actor updates);
- step: the whole fused `train_step`, to compare with the sum;
- physics (reported apart, it is part of the rollout): the same env steps with a fixed action
  and no policies, to split the rollout between simulation and the policies' forward passes.

`--flops` adds XLA's FLOP count of one call of the SAC gradient step (both levels) and of the
reward-model update, each compiled on its own for one seed (the cost analysis does not count
loops reliably), and the FLOP/s the timed stages achieve with them.

    python -m experiments.bench_stages --task maze --variant piper --seeds 1 8 --preset quick

`--rollout-only` times just the rollout and its physics (no updates are compiled, so a row at the
paper's size costs seconds of compile instead of minutes): for comparing XLA flags or solver
settings on the part that bounds a GPU training step.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

import piper_jax as pj
from experiments import bench_io, run_dir


def with_env(cfg: pj.TrainConfig, env_set: dict) -> pj.TrainConfig:
    """`cfg` with `env_set` on top of its own env overrides (a preset's stay unless named)."""
    merged = {**dict(cfg.env_overrides), **env_set}
    return cfg.with_overrides(env_overrides=tuple(merged.items()))


def bench(
    task: str,
    variant: str,
    seeds: int,
    preset: str,
    rollout_only: bool = False,
    env_set: dict | None = None,
    flops: bool = False,
    **changes,
) -> dict:
    """One row; `env_set` overrides env settings on top of the preset's own (the quick maze's
    layout), `changes` are TrainConfig fields."""
    make = pj.quick_config if preset == "quick" else pj.task_config
    cfg = with_env(make(task, variant, **changes), env_set or {})
    trainer = pj.make_train(cfg)
    parts = trainer.parts
    keys, hp = bench_io.seed_batch(cfg, seeds)
    state = jax.jit(jax.vmap(trainer.init))(keys, hp)
    n, env = cfg.num_envs, trainer.env

    def rollout(s):
        ks = jax.random.split(s.key, n)
        return jax.vmap(lambda k: trainer.episode(s, k, False))(ks)

    episodes = jax.jit(jax.vmap(rollout))

    def physics(s):
        """The rollout's env steps alone (a fixed action, no policies): its physics share."""

        def one(key):
            # the rollout's loop structure (k low steps inside n high steps, per-step outputs
            # stacked): XLA compiles other shapes of the same loop differently (on the CPU, a
            # flat loop without outputs ran 1.5x slower)
            def low(e, _):
                nxt = env.step(e, jnp.zeros((env.action_size,), jnp.float32))
                return nxt, (e.obs["observation"], e.obs["achieved_goal"], nxt.reward)

            def high(e, _):
                return jax.lax.scan(low, e, None, length=env.subgoal_period)

            return jax.lax.scan(high, env.reset(key), None, length=env.num_subgoals)[1]

        return jax.vmap(one)(jax.random.split(s.key, n))

    def scan_of(fn, count):
        def run(s):
            ks = jax.random.split(s.key, count)
            return jax.lax.scan(lambda c, k: fn(c, k), s, ks)[0]

        return jax.jit(jax.vmap(run))

    head = {
        "bench": "stages",
        "task": task,
        "variant": variant,
        "preset": preset,
        "seeds": seeds,
        "num_envs": n,
        "env_overrides": dict(cfg.env_overrides),
        "env": run_dir.env_config_to_json(env),
    }
    if not rollout_only:
        step = jax.jit(jax.vmap(trainer.train_step))
        for _ in range(2):  # fill the buffers so that sampling reads real episodes
            state, _ = step(state)
    rollout_s = bench_io.best_time(episodes, state)
    # part of the rollout, so outside the sum of parts
    physics_s = bench_io.best_time(jax.jit(jax.vmap(physics)), state)
    split = {
        "rollout_s": round(rollout_s, 5),
        "rollout_physics_only_s": round(physics_s, 5),
        "physics_share_of_rollout": round(physics_s / rollout_s, 3),
        "rollout_ms_per_env_step": round(1e3 * rollout_s / env.horizon, 3),
    }
    if rollout_only:
        return {**head, "bench": "rollout", **split}
    updates = update_stages(parts)
    times = {
        "rollout": rollout_s,
        "insert": bench_io.best_time(jax.jit(jax.vmap(parts.insert)), state, episodes(state)),
        **{name: bench_io.best_time(scan_of(fn, n), state) for name, (fn, n) in updates.items()},
        "step": bench_io.best_time(step, state),
    }
    parts_sum = sum(v for k, v in times.items() if k != "step")
    counted = {"flops": stage_flops(updates, state, times, seeds)} if flops else {}
    return {
        **head,
        **counted,
        "seconds": {k: round(v, 5) for k, v in times.items()},
        "share_of_parts": {k: round(v / parts_sum, 3) for k, v in times.items() if k != "step"},
        "step_vs_sum_of_parts": round(times["step"] / parts_sum, 3),
        **split,
    }


def update_stages(parts) -> dict:
    """The update stages of a training step: name -> (one call's function, calls per step)."""
    stages = {"sac": (parts.grad_step, parts.grad_steps)}
    if parts.reward_step is not None:
        stages["reward"] = (parts.reward_step, parts.reward_steps)
    return stages


def stage_flops(updates: dict, state, times: dict, seeds: int) -> dict:
    """XLA's FLOPs per call of each of `updates` (`update_stages`) for seed 0's slice of
    `state`, and the FLOP/s their timed stages (`times`, `seeds` seeds each running `count`
    calls) achieve."""
    one = jax.tree.map(lambda x: x[0], state)
    key = jax.random.PRNGKey(0)
    out = {}
    for name, (fn, count) in updates.items():
        flops = bench_io.xla_flops(jax.jit(fn).lower(one, key).compile())
        out[name] = {"flops_per_call": flops, "calls_per_step_per_seed": count}
        if flops:
            out[name]["achieved_flops_per_s"] = flops * count * seeds / times[name]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_stages", description=__doc__)
    parser.add_argument("--task", default="maze")
    parser.add_argument("--variant", default="piper")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--preset", choices=["quick", "paper"], default="quick")
    parser.add_argument("--num-envs", type=int, default=None)
    parser.add_argument("--rollout-only", action="store_true", help="time the rollout alone")
    parser.add_argument(
        "--env-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env config override, e.g. solver_iterations=1 (repeatable)",
    )
    parser.add_argument(
        "--flops", action="store_true", help="count FLOPs of the SAC and reward-model steps"
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    changes = {"num_envs": args.num_envs} if args.num_envs else {}
    env_set = dict(bench_io.parse_override(i) for i in args.env_set)
    results = bench_io.Results(args.out)
    for seeds in args.seeds:
        row = bench(
            args.task,
            args.variant,
            seeds,
            args.preset,
            args.rollout_only,
            env_set,
            flops=args.flops,
            **changes,
        )
        results.add(row)
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
