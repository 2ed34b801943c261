"""Hindsight relabelling ('future' strategy) for both levels, with rewards recomputed."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from piper_jax import buffers
from piper_jax.buffers import BufferState
from piper_jax.sac import Transition

RewardFn = Callable[[jax.Array, jax.Array], jax.Array]


def sample_low(
    key: jax.Array,
    buf: BufferState,
    batch: int,
    relabel_prob: jax.Array,
    reward_fn: RewardFn,
    stored_reward: bool = False,
) -> Transition:
    """Low-level transitions; with `relabel_prob` the goal is a later achieved goal.

    Rewards are recomputed for the (relabelled) goal, or, with `stored_reward` (SAC-Dense, no
    relabelling), read from the buffer.
    """
    k_ep, k_t, k_future, k_relabel = jax.random.split(key, 4)
    d = buf.data
    horizon = d.action.shape[1]
    ep = buffers.sample_episode_indices(buf, k_ep, batch)
    t = jax.random.randint(k_t, (batch,), 0, horizon)
    future = jax.random.randint(k_future, (batch,), t + 1, horizon + 1)  # achieved after t
    relabel = jax.random.uniform(k_relabel, (batch,)) < relabel_prob
    goal = jnp.where(relabel[:, None], d.ag[ep, future], d.goal[ep, t])
    return Transition(
        obs=d.obs[ep, t],
        goal=goal,
        action=d.action[ep, t],
        reward=d.reward[ep, t] if stored_reward else reward_fn(d.ag[ep, t + 1], goal),
        next_obs=d.obs[ep, t + 1],
    )


def _high_goals(
    key: jax.Array, buf: BufferState, batch: int, relabel_prob: jax.Array, k: int
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(episode, high step, goal) of a high-level batch: with `relabel_prob` the goal is the
    achieved goal at a later high-level step ('future'), else the episode's task goal."""
    k_ep, k_i, k_future, k_relabel = jax.random.split(key, 4)
    d = buf.data
    n = d.subgoal_action.shape[1]
    ep = buffers.sample_episode_indices(buf, k_ep, batch)
    i = jax.random.randint(k_i, (batch,), 0, n)
    future = jax.random.randint(k_future, (batch,), i + 1, n + 1)
    relabel = jax.random.uniform(k_relabel, (batch,)) < relabel_prob
    goal = jnp.where(relabel[:, None], d.ag[ep, future * k], d.desired_goal[ep])
    return ep, i, goal


def sample_high(
    key: jax.Array,
    buf: BufferState,
    batch: int,
    relabel_prob: jax.Array,
    reward_fn: RewardFn,
    k: int,
) -> tuple[Transition, jax.Array, jax.Array]:
    """High-level transitions with the env reward summed over k steps (HIER's reward).

    Returns the transitions plus the sampled (episode, high step) indices, so that a learned
    reward can replace the summed one.
    """
    d = buf.data
    ep, i, goal = _high_goals(key, buf, batch, relabel_prob, k)
    steps = i[:, None] * k + 1 + jnp.arange(k)[None, :]  # achieved goals after each low step
    reward = reward_fn(d.ag[ep[:, None], steps], goal[:, None, :]).sum(axis=-1)
    transition = Transition(
        obs=d.obs[ep, i],
        goal=goal,
        action=d.subgoal_action[ep, i],
        reward=reward,
        next_obs=d.obs[ep, i + 1],
    )
    return transition, ep, i


def sample_high_hac(
    key: jax.Array,
    buf: BufferState,
    batch: int,
    relabel_prob: jax.Array,
    reward_fn: RewardFn,
    k: int,
    centre: jax.Array,
    half: jax.Array,
) -> Transition:
    """HAC's high-level transitions (Levy et al.): hindsight actions, hindsight goals and
    subgoal-test penalties.

    The action of a hindsight-action transition is the state the low level reached (normalised
    like a subgoal), its reward -1 unless that state is within eps of the goal. A subgoal test
    that missed its subgoal also yields a penalty transition (the proposed subgoal, reward -k,
    no bootstrap); where one exists it is drawn half of the time.
    """
    k_goals, k_pen = jax.random.split(key)
    d = buf.data
    ep, i, goal = _high_goals(k_goals, buf, batch, relabel_prob, k)
    reached = d.ag[ep, (i + 1) * k]
    safe_half = jnp.where(half > 0, half, 1.0)
    hindsight_action = jnp.where(half > 0, jnp.clip((reached - centre) / safe_half, -1, 1), 0.0)
    proposed = d.subgoal_action[ep, i]
    missed = reward_fn(reached, centre + half * proposed) < 0
    penalty = d.tested[ep, i] & missed & (jax.random.uniform(k_pen, (batch,)) < 0.5)
    return Transition(
        obs=d.obs[ep, i],
        goal=goal,
        action=jnp.where(penalty[:, None], proposed, hindsight_action),
        reward=jnp.where(penalty, -float(k), reward_fn(reached, goal)),
        next_obs=d.obs[ep, i + 1],
        discount=jnp.where(penalty, 0.0, 1.0),
    )
