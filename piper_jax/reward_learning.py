"""Wires PIPER's reward learning into the trainer: which buffer the pairs come from, which
normaliser the reward model reads, the low-level value V_L, and the relabelling of SAC batches.

For the hierarchical variants, pairs are high-level episodes and the learned reward
r_hat(s_t, g*, g_t) replaces the high level's summed env reward; for RFLAT, pairs are low-level
episodes and r_hat(s_t, g*, a_t) replaces the flat agent's sparse reward.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax

import envs_mjx
from piper_jax import preferences, sac
from piper_jax.buffers import BufferState
from piper_jax.config import HParams, TrainConfig
from piper_jax.hierarchy import subgoal_scale
from piper_jax.networks import sample_tanh_gaussian
from piper_jax.preferences import PreferenceBatch, RewardSpec, RewardState
from piper_jax.sac import SACSpec, SACState, Transition


@dataclasses.dataclass(frozen=True)
class RewardLearner:
    """The pure functions of reward learning for one configuration."""

    spec: RewardSpec
    init: Callable[[jax.Array], RewardState]
    make_batch: Callable[..., PreferenceBatch]
    update: Callable[..., tuple[RewardState, dict]]
    relabel: Callable[..., jax.Array]


def make_reward_learner(
    config: TrainConfig, env: envs_mjx.Env, low_spec: SACSpec, high_spec: SACSpec | None
) -> RewardLearner:
    """Reward learning over the high level (PIPER variants) or the flat level (RFLAT)."""
    hierarchical = high_spec is not None
    level_spec = high_spec if hierarchical else low_spec
    k = env.subgoal_period
    horizon = env.num_subgoals if hierarchical else env.horizon
    segment = config.segment_length or horizon
    if segment > horizon:
        raise ValueError(f"segment_length: {segment} exceeds the trajectory length {horizon}")
    centre, half = subgoal_scale(env)
    spec = RewardSpec(
        hidden=tuple(config.reward_hidden),
        activation=config.reward_activation,
        in_size=level_spec.in_size + level_spec.action_size,
        dtype=config.compute_dtype,
    )

    def inputs_fn(normalizer):
        return functools.partial(sac.preprocess_with_action, level_spec, normalizer)

    def to_trajectories(buf: BufferState):
        if hierarchical:
            return lambda ep, start: preferences.high_level_trajectories(
                buf, ep, start, segment, k, centre, half
            )
        return lambda ep, start: preferences.flat_trajectories(buf, ep, start, segment)

    def value_fn(low: SACState, key: jax.Array):
        """V_L(s, g) = Q(s, g, a) with one a ~ pi_L(s, g): Q1 (release) or min of the twins."""

        def fn(obs, subgoal):
            x = sac.preprocess(low_spec, low.normalizer, obs, subgoal)
            mean, log_std = low_spec.actor_net.apply(low.actor, x)
            action, _ = sample_tanh_gaussian(key, mean, log_std)
            q = low_spec.critic_net.apply(low.critic, x, action)
            return q[..., 0] if config.value_estimate == "q1" else q.min(axis=-1)

        return fn

    def make_batch(key: jax.Array, buf: BufferState, low: SACState, hp: HParams) -> PreferenceBatch:
        k_pairs, k_goal, k_value = jax.random.split(key, 3)
        first, second, goal_ep = preferences.sample_pairs(
            k_pairs, buf, config.reward_batch_size, segment, horizon, to_trajectories(buf)
        )
        buffer_goals = (buf.data.desired_goal if hierarchical else buf.data.goal[:, 0])[goal_ep]
        goal = preferences.hindsight_goal(k_goal, first, second, buffer_goals, hp.pref_relabel_prob)
        vfn = value_fn(low, k_value) if hierarchical else None
        label, sparse_label, alpha_term = preferences.label_pairs(
            first, second, goal, env.compute_reward, vfn, hp.value_reg_weight
        )
        return PreferenceBatch(
            first=first,
            second=second,
            goal=goal,
            label=label,
            sparse_label=sparse_label,
            alpha_term=alpha_term,
        )

    def update(
        state: RewardState,
        key: jax.Array,
        buf: BufferState,
        low: SACState,
        level: SACState,
        hp: HParams,
    ) -> tuple[RewardState, dict]:
        batch = make_batch(key, buf, low, hp)
        state, metrics = preferences.update(
            spec, state, batch, inputs_fn(level.normalizer), hp.reward_lr
        )
        return state, metrics

    def relabel(
        state: RewardState, level: SACState, batch: Transition, key: jax.Array
    ) -> jax.Array:
        """The target reward network's reward for each transition of `batch`."""
        if hierarchical and config.reward_at == "next":
            # the released code's choice: the next state and the policy's action there
            next_action = sac.act(level_spec, level, batch.next_obs, batch.goal, key)
            x = inputs_fn(level.normalizer)(batch.next_obs, batch.goal, next_action)
        else:
            x = inputs_fn(level.normalizer)(batch.obs, batch.goal, batch.action)
        return jax.lax.stop_gradient(spec.net.apply(state.target_params, x))

    return RewardLearner(
        spec=spec,
        init=lambda key: preferences.init(spec, key),
        make_batch=make_batch,
        update=update,
        relabel=relabel,
    )
