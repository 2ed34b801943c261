"""`make_train(config)`: the whole training run as pure functions of a key and hyper-parameters.

    trainer = make_train(config)
    state = trainer.init(key, hparams)           # parameters, buffers, demo, key, counters
    state, metrics = trainer.run_chunk(state)    # `steps_per_chunk` training steps + evaluation
    state, metrics = trainer.train(key, hparams) # init, then every chunk
    jax.jit(jax.vmap(trainer.train))(keys, hparams_batch)   # many seeds in one program

One training step: roll out `num_envs` fresh episodes (both levels acting), insert them into the
buffers, then `updates_per_episode * num_envs` gradient steps per level, then the target update.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
from flax import struct

import envs_mjx
from envs_mjx.primitives import make_primitives
from piper_jax import buffers, discriminator, her, hierarchy, preferences, sac
from piper_jax import pebble as pebble_lib
from piper_jax.buffers import BufferState
from piper_jax.config import HParams, TrainConfig
from piper_jax.hierarchy import LowEpisode
from piper_jax.normalizer import Normalizer
from piper_jax.preferences import RewardState
from piper_jax.reward_learning import make_reward_learner


@struct.dataclass
class TrainState:
    """Everything a run carries from one training step to the next (one seed)."""

    low: sac.SACState
    high: sac.SACState | None
    low_buffer: BufferState
    high_buffer: BufferState | None
    demo_buffer: BufferState | None  # one scripted demonstration, in the low-level format
    demo_start_key: jax.Array | None  # the reset key the demonstration started from
    reward: RewardState | None  # the learned reward model (PIPER variants and RFLAT)
    disc: discriminator.DiscState | None  # DAC's discriminator
    pebble: pebble_lib.PebbleState | None  # PEBBLE's ensemble and labelled pairs
    key: jax.Array
    step: jax.Array  # training steps done
    env_steps: jax.Array  # environment steps collected
    hparams: HParams


@dataclasses.dataclass(frozen=True)
class TrainerParts:
    """The pieces one training step is made of, for drivers other than the fused scan (the
    host-loop and stage benchmarks): insert episodes, one reward-model step and its target
    update (PIPER variants and RFLAT; DAC's discriminator and PEBBLE's sessions are not exposed),
    one gradient step of both levels, their target update; how many steps of each; and the
    levels' network specs and PEBBLE's (to act with, or read the learned reward of, a trained
    state outside the trainer). The steps never update targets themselves: a driver calls the
    polyak functions when `polyak_every` says."""

    insert: Callable[[TrainState, hierarchy.Episode], TrainState]
    reward_step: Callable[[TrainState, jax.Array], tuple[TrainState, dict]] | None
    reward_polyak: Callable[[TrainState], TrainState] | None
    grad_step: Callable[[TrainState, jax.Array], tuple[TrainState, dict]]
    polyak: Callable[[TrainState], TrainState]
    grad_steps: int
    reward_steps: int
    low_spec: sac.SACSpec
    high_spec: sac.SACSpec | None
    pebble_spec: pebble_lib.PebbleSpec | None = None  # PEBBLE-Dense's ensemble; else None


@dataclasses.dataclass(frozen=True)
class Trainer:
    """The pure functions of one configuration, plus the numbers they imply."""

    config: TrainConfig
    env: envs_mjx.Env
    init: Callable[[jax.Array, HParams], TrainState]
    run_chunk: Callable[[TrainState], tuple[TrainState, dict]]
    train_step: Callable[[TrainState], tuple[TrainState, dict]]
    high_batch: Callable[[TrainState, jax.Array], sac.Transition] | None
    train: Callable[[jax.Array, HParams], tuple[TrainState, dict]]
    evaluate: Callable[[TrainState, jax.Array], jax.Array]
    # `eval_episodes` fresh episodes `(state, key, deterministic)`: with False, the policies act
    # as in training (sampled actions; HAC's subgoal tests), for `piper-jax eval --stochastic`
    eval_rollout: Callable[[TrainState, jax.Array, bool], hierarchy.Episode]
    episode: Callable[..., hierarchy.Episode]  # (state, key, deterministic, record_physics)
    # The low level pursuing the demo's waypoints from the demo's start: (reached [n], success);
    # None without a demonstration or a learned low level under a high one.
    follow_demo: Callable[[TrainState], tuple[jax.Array, jax.Array]] | None
    parts: TrainerParts
    num_chunks: int
    env_steps_per_chunk: int


def _level_specs(config: TrainConfig, env: envs_mjx.Env) -> tuple[sac.SACSpec, sac.SACSpec | None]:
    """The two levels' SAC specs (the high one None for flat variants)."""
    horizon_return = 1.0 / (1.0 - config.gamma)
    common = dict(
        obs_size=env.observation_size,
        goal_size=env.goal_size,
        hidden=tuple(config.hidden),
        activation=config.activation,
        gamma=config.gamma,
        norm_eps=config.norm_eps,
        norm_clip=config.norm_clip,
        obs_clip=config.obs_clip,
        auto_entropy=config.auto_entropy,
        log_std_min=config.log_std_min,
        log_std_max=config.log_std_max,
        log_std_bound=config.log_std_bound,
        dtype=config.compute_dtype,
    )
    learned = config.learns_reward  # rewards in (-1, 1) from the tanh reward model
    scale = config.q_clip_scale  # one critic per config reads a learned or dense reward
    learned_range = dict(q_min=-scale * horizon_return, q_max=scale * horizon_return)
    low_range = (
        learned_range if config.flat_learned_reward else dict(q_min=-horizon_return, q_max=0.0)
    )
    if config.dense_reward:  # distances in metres, a few per step at most
        low_range = dict(q_min=-scale * horizon_return, q_max=0.0)
    if config.discriminator:  # the discriminator's clipped logit
        bound = discriminator.REWARD_CLIP * horizon_return
        low_range = dict(q_min=-bound, q_max=bound)
    low = sac.SACSpec(
        action_size=env.action_size,
        mean_l2=config.low_mean_l2,
        mean_l2_bound=config.low_mean_l2_bound,
        **low_range,
        **common,
    )
    if not config.hierarchical:
        return low, None
    # HIER's high-level reward sums k sparse rewards per step.
    high_range = (
        learned_range if learned else dict(q_min=-env.subgoal_period * horizon_return, q_max=0.0)
    )
    high_actions = make_primitives(env).action_size if config.primitives else env.goal_size
    if config.high_auto_entropy is not None:
        common = {**common, "auto_entropy": config.high_auto_entropy}
    high = sac.SACSpec(action_size=high_actions, **high_range, **common)
    return low, high


def _low_normalizer_update(
    norm: Normalizer, obs: jax.Array, goal: jax.Array, ag: jax.Array
) -> Normalizer:
    """`norm` updated with an episode's low-level inputs (`[..., T+1 or T, size]`): each state
    with the goal it was given and with the next achieved goal (what HER relabels towards)."""
    obs_t = obs[..., :-1, :]
    norm = norm.update(jnp.concatenate([obs_t, goal], -1))
    return norm.update(jnp.concatenate([obs_t, ag[..., 1:, :]], -1))


def make_train(config: TrainConfig) -> Trainer:
    """Builds the pure training functions of `config` (validated before anything compiles)."""
    config.validate()
    env_overrides = dict(config.env_overrides)
    if config.dense_reward or config.pebble:  # PEBBLE's teacher reads the dense reward
        env_overrides["reward_type"] = "dense"
    env = envs_mjx.make(config.task, **env_overrides)
    low_spec, high_spec = _level_specs(config, env)
    k, horizon, n_envs = env.subgoal_period, env.horizon, config.num_envs
    steps_per_train_step = n_envs * horizon
    num_train_steps = math.ceil(config.total_env_steps / steps_per_train_step)
    num_chunks = math.ceil(num_train_steps / config.steps_per_chunk)
    capacity = config.buffer_episodes or num_chunks * config.steps_per_chunk * n_envs
    # The paper gives every method one demonstration except on maze; DAC cannot work without one,
    # so on maze it reads the BFS planner's demonstration for its discriminator only (no BC).
    # RAPS has no low-level policy to imitate the demonstration with.
    use_demo = config.low_learns_from_demo
    need_demo = use_demo or config.discriminator
    disc_spec = discriminator.DiscSpec(
        hidden=tuple(config.reward_hidden), in_size=low_spec.in_size + low_spec.action_size
    )
    grad_steps = config.updates_per_episode * n_envs
    low_agent_batch = config.low_batch_size - (config.demo_batch_size if use_demo else 0)
    reward_fn = env.compute_reward
    centre, half = hierarchy.subgoal_scale(env)
    learner = (
        make_reward_learner(config, env, low_spec, high_spec) if config.learns_reward else None
    )
    reward_steps = config.reward_updates_per_episode * n_envs
    pebble_spec = pebble_lib.PebbleSpec(
        hidden=tuple(config.reward_hidden),
        activation=config.reward_activation,
        in_size=low_spec.in_size + low_spec.action_size,
        members=config.pebble_members,
        segment=min(config.pebble_segment, horizon),
        queries=config.pebble_queries,
        candidates=config.pebble_candidates,
        budget=config.pebble_feedback,
        recent=config.pebble_recent,
        same_episode=config.pebble_same_episode,
        dtype=config.compute_dtype,
    )

    primitives = make_primitives(env) if config.primitives else None
    learns_low = not config.primitives  # RAPS: fixed controllers act below the high level

    def episode(
        state: TrainState,
        key: jax.Array,
        deterministic: bool = True,
        record_physics: bool = False,
        random_actions: jax.Array | bool = False,
    ):
        """One episode of the current policies from a fresh reset (see `hierarchy.rollout`)."""
        test_prob = config.subgoal_test_fraction if config.variant == "hac" else 0.0
        return hierarchy.rollout(
            env,
            low_spec,
            high_spec,
            state.low,
            state.high,
            key,
            jnp.asarray(random_actions),
            deterministic,
            record_physics,
            test_prob=0.0 if deterministic else test_prob,
            primitives=primitives,
        )

    def _rollout(state: TrainState, key: jax.Array, random_actions, deterministic: bool, count):
        fn = lambda kk: episode(state, kk, deterministic, False, random_actions)
        return jax.vmap(fn)(jax.random.split(key, count))

    def _empty_episode() -> hierarchy.Episode:
        low, high = init_levels(jax.random.PRNGKey(0), None)
        none = dict.fromkeys(
            ("low_buffer", "high_buffer", "demo_buffer", "demo_start_key", "reward", "disc")
        )
        dummy = TrainState(
            low=low, high=high, **none, pebble=None, key=None, step=0, env_steps=0, hparams=None
        )
        return jax.eval_shape(lambda: episode(dummy, jax.random.PRNGKey(0), False))

    def init_levels(key, hp):
        coef = jnp.float32(0.05) if hp is None else hp.entropy_coef
        k_low, k_high = jax.random.split(key)
        low = sac.init(low_spec, k_low, coef)
        high = sac.init(high_spec, k_high, coef) if high_spec is not None else None
        return low, high

    episode_shape = _empty_episode()
    zeros_like = lambda tree: jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), tree)

    def init(key: jax.Array, hparams: HParams) -> TrainState:
        k_levels, k_demo, k_reward, key = jax.random.split(key, 4)
        low, high = init_levels(k_levels, hparams)
        example = zeros_like(episode_shape)
        low_buffer = buffers.init(hierarchy.low_record(example), capacity) if learns_low else None
        high_buffer = (
            buffers.init(hierarchy.high_record(example, k), capacity) if high_spec else None
        )
        demo_buffer = demo_start_key = None
        if need_demo:
            demo = envs_mjx.record_demo(env, k_demo, num_candidates=config.demo_candidates)
            demo_start_key = demo.start_key
            actions = demo.actions
            if config.demo_action_clip < 1.0:  # no op in the program unless asked for
                actions = jnp.clip(actions, -config.demo_action_clip, config.demo_action_clip)
            record = LowEpisode(
                obs=demo.observations,
                ag=demo.achieved_goals,
                goal=jnp.broadcast_to(demo.desired_goal, (horizon, env.goal_size)),
                action=actions,
                reward=demo.rewards,
            )
            demo_buffer = buffers.add(
                buffers.init(record, 1), jax.tree.map(lambda x: x[None], record)
            )
            if use_demo and config.demo_in_normalizer:  # as the release's demo loader does
                norm = _low_normalizer_update(low.normalizer, record.obs, record.goal, record.ag)
                low = low.replace(normalizer=norm)
        return TrainState(
            low=low,
            high=high,
            low_buffer=low_buffer,
            high_buffer=high_buffer,
            demo_buffer=demo_buffer,
            demo_start_key=demo_start_key,
            reward=learner.init(k_reward) if learner else None,
            disc=discriminator.init(disc_spec, k_reward) if config.discriminator else None,
            pebble=_pebble_init(k_reward) if config.pebble else None,
            key=key,
            step=jnp.int32(0),
            env_steps=jnp.int32(0),
            hparams=hparams,
        )

    def _pebble_init(key: jax.Array) -> pebble_lib.PebbleState:
        seg = lambda size: jnp.zeros((pebble_spec.segment, size), jnp.float32)
        obs, goal, act = seg(env.observation_size), seg(env.goal_size), seg(env.action_size)
        example = pebble_lib.LabelledPair(obs, goal, act, obs, goal, act, jnp.float32(0.0))
        return pebble_lib.init(pebble_spec, key, example)

    def _low_inputs(state: TrainState) -> Callable[[jax.Array, jax.Array, jax.Array], jax.Array]:
        """(obs, goal, action) -> the input of a low-level (s, g, a) model (PEBBLE, DAC)."""
        return functools.partial(sac.preprocess_with_action, low_spec, state.low.normalizer)

    def _pebble_reward(state: TrainState, batch: sac.Transition) -> jax.Array:
        """Ensemble-mean r_hat, or the state-entropy reward during unsupervised pre-training."""
        learned = pebble_lib.reward(
            pebble_spec,
            state.pebble.params,
            _low_inputs(state)(batch.obs, batch.goal, batch.action),
        )
        if not config.pebble_unsup_steps:
            return learned
        nxt = sac.preprocess(low_spec, state.low.normalizer, batch.next_obs, batch.goal)
        intrinsic = pebble_lib.entropy_reward(nxt)
        # PEBBLE normalises the entropy reward by a running std; scaling it into [0, 1] within
        # the batch keeps its returns inside the critic's clip of the learned reward's range.
        intrinsic = intrinsic / jnp.maximum(intrinsic.max(), 1e-6)
        return jnp.where(state.step < config.pebble_unsup_steps, intrinsic, learned)

    def _pebble_reset_critic(state: TrainState, key: jax.Array) -> TrainState:
        """PEBBLE resets the critic when pre-training ends: its Q values valued the entropy
        reward, not the task's."""
        fresh = sac.init(low_spec, key, state.hparams.entropy_coef)
        now = state.step == config.pebble_unsup_steps
        pick = lambda new, old: jax.tree.map(lambda a, b: jnp.where(now, a, b), new, old)
        low = state.low.replace(
            critic=pick(fresh.critic, state.low.critic),
            target_critic=pick(fresh.target_critic, state.low.target_critic),
            critic_opt=pick(fresh.critic_opt, state.low.critic_opt),
        )
        return state.replace(low=low)

    def pebble_step(state: TrainState, key: jax.Array) -> tuple[TrainState, dict]:
        """After unsupervised pre-training, a feedback session when one is due and budget
        remains, and the ensemble's updates after each session (as PEBBLE trains its reward
        model after every round of feedback, not once the budget is spent)."""
        k_query, k_update = jax.random.split(key)
        ps = state.pebble
        inputs = _low_inputs(state)
        due = (
            (state.step >= config.pebble_unsup_steps)
            & (state.step % config.pebble_query_every == 0)
            & (ps.feedback + pebble_spec.queries <= pebble_spec.budget)
        )

        def ask(_, carry):
            return pebble_lib.query(pebble_spec, carry[0], k_query, state.low_buffer, inputs)

        quiet = {"disagreement": jnp.float32(0.0), "ties": jnp.float32(0.0)}
        ps, qmetrics = _repeat_if(due, ask, (ps, quiet), 1)

        keys = jax.random.split(k_update, reward_steps)

        def update(i, carry):
            p, sums = carry
            p, m = pebble_lib.update(
                pebble_spec, p, keys[i], config.reward_batch_size, inputs, state.hparams.reward_lr
            )
            return p, jax.tree.map(jnp.add, sums, m)

        nothing = {"loss": jnp.float32(0.0), "accuracy": jnp.float32(0.0)}
        ps, sums = _repeat_if(due, update, (ps, nothing), reward_steps)
        umetrics = jax.tree.map(lambda v: v / reward_steps, sums)  # the mean; 0 when not due
        metrics = {**qmetrics, **umetrics, "feedback": ps.feedback}
        return state.replace(pebble=ps), {f"pebble/{m}": v for m, v in metrics.items()}

    def _update_normalizers(state: TrainState, ep: hierarchy.Episode) -> TrainState:
        if learns_low:
            low_norm = _low_normalizer_update(state.low.normalizer, ep.obs, ep.low_goal, ep.ag)
            state = state.replace(low=state.low.replace(normalizer=low_norm))
        if high_spec is None:
            return state
        obs_h = ep.obs[:, :-1:k]
        goal_h = jnp.broadcast_to(ep.desired_goal[:, None], (*obs_h.shape[:2], env.goal_size))
        high_norm = state.high.normalizer.update(jnp.concatenate([obs_h, goal_h], -1))
        high_norm = high_norm.update(jnp.concatenate([obs_h, ep.ag[:, k::k]], -1))
        return state.replace(high=state.high.replace(normalizer=high_norm))

    def _low_batches(state: TrainState, key: jax.Array):
        hp = state.hparams
        k_agent, k_demo = jax.random.split(key)
        agent = her.sample_low(
            k_agent,
            state.low_buffer,
            low_agent_batch,
            hp.relabel_prob,
            reward_fn,
            config.dense_reward,
        )
        if not use_demo:
            return agent, None
        demo = her.sample_low(
            k_demo,
            state.demo_buffer,
            config.demo_batch_size,
            hp.relabel_prob,
            reward_fn,
            config.dense_reward,
        )
        # The critic and the SAC actor loss see agent and demo samples together; the BC term
        # reads the demo part.
        both = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), agent, demo)
        return both, demo

    def grad_step(state: TrainState, key: jax.Array) -> tuple[TrainState, dict]:
        k_low_batch, k_low, k_high_batch, k_high = jax.random.split(key, 4)
        metrics = {}
        if learns_low:
            state, metrics = _low_update(state, k_low_batch, k_low)
        if high_spec is not None:
            hbatch = high_batch(state, k_high_batch)
            high, hmetrics = sac.update(
                high_spec, state.high, hbatch, k_high, state.hparams, state.hparams.high_action_l2
            )
            metrics.update({f"high/{m}": v for m, v in hmetrics.items()})
            state = state.replace(high=high)
        return state, metrics

    def _low_update(state: TrainState, k_batch: jax.Array, k_update: jax.Array):
        """One low-level SAC step on agent (and demo) transitions, rewarded per the variant."""
        batch, demo = _low_batches(state, k_batch)
        # `batch` already holds the demo rows; the BC term reads only their states and actions,
        # so learned rewards are computed for `batch` alone.
        if config.discriminator:  # DAC: the discriminator's reward for every sampled transition
            batch = batch.replace(reward=_disc_reward(state, batch))
        if config.pebble:
            batch = batch.replace(reward=_pebble_reward(state, batch))
        if learner is not None and high_spec is None:  # RFLAT: the flat agent's reward is learned
            k_batch, k_rel = jax.random.split(k_batch)
            batch = batch.replace(reward=learner.relabel(state.reward, state.low, batch, k_rel))
        low, metrics = sac.update(
            low_spec, state.low, batch, k_update, state.hparams, jnp.float32(0.0), demo
        )
        return state.replace(low=low), {f"low/{m}": v for m, v in metrics.items()}

    def high_batch(state: TrainState, key: jax.Array) -> sac.Transition:
        """The high level's SAC batch: HER-relabelled, rewarded per the variant."""
        hp = state.hparams
        k_sample, k_rel = jax.random.split(key)
        if config.variant == "hac":
            return her.sample_high_hac(
                k_sample,
                state.high_buffer,
                config.high_batch_size,
                hp.relabel_prob,
                reward_fn,
                k,
                centre,
                half,
            )
        batch, _, _ = her.sample_high(
            k_sample, state.high_buffer, config.high_batch_size, hp.relabel_prob, reward_fn, k
        )
        if learner is not None:  # PIPER: the target reward network replaces the env reward
            batch = batch.replace(reward=learner.relabel(state.reward, state.high, batch, k_rel))
        return batch

    def _disc_inputs(state: TrainState, batch: sac.Transition) -> jax.Array:
        return _low_inputs(state)(batch.obs, batch.goal, batch.action)

    def _disc_reward(state: TrainState, batch: sac.Transition) -> jax.Array:
        return discriminator.reward(disc_spec, state.disc, _disc_inputs(state, batch))

    def disc_step(state: TrainState, key: jax.Array) -> tuple[TrainState, dict]:
        k_agent, k_demo, k_gp = jax.random.split(key, 3)
        batch = config.reward_batch_size * 4
        zero = jnp.float32(0.0)  # no relabelling: D compares the task as it was attempted
        agent = her.sample_low(k_agent, state.low_buffer, batch, zero, reward_fn)
        expert = her.sample_low(k_demo, state.demo_buffer, batch, zero, reward_fn)
        disc, metrics = discriminator.update(
            disc_spec,
            state.disc,
            _disc_inputs(state, expert),
            _disc_inputs(state, agent),
            k_gp,
            state.hparams.reward_lr,
        )
        return state.replace(disc=disc), {f"disc/{m}": v for m, v in metrics.items()}

    def reward_step(state: TrainState, key: jax.Array) -> tuple[TrainState, dict]:
        level = state.high if high_spec is not None else state.low
        buf = state.high_buffer if high_spec is not None else state.low_buffer
        reward, metrics = learner.update(state.reward, key, buf, state.low, level, state.hparams)
        state = state.replace(reward=reward)
        return state, {f"reward/{m}": v for m, v in metrics.items()}

    def _reward_polyak(state: TrainState) -> TrainState:
        """The reward model's target update (same convention as the critics')."""
        reward = preferences.polyak_update(state.reward, state.hparams.reward_polyak)
        return state.replace(reward=reward)

    def _polyak(state: TrainState) -> TrainState:
        return _high_polyak(_low_polyak(state))

    def _low_polyak(state: TrainState) -> TrainState:
        """The low level's target update."""
        if not learns_low:
            return state
        return state.replace(low=sac.polyak_update(state.low, state.hparams.polyak))

    def _high_polyak(state: TrainState) -> TrainState:
        """The high level's target update."""
        if high_spec is None:
            return state
        return state.replace(high=sac.polyak_update(state.high, state.hparams.polyak))

    def insert(state: TrainState, ep: hierarchy.Episode) -> TrainState:
        """Normaliser statistics and buffers updated with a batch of episodes `[num_envs]`."""
        state = _update_normalizers(state, ep)
        if learns_low:
            low_buffer = buffers.add(state.low_buffer, hierarchy.low_record(ep))
            state = state.replace(low_buffer=low_buffer)
        if high_spec is not None:
            state = state.replace(
                high_buffer=buffers.add(state.high_buffer, hierarchy.high_record(ep, k))
            )
        return state

    def _block(pace: str | int, steps: int) -> int:
        """Gradient steps per target update at `pace`, of a training step's `steps`."""
        if isinstance(pace, int):
            return pace
        return {"step": steps, "episode": steps // n_envs, "grad": 1}[pace]

    def _updates(step_fn, targets, state: TrainState, key: jax.Array, steps: int):
        """`steps` steps of `step_fn` in blocks; each `(polyak_fn, pace)` of `targets` updates its
        targets after every `_block(pace)` steps: one block of all of them ("step"), one per
        episode collected ("episode"), one per step ("grad") or one per N steps (an int N).
        Blocks are the paces' greatest common divisor; a target whose pace is coarser is skipped
        in the blocks between its updates (a `cond` on the block count, which no seed changes,
        so it stays a branch under vmap)."""
        blocks = [_block(pace, steps) for _, pace in targets]
        block = math.gcd(*blocks)

        def run_block(state: TrainState, xs: tuple[jax.Array, jax.Array]):
            block_keys, done = xs  # done: steps taken once this block ends
            state, metrics = jax.lax.scan(step_fn, state, block_keys)
            for (polyak_fn, _), every in zip(targets, blocks, strict=True):
                if every == block:
                    state = polyak_fn(state)
                else:
                    state = jax.lax.cond(done % every == 0, polyak_fn, lambda s: s, state)
            return state, metrics

        keys = jax.random.split(key, steps)
        n = steps // block
        if n == 1:  # one block: no outer loop in the program
            return run_block(state, (keys, steps))
        done = block * jnp.arange(1, n + 1)
        return jax.lax.scan(run_block, state, (keys.reshape(n, block, *keys.shape[1:]), done))

    low_pace = config.polyak_every
    high_pace = low_pace if config.high_polyak_every is None else config.high_polyak_every
    # One pace (equal blocks, whatever the names: "step" is "episode" at 1 env per seed): both
    # levels' targets in one update, the program as before the split.
    same_pace = _block(high_pace, grad_steps) == _block(low_pace, grad_steps)
    sac_targets = (
        [(_polyak, low_pace)]
        if same_pace or high_spec is None
        else [(_low_polyak, low_pace), (_high_polyak, high_pace)]
    )

    def train_step(state: TrainState, _) -> tuple[TrainState, dict]:
        key, k_roll, k_grad = jax.random.split(state.key, 3)
        random_actions = state.step * n_envs < config.warmup_episodes
        ep = _rollout(state, k_roll, random_actions, False, n_envs)
        state = insert(state, ep)
        reward_metrics = {}
        if config.discriminator:
            k_grad, k_disc = jax.random.split(k_grad)
            state, reward_metrics = jax.lax.scan(
                disc_step, state, jax.random.split(k_disc, reward_steps)
            )
        if config.pebble:
            k_grad, k_pebble, k_reset = jax.random.split(k_grad, 3)
            if config.pebble_unsup_steps:
                state = _pebble_reset_critic(state, k_reset)
            state, reward_metrics = pebble_step(state, k_pebble)
        if learner is not None:  # reward learning first, then policy learning (Algorithm 1)
            k_grad, k_reward = jax.random.split(k_grad)
            state, reward_metrics = _updates(
                reward_step, [(_reward_polyak, high_pace)], state, k_reward, reward_steps
            )
        state, metrics = _updates(grad_step, sac_targets, state, k_grad, grad_steps)
        metrics = jax.tree.map(jnp.mean, {**metrics, **reward_metrics})
        state = state.replace(
            key=key, step=state.step + 1, env_steps=state.env_steps + steps_per_train_step
        )
        metrics.update(
            train_success=ep.success.mean(),
            train_return=ep.env_reward.sum(-1).mean(),
            env_steps=state.env_steps,
        )
        # Share of the collected episodes whose achieved goal moved at all (the object, on the
        # manipulation tasks): what hindsight relabelling and PIPER's preferences can learn from.
        metrics["train/goal_moved"] = hierarchy.goal_moved(ep, reward_fn).mean()
        if high_spec is not None and learns_low:
            # how often the low level reaches the subgoal it was given within its k steps: the
            # first thing to look at when a hierarchical agent does not learn
            reached, distance = hierarchy.subgoal_progress(ep, k, reward_fn)
            metrics["low/subgoal_success"] = reached.mean()
            metrics["high/subgoal_distance"] = distance.mean()
        return state, metrics

    def _eval_episodes(
        state: TrainState, key: jax.Array, deterministic: bool = True
    ) -> hierarchy.Episode:
        return _rollout(state, key, jnp.bool_(False), deterministic, config.eval_episodes)

    def evaluate(state: TrainState, key: jax.Array) -> jax.Array:
        """Success of the deterministic policies on `eval_episodes` fresh episodes, `[episodes]`."""
        return _eval_episodes(state, key).success

    # With a demonstration, each evaluation also puts the low level back at the demo's start and
    # gives it the demo's own waypoints as subgoals (one deterministic episode): whether the low
    # level can do the task when its subgoals are feasible, apart from what the high level asks.
    follows_demo = config.eval_demo_follow and use_demo and high_spec is not None and learns_low

    def follow_demo(state: TrainState) -> tuple[jax.Array, jax.Array]:
        """(reached `[n]`, success) of the low level pursuing the demo's waypoints."""
        waypoints = hierarchy.demo_waypoints(state.demo_buffer.data.ag[0], k, env.num_subgoals)
        start = env.reset(state.demo_start_key)
        return hierarchy.follow_subgoals(env, low_spec, state.low, start, waypoints)

    def run_chunk(state: TrainState) -> tuple[TrainState, dict]:
        state, metrics = jax.lax.scan(train_step, state, None, length=config.steps_per_chunk)
        key, k_eval = jax.random.split(state.key)
        state = state.replace(key=key)
        ep = _eval_episodes(state, k_eval)
        metrics["eval_success"] = ep.success.mean()
        # Where the deterministic policy ends, in goal units: a plateau above the success
        # threshold is a local optimum of the goal distance (the kitchen's first goal space).
        metrics["eval/final_distance"] = hierarchy.final_distance(ep).mean()
        if follows_demo:
            reached, success = follow_demo(state)
            metrics["eval/demo_waypoints_reached"] = reached.mean()
            metrics["eval/demo_follow_success"] = success.astype(jnp.float32)
        return state, metrics

    def train(key: jax.Array, hparams: HParams) -> tuple[TrainState, dict]:
        state = init(key, hparams)
        return jax.lax.scan(lambda s, _: run_chunk(s), state, None, length=num_chunks)

    p = _with_precision(config.matmul_precision)
    return Trainer(
        config=config,
        env=env,
        init=p(init),
        run_chunk=p(run_chunk),
        train_step=p(lambda state: train_step(state, None)),
        high_batch=p(high_batch) if high_spec is not None else None,
        train=p(train),
        evaluate=p(evaluate),
        eval_rollout=p(_eval_episodes),
        episode=p(episode),
        follow_demo=p(follow_demo) if follows_demo else None,
        parts=TrainerParts(
            insert=p(insert),
            reward_step=p(reward_step) if learner is not None else None,
            reward_polyak=p(_reward_polyak) if learner is not None else None,
            grad_step=p(grad_step),
            polyak=p(_polyak),
            grad_steps=grad_steps,
            reward_steps=reward_steps,
            low_spec=low_spec,
            high_spec=high_spec,
            pebble_spec=pebble_spec if config.pebble else None,
        ),
        num_chunks=num_chunks,
        env_steps_per_chunk=config.steps_per_chunk * steps_per_train_step,
    )


def _repeat_if(due: jax.Array, body: Callable, carry, times: int):
    """`carry = body(i, carry)` for `i < times` where `due`, else `carry` unchanged.

    A while loop, not a `lax.cond`: under vmap over members a batched predicate turns `cond`
    into a select that runs its work on every step, while a loop whose count is 0 for every
    member runs nothing (PEBBLE's ensemble trains on a few dozen steps of a run).
    """
    count = jnp.where(due, times, 0)
    step = lambda c: (c[0] + 1, body(c[0], c[1]))
    return jax.lax.while_loop(lambda c: c[0] < count, step, (jnp.int32(0), carry))[1]


def _with_precision(precision: str) -> Callable[[Callable], Callable]:
    """Wraps functions so that they trace under `jax.default_matmul_precision(precision)`
    (whoever jits them, the products inside get that precision); "default" leaves them as is."""

    def wrap(fn: Callable) -> Callable:
        if precision == "default":
            return fn

        @functools.wraps(fn)
        def wrapped(*args, **kwargs):
            with jax.default_matmul_precision(precision):
                return fn(*args, **kwargs)

        return wrapped

    return wrap


def stack_hparams(hparams: list[HParams]) -> HParams:
    """A batch of hyper-parameters for `jax.vmap(train)`."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *hparams)
