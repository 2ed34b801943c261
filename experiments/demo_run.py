"""Roll out a task's scripted controller over a batch of episodes; write metrics and a plot."""

from __future__ import annotations

import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from envs_mjx.demos import rollout_demo


def window_moves(achieved_goals: np.ndarray, k: int) -> np.ndarray:
    """How far the achieved goal `[..., T + 1, goal]` moves in each k-step window, `[..., T // k]`:
    the subgoal distances the scripted controller shows to be coverable in k steps."""
    waypoints = achieved_goals[..., ::k, :]  # steps 0, k, ..., T (T is a multiple of k)
    return np.linalg.norm(np.diff(waypoints, axis=-2), axis=-1)


def run(task: str, episodes: int, out: str, seed: int = 0) -> int:
    """Prints progress, writes `out/metrics.jsonl` and `out/distance.png`."""
    env = envs_mjx.make(task)
    os.makedirs(out, exist_ok=True)
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)

    def episode(key):
        state = env.reset(key)
        final, demo = rollout_demo(env, state)
        dist = envs_mjx.goal_distance(demo.achieved_goals, demo.desired_goal)
        return final.success, dist, demo.achieved_goals

    fn = jax.jit(jax.vmap(episode))
    print(f"[{task}] compiling {episodes} vmapped episodes of T={env.horizon} ...", flush=True)
    t0 = time.perf_counter()
    compiled = fn.lower(keys).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    success, dist, achieved = jax.block_until_ready(compiled(keys))
    run_s = time.perf_counter() - t0
    moves = window_moves(np.asarray(achieved), env.subgoal_period)
    steps = episodes * env.horizon
    record = {
        "task": task,
        "episodes": episodes,
        "success": float(jnp.mean(success)),
        "final_distance_mean": float(dist[:, -1].mean()),
        # per k-step window (k = the task's subgoal period): how far the demo moves the goal
        "subgoal_period": env.subgoal_period,
        "window_move_mean": float(moves.mean()),
        "window_move_max": float(moves.max()),
        "compile_s": compile_s,
        "run_s": run_s,
        "env_steps_per_s": steps / run_s,
        "backend": jax.default_backend(),
    }
    with open(os.path.join(out, "metrics.jsonl"), "a") as f:
        f.write(json.dumps(record) + "\n")
    print(
        f"[{task}] success {record['success']:.2f} over {episodes} episodes, "
        f"final distance {record['final_distance_mean']:.3f} m, compile {compile_s:.1f}s, "
        f"{record['env_steps_per_s']:.0f} env steps/s"
    )
    print(
        f"[{task}] per {env.subgoal_period}-step window the achieved goal moves "
        f"{record['window_move_mean']:.3f} on average, at most {record['window_move_max']:.3f}"
    )
    _plot(np.asarray(dist), env.distance_threshold, task, os.path.join(out, "distance.png"))
    return 0


def _plot(dist: np.ndarray, eps: float, task: str, path: str) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (pip install 'piper-jax[plot]'): no plot written")
        return
    fig, ax = plt.subplots(figsize=(5, 3.2))
    steps = np.arange(dist.shape[1])
    ax.plot(steps, dist.T, color="tab:blue", alpha=0.4, lw=1)
    ax.axhline(eps, color="tab:red", ls="--", label="eps")
    ax.set(xlabel="env step", ylabel="distance to goal (m)", title=f"{task}: scripted controller")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")
