"""Scripted demonstrations: roll out a task's `demo_action` controller and keep a successful run."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from envs_mjx.base import Env, State


@struct.dataclass
class Demo:
    """One demonstration episode of T steps."""

    observations: jax.Array  # [T + 1, observation_size]
    achieved_goals: jax.Array  # [T + 1, goal_size]
    desired_goal: jax.Array  # [goal_size], the task goal (constant over the episode)
    actions: jax.Array  # [T, action_size]
    rewards: jax.Array  # [T], the env's reward after each step (dense if the env is)
    success: jax.Array  # bool: the episode ended within eps of the goal
    start_key: jax.Array | None = None  # the reset key it started from (`record_demo` sets it)


def rollout_demo(env: Env, state: State) -> tuple[State, Demo]:
    """Runs `env.demo_action` for T steps from `state`; returns the final state and the episode."""

    def body(s: State, _):
        action = env.demo_action(s)
        nxt = env.step(s, action)
        return nxt, (nxt.obs["observation"], nxt.obs["achieved_goal"], action, nxt.reward)

    final, (obs, ag, actions, rewards) = jax.lax.scan(body, state, None, length=env.horizon)
    demo = Demo(
        observations=jnp.concatenate([state.obs["observation"][None], obs]),
        achieved_goals=jnp.concatenate([state.obs["achieved_goal"][None], ag]),
        desired_goal=state.obs["desired_goal"],
        actions=actions,
        rewards=rewards,
        success=final.success,
    )
    return final, demo


def record_demo(env: Env, key: jax.Array, num_candidates: int = 8) -> Demo:
    """One successful scripted demonstration from `key` (pure, jittable).

    Rolls out `num_candidates` resets side by side and returns the first that succeeds; if none
    does, the first one with `success=False`, so callers can check rather than crash.
    """
    keys = jax.random.split(key, num_candidates)
    states = jax.vmap(env.reset)(keys)
    _, demos = jax.vmap(lambda s: rollout_demo(env, s))(states)
    pick = jnp.argmax(demos.success)  # first True, or 0 when none succeeded
    # The start key lets a trained agent be put back where the demo began (`env.reset`).
    return jax.tree.map(lambda x: x[pick], demos.replace(start_key=keys))
