"""The two-level rollout: the high level picks a subgoal every k steps, the low level acts.

One call rolls out one whole episode of one env (vmap over envs). With `hierarchical=False` the
low level's goal is the task goal throughout (the FLAT agent).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs_mjx import Env, State, goal_distance
from envs_mjx.primitives import Primitives
from piper_jax import sac


@struct.dataclass
class Episode:
    """Everything one episode produced; both levels' buffer records are views of it."""

    obs: jax.Array  # [T + 1, obs]
    ag: jax.Array  # [T + 1, goal], achieved goals
    low_goal: jax.Array  # [T, goal], the low level's goal (subgoal, or task goal when flat)
    action: jax.Array  # [T, action]
    desired_goal: jax.Array  # [goal]
    subgoal_action: jax.Array  # [n, goal] (RAPS: [n, primitive action]), high actions in [-1, 1]
    env_reward: jax.Array  # [T], the environment's reward
    tested: jax.Array  # [n] bool, HAC's subgoal tests (the low level acted greedily)
    success: jax.Array  # bool, at the end of the episode


@struct.dataclass
class LowEpisode:
    """A low-level buffer record: every step of an episode with the goal it pursued."""

    obs: jax.Array  # [T + 1, obs]
    ag: jax.Array  # [T + 1, goal]
    goal: jax.Array  # [T, goal]
    action: jax.Array  # [T, action]
    reward: jax.Array  # [T], the env's reward (read by SAC-Dense; sparse ones are recomputed)


@struct.dataclass
class HighEpisode:
    """A high-level buffer record: the n high-level steps of an episode (s_t, g*, g_t, s_{t+k})."""

    obs: jax.Array  # [n + 1, obs], the state at every k-th step and the final state
    ag: jax.Array  # [T + 1, goal], every low step (summed rewards under relabelling)
    desired_goal: jax.Array  # [goal]
    subgoal_action: jax.Array  # [n, goal]
    env_reward: jax.Array  # [n], environment reward summed over the k steps
    tested: jax.Array  # [n] bool, subgoal-testing steps (HAC)


def low_record(ep: Episode) -> LowEpisode:
    return LowEpisode(
        obs=ep.obs, ag=ep.ag, goal=ep.low_goal, action=ep.action, reward=ep.env_reward
    )


def high_record(ep: Episode, k: int) -> HighEpisode:
    n = ep.subgoal_action.shape[-2]
    reward = ep.env_reward.reshape(*ep.env_reward.shape[:-1], n, k).sum(-1)
    return HighEpisode(
        obs=ep.obs[..., ::k, :],
        ag=ep.ag,
        desired_goal=ep.desired_goal,
        subgoal_action=ep.subgoal_action,
        env_reward=reward,
        tested=ep.tested,
    )


def subgoal_progress(ep: Episode, k: int, reward_fn) -> tuple[jax.Array, jax.Array]:
    """Per high-level step of (batched) episodes: whether the low level reached its subgoal
    within its k steps, and how far the subgoal was from the achieved goal when it was set
    (a feasibility check: the low level has k steps to cover it). Both `[..., n]`."""
    subgoal = ep.low_goal[..., ::k, :]
    reached = reward_fn(ep.ag[..., k::k, :], subgoal) == 0
    distance = goal_distance(ep.ag[..., :-1:k, :], subgoal)
    return reached, distance


def final_distance(ep: Episode) -> jax.Array:
    """How far each episode ended from its task goal, in goal units, `[...]`."""
    return goal_distance(ep.ag[..., -1, :], ep.desired_goal)


def goal_moved(ep: Episode, reward_fn) -> jax.Array:
    """Whether each episode's achieved goal ended farther than the success threshold from where
    it started, `[...]`. Where it never moves (an object left in place), hindsight goals are the
    start itself and sparse comparisons carry nothing about the task."""
    return reward_fn(ep.ag[..., -1, :], ep.ag[..., 0, :]) < 0


def follow_subgoals(
    env: Env,
    low_spec: sac.SACSpec,
    low: sac.SACState,
    start: State,
    subgoals: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """The deterministic low level from `start`, given `subgoals [n, goal]` one per k-step
    window: (reached `[n]`, whether each window ended at its subgoal; task success at the end).
    Given the waypoints of a demonstration from the demo's own start, it tells whether the low
    level can do the task when the subgoals are known to be feasible."""
    k = env.subgoal_period
    unused = jax.random.PRNGKey(0)  # deterministic actions draw no noise

    def window(s: State, subgoal: jax.Array):
        def step(s: State, _):
            action = sac.act(low_spec, low, s.obs["observation"], subgoal, unused, True)
            return env.step(s, action), None

        s, _ = jax.lax.scan(step, s, None, length=k)
        return s, env.compute_reward(s.obs["achieved_goal"], subgoal) == 0

    final, reached = jax.lax.scan(window, start, subgoals)
    return reached, final.success


def demo_waypoints(demo_ag: jax.Array, k: int, n: int) -> jax.Array:
    """The achieved goals `[n, goal]` a demonstration `[T + 1, goal]` reached at the end of each
    of its n k-step windows: subgoals it showed to be reachable in k steps, in order."""
    return demo_ag[k : n * k + 1 : k]


def subgoal_scale(env: Env) -> tuple[jax.Array, jax.Array]:
    """(centre, half-range) mapping a high-level action in [-1, 1] to goal coordinates."""
    low = np.asarray(env.subgoal_low, np.float32)
    high = np.asarray(env.subgoal_high, np.float32)
    return jnp.asarray((low + high) / 2), jnp.asarray((high - low) / 2)


def rollout(
    env: Env,
    low_spec: sac.SACSpec,
    high_spec: sac.SACSpec | None,
    low: sac.SACState,
    high: sac.SACState | None,
    key: jax.Array,
    random_actions: jax.Array,
    deterministic: bool = False,
    record_physics: bool = False,
    test_prob: float = 0.0,
    primitives: Primitives | None = None,
) -> Episode | tuple[Episode, tuple[jax.Array, jax.Array]]:
    """One episode from a fresh reset; uniform random actions where `random_actions` is true.

    With `primitives` (RAPS), the high level's action names a primitive and its arguments, and
    the primitive's fixed controller acts for the k steps instead of the low-level policy (the
    low level's goal is then recorded as the task goal; nothing reads it).

    With `test_prob > 0` (HAC), each high-level step is a subgoal test with that probability: the
    low level then acts greedily (tanh of its mean), so a missed subgoal is the subgoal's fault.
    With `record_physics`, also returns the `qpos [T, nq]` and `mocap_pos [T, nmocap, 3]` after
    each step (for rendering).
    """
    hierarchical = high_spec is not None
    k, n = env.subgoal_period, env.num_subgoals
    centre, half = subgoal_scale(env)
    k_reset, k_run = jax.random.split(key)
    state = env.reset(k_reset)

    def high_step(s, key):
        k_pi, k_rand, k_low, k_test = jax.random.split(key, 4)
        tested = jax.random.uniform(k_test) < test_prob
        if hierarchical:
            policy = sac.act(
                high_spec, high, s.obs["observation"], s.obs["desired_goal"], k_pi, deterministic
            )
            uniform = jax.random.uniform(k_rand, policy.shape, minval=-1.0, maxval=1.0)
            sub_action = jnp.where(random_actions, uniform, policy)
            subgoal = s.obs["desired_goal"] if primitives else centre + half * sub_action
        else:
            sub_action = jnp.zeros((env.goal_size,), jnp.float32)
            subgoal = s.obs["desired_goal"]

        def low_step(s, key):
            if primitives is not None:
                action = primitives.action(s, sub_action)
            else:
                k_pi, k_rand = jax.random.split(key)
                policy = sac.act(
                    low_spec, low, s.obs["observation"], subgoal, k_pi, deterministic or tested
                )
                uniform = jax.random.uniform(k_rand, policy.shape, minval=-1.0, maxval=1.0)
                action = jnp.where(random_actions, uniform, policy)
            nxt = env.step(s, action)
            out = (s.obs["observation"], s.obs["achieved_goal"], action, nxt.reward)
            if record_physics:
                out = (*out, nxt.data.qpos, nxt.data.mocap_pos)
            return nxt, out

        s_end, low_out = jax.lax.scan(low_step, s, jax.random.split(k_low, k))
        return s_end, (*low_out, tested, subgoal, sub_action)

    final, outs = jax.lax.scan(high_step, state, jax.random.split(k_run, n))
    obs, ag, action, reward = outs[:4]
    tested, subgoal, sub_action = outs[-3:]
    T = n * k
    flat = lambda x: x.reshape(T, *x.shape[2:])  # [n, k, ...] -> [T, ...]
    episode = Episode(
        obs=jnp.concatenate([flat(obs), final.obs["observation"][None]]),
        ag=jnp.concatenate([flat(ag), final.obs["achieved_goal"][None]]),
        low_goal=jnp.repeat(subgoal, k, axis=0),
        action=flat(action),
        desired_goal=state.obs["desired_goal"],
        subgoal_action=sub_action,
        env_reward=flat(reward),
        tested=tested,
        success=final.success,
    )
    if record_physics:
        return episode, (flat(outs[4]), flat(outs[5]))
    return episode
