"""Fusion: the same training step driven from a Python host loop against the fused `lax.scan`.

The host loop is written the way most RL code is: a jitted "act and step the envs" call per env
step (both levels' policies, then `env.step`, vmapped over the envs), the episode stacked on the
host, a jitted insert, then a Python `for` over jitted single gradient steps (and reward-model
steps for PIPER). The fused driver runs `steps` training steps as one jitted `lax.scan` of
`trainer.train_step`. Both run the same algorithm pieces (`trainer.parts`) on the same config.

    python -m experiments.bench_fusion --task maze --variants hier piper --steps 4 \\
        --out experiments/results/bench_fusion_cpu.json
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

import piper_jax as pj
from experiments import bench_io
from piper_jax import hierarchy, sac
from piper_jax.config import PIPER_VARIANTS
from piper_jax.train import _level_specs


def _host_functions(trainer: pj.Trainer):
    """Jitted pieces of a host-driven training step."""
    env, cfg = trainer.env, trainer.config
    low_spec, high_spec = _level_specs(cfg, env)
    centre, half = hierarchy.subgoal_scale(env)

    def choose(high, s, key):  # one env: the high level's subgoal, or the task goal (flat)
        if high_spec is None:
            return jnp.zeros(env.goal_size), s.obs["desired_goal"]
        action = sac.act(high_spec, high, s.obs["observation"], s.obs["desired_goal"], key)
        return action, centre + half * action

    def act_step(low, s, subgoal, key):  # one env: the low level acts, the env steps
        action = sac.act(low_spec, low, s.obs["observation"], subgoal, key)
        nxt = env.step(s, action)
        return nxt, action

    n_envs = cfg.num_envs
    return {
        "reset": jax.jit(jax.vmap(env.reset)),
        "choose": jax.jit(
            lambda high, s, key: jax.vmap(choose, (None, 0, 0))(
                high, s, jax.random.split(key, n_envs)
            )
        ),
        "act_step": jax.jit(
            lambda low, s, g, key: jax.vmap(act_step, (None, 0, 0, 0))(
                low, s, g, jax.random.split(key, n_envs)
            )
        ),
        "insert": jax.jit(trainer.parts.insert),
        "grad_step": jax.jit(trainer.parts.grad_step),
        "reward_step": jax.jit(trainer.parts.reward_step) if trainer.parts.reward_step else None,
        "reward_polyak": jax.jit(trainer.parts.reward_polyak)
        if trainer.parts.reward_polyak
        else None,
        "polyak": jax.jit(trainer.parts.polyak),
    }


def host_loop_step(trainer: pj.Trainer, fns: dict, state, key: jax.Array):
    """One training step from Python: per-step rollout, insert, per-update loops."""
    env, parts = trainer.env, trainer.parts
    k = env.subgoal_period
    key, k_reset = jax.random.split(key)
    s = fns["reset"](jax.random.split(k_reset, trainer.config.num_envs))
    obs, ag, actions, rewards, goals, subs = [], [], [], [], [], []
    desired = s.obs["desired_goal"]
    for t in range(env.horizon):
        key, k_t = jax.random.split(key)
        if t % k == 0:
            key, k_h = jax.random.split(key)
            sub_action, subgoal = fns["choose"](state.high, s, k_h)
            subs.append(sub_action)
        obs.append(s.obs["observation"])
        ag.append(s.obs["achieved_goal"])
        s, action = fns["act_step"](state.low, s, subgoal, k_t)
        actions.append(action)
        rewards.append(s.reward)
        goals.append(subgoal)
    obs.append(s.obs["observation"])
    ag.append(s.obs["achieved_goal"])
    stack = lambda xs: jnp.stack(xs, axis=1)
    ep = hierarchy.Episode(
        obs=stack(obs),
        ag=stack(ag),
        low_goal=stack(goals),
        action=stack(actions),
        desired_goal=desired,
        subgoal_action=stack(subs),
        env_reward=stack(rewards),
        tested=jnp.zeros((trainer.config.num_envs, env.num_subgoals), bool),
        success=s.success,
    )
    state = fns["insert"](state, ep)
    if fns["reward_step"] is not None:
        for _ in range(parts.reward_steps):
            key, k_r = jax.random.split(key)
            state, _ = fns["reward_step"](state, k_r)
        state = fns["reward_polyak"](state)
    for _ in range(parts.grad_steps):
        key, k_g = jax.random.split(key)
        state, _ = fns["grad_step"](state, k_g)
    return fns["polyak"](state)


# The host loop re-implements the rollout of these (no subgoal tests, primitives, discriminator
# or PEBBLE sessions).
HOST_LOOP_VARIANTS = ("hier", "flat", "rflat", "sac_dense", *PIPER_VARIANTS)


def bench(task: str, variant: str, steps: int, preset: str, **changes) -> dict:
    """Env steps/s and compile time of the host loop and the fused scan, one seed."""
    if variant not in HOST_LOOP_VARIANTS:
        raise SystemExit(
            f"bench fusion: variant {variant!r} not supported; use {HOST_LOOP_VARIANTS}"
        )
    make = pj.quick_config if preset == "quick" else pj.task_config
    cfg = make(task, variant, **changes)
    trainer = pj.make_train(cfg)
    hp = pj.default_hparams(task, variant, cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    env_steps = steps * cfg.num_envs * trainer.env.horizon

    fns = _host_functions(trainer)
    t0 = time.perf_counter()
    warm = jax.block_until_ready(host_loop_step(trainer, fns, state, jax.random.PRNGKey(1)))
    host_first_s = time.perf_counter() - t0  # compiles every piece once
    t0 = time.perf_counter()
    s = warm
    for i in range(steps):
        s = host_loop_step(trainer, fns, s, jax.random.PRNGKey(2 + i))
    jax.block_until_ready(s)
    host_s = time.perf_counter() - t0

    fused = lambda st: jax.lax.scan(lambda c, _: trainer.train_step(c), st, None, length=steps)
    t0 = time.perf_counter()
    compiled = jax.jit(fused).lower(state).compile()
    fused_compile_s = time.perf_counter() - t0
    warm, _ = jax.block_until_ready(compiled(state))
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(warm))
    fused_s = time.perf_counter() - t0
    return {
        "bench": "fusion",
        "task": task,
        "variant": variant,
        "preset": preset,
        "num_envs": cfg.num_envs,
        "hidden": list(cfg.hidden),
        "training_steps": steps,
        "grad_steps_per_training_step": trainer.parts.grad_steps,
        "host_first_step_s": round(host_first_s, 2),
        "host_env_steps_per_s": env_steps / host_s,
        "fused_compile_s": round(fused_compile_s, 2),
        "fused_env_steps_per_s": env_steps / fused_s,
        "speedup": host_s / fused_s,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_fusion", description=__doc__)
    parser.add_argument("--task", default="maze")
    parser.add_argument("--variants", nargs="+", default=["hier", "piper"])
    parser.add_argument("--steps", type=int, default=4, help="training steps timed per driver")
    parser.add_argument("--preset", choices=["quick", "paper"], default="quick")
    parser.add_argument("--num-envs", type=int, default=None)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    results = bench_io.Results(args.out)
    changes = {"num_envs": args.num_envs} if args.num_envs else {}
    for variant in args.variants:
        results.add(bench(args.task, variant, args.steps, args.preset, **changes))
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
