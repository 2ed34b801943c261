"""One level's soft actor-critic: state, policy, losses and the update (with the demo term).

Written out as the paper and the released code have it: twin Q, tanh-squashed Gaussian actor, a
fixed entropy coefficient (automatic tuning optional), targets `r + gamma * (min Q' - alpha logp)`
clipped to the range the level's reward implies, `stop_gradient` on targets, and no terminal
masking (episodes end by time limit only, which is truncation, not termination).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from piper_jax import optim
from piper_jax.networks import Actor, TwinCritic, sample_tanh_gaussian
from piper_jax.normalizer import Normalizer


@struct.dataclass
class Transition:
    """A batch of transitions of one level; `obs`/`next_obs` exclude the goal."""

    obs: jax.Array  # [B, obs]
    goal: jax.Array  # [B, goal]
    action: jax.Array  # [B, action] in [-1, 1]
    reward: jax.Array  # [B]
    next_obs: jax.Array  # [B, obs]
    discount: jax.Array | None = None  # [B] multiplies gamma; None = 1 (HAC's penalties use 0)


@struct.dataclass
class SACState:
    """Parameters, optimiser states, target critic and input normaliser of one level."""

    actor: Any
    critic: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    log_alpha: jax.Array
    alpha_opt: Any
    normalizer: Normalizer


@dataclasses.dataclass(frozen=True)
class SACSpec:
    """Static description of a level: sizes, network shapes and the target range."""

    obs_size: int
    goal_size: int
    action_size: int
    hidden: tuple[int, ...]
    activation: str
    gamma: float
    q_min: float  # targets are clipped to [q_min, q_max]
    q_max: float
    norm_eps: float
    norm_clip: float
    obs_clip: float
    auto_entropy: bool = False
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    log_std_bound: str = "clip"  # or "tanh" (networks.Actor)
    # L2 weight on the actor's pre-tanh means (replay and demo rows): a pull back from the tanh's
    # flat tails, where no other term of the actor loss has a gradient left. 0: off (the release).
    mean_l2: float = 0.0
    mean_l2_bound: float = 0.0  # the pull acts on |mean| beyond this only (0: on all of it)
    dtype: str = "float32"  # the networks' compute type ("bfloat16": mixed precision)

    @property
    def actor_net(self) -> Actor:
        return Actor(
            self.hidden,
            self.action_size,
            self.activation,
            self.log_std_min,
            self.log_std_max,
            jnp.dtype(self.dtype),
            self.log_std_bound,
        )

    @property
    def critic_net(self) -> TwinCritic:
        return TwinCritic(self.hidden, self.activation, jnp.dtype(self.dtype))

    @property
    def in_size(self) -> int:
        return self.obs_size + self.goal_size


def init(spec: SACSpec, key: jax.Array, entropy_coef: jax.Array) -> SACState:
    """Fresh parameters (target critic = critic), optimiser states and an empty normaliser."""
    k_actor, k_critic = jax.random.split(key)
    x = jnp.zeros((1, spec.in_size))
    a = jnp.zeros((1, spec.action_size))
    actor = spec.actor_net.init(k_actor, x)
    critic = spec.critic_net.init(k_critic, x, a)
    log_alpha = jnp.log(entropy_coef)
    return SACState(
        actor=actor,
        critic=critic,
        target_critic=critic,
        actor_opt=optim.init(actor),
        critic_opt=optim.init(critic),
        log_alpha=log_alpha,
        alpha_opt=optim.init(log_alpha),
        normalizer=Normalizer.create(spec.in_size),
    )


def preprocess(spec: SACSpec, normalizer: Normalizer, obs: jax.Array, goal: jax.Array) -> jax.Array:
    """Network input: clipped raw [obs, goal], normalised by the running statistics."""
    x = jnp.clip(jnp.concatenate([obs, goal], axis=-1), -spec.obs_clip, spec.obs_clip)
    return normalizer.normalize(x, spec.norm_eps, spec.norm_clip)


def preprocess_with_action(
    spec: SACSpec, normalizer: Normalizer, obs: jax.Array, goal: jax.Array, action: jax.Array
) -> jax.Array:
    """Input of a model of (s, g, a) that reads a level's normaliser: reward models and DAC's
    discriminator."""
    return jnp.concatenate([preprocess(spec, normalizer, obs, goal), action], axis=-1)


def act(
    spec: SACSpec,
    state: SACState,
    obs: jax.Array,
    goal: jax.Array,
    key: jax.Array,
    deterministic: bool | jax.Array = False,
) -> jax.Array:
    """An action in [-1, 1] for (obs, goal); the tanh of the mean when deterministic (a Python
    bool, or a traced one chosen per call)."""
    x = preprocess(spec, state.normalizer, obs, goal)
    mean, log_std = spec.actor_net.apply(state.actor, x)
    if isinstance(deterministic, bool):
        if deterministic:
            return jnp.tanh(mean)
        return sample_tanh_gaussian(key, mean, log_std)[0]
    return jnp.where(deterministic, jnp.tanh(mean), sample_tanh_gaussian(key, mean, log_std)[0])


def critic_loss(
    spec: SACSpec,
    critic_params,
    state: SACState,
    batch: Transition,
    alpha: jax.Array,
    key: jax.Array,
) -> tuple[jax.Array, dict]:
    """Mean squared TD error of both critics against the clipped soft target."""
    x = preprocess(spec, state.normalizer, batch.obs, batch.goal)
    x_next = preprocess(spec, state.normalizer, batch.next_obs, batch.goal)
    mean, log_std = spec.actor_net.apply(state.actor, x_next)
    next_action, next_logp = sample_tanh_gaussian(key, mean, log_std)
    q_next = spec.critic_net.apply(state.target_critic, x_next, next_action).min(axis=-1)
    gamma = spec.gamma if batch.discount is None else spec.gamma * batch.discount
    raw = batch.reward + gamma * (q_next - alpha * next_logp)
    target = jax.lax.stop_gradient(jnp.clip(raw, spec.q_min, spec.q_max))
    q = spec.critic_net.apply(critic_params, x, batch.action)
    loss = jnp.mean(jnp.sum((q - target[:, None]) ** 2, axis=-1))
    return loss, {
        "critic_loss": loss,
        "q_mean": q.mean(),
        "target_mean": target.mean(),
        # what the batch was rewarded with (sparse, HER-relabelled or the learned reward
        # model's): the part of target_mean that is not bootstrapped
        "reward_mean": batch.reward.mean(),
        # the share of targets the clip moved: a critic whose targets all sit at one bound is
        # flat there (a learned reward near +1 on every step drives a flat level's soft value,
        # reward plus entropy bonus over 1 - gamma, past q_max; RESULTS.md, 2026-12-25)
        "target_above_max": jnp.mean(raw > spec.q_max),
        "target_below_min": jnp.mean(raw < spec.q_min),
    }


def policy_sample(
    spec: SACSpec, actor_params, critic_params, x: jax.Array, key: jax.Array
) -> tuple[jax.Array, ...]:
    """(mean, log_std, action, logp, min Q) of one reparameterised action per input row: the
    pieces of the SAC actor loss (`experiments/probe_actor.py` splits its terms with them)."""
    mean, log_std = spec.actor_net.apply(actor_params, x)
    action, logp = sample_tanh_gaussian(key, mean, log_std)
    q = spec.critic_net.apply(critic_params, x, action).min(axis=-1)
    return mean, log_std, action, logp, q


def actor_loss(
    spec: SACSpec,
    actor_params,
    state: SACState,
    batch: Transition,
    alpha: jax.Array,
    key: jax.Array,
    action_l2: jax.Array,
    demo: Transition | None,
    bc_weight: jax.Array,
    sac_weight_with_demo: jax.Array,
) -> tuple[jax.Array, dict]:
    """SAC's `alpha logp - min Q`, plus an L2 action penalty and the Q-filtered BC term."""
    x = preprocess(spec, state.normalizer, batch.obs, batch.goal)
    mean, log_std, action, logp, q = policy_sample(spec, actor_params, state.critic, x, key)
    sac = jnp.mean(alpha * logp - q) + action_l2 * jnp.mean(jnp.sum(action**2, axis=-1))
    metrics = {"actor_loss": sac, "entropy": -logp.mean(), **_saturation(spec, mean, log_std)}
    if demo is None:
        return sac + _mean_l2(spec, mean), {**metrics, "logp": logp.mean()}
    # Behaviour cloning on the demonstration, only where the demo action beats the policy's
    # according to the critic (Nair et al.'s Q-filter, as the release does).
    xd = preprocess(spec, state.normalizer, demo.obs, demo.goal)
    mean_d, _ = spec.actor_net.apply(actor_params, xd)
    pi_d = jnp.tanh(mean_d)
    q_demo = spec.critic_net.apply(state.critic, xd, demo.action).min(axis=-1)
    q_pi = spec.critic_net.apply(state.critic, xd, jax.lax.stop_gradient(pi_d)).min(axis=-1)
    keep = jax.lax.stop_gradient((q_demo > q_pi).astype(jnp.float32))
    bc = jnp.sum(keep * jnp.sum((pi_d - demo.action) ** 2, axis=-1))
    loss = sac_weight_with_demo * sac + bc_weight * bc + _mean_l2(spec, mean, mean_d)
    demo_metrics = {
        "bc_loss": bc,
        "q_filter_kept": keep.mean(),
        "demo_pre_tanh_max": jnp.abs(mean_d).max(),
        # demo states outside the agent's data sit at the normaliser's clip
        "demo_input_clipped": jnp.mean(jnp.abs(xd) >= spec.norm_clip),
    }
    return loss, {**metrics, "logp": logp.mean(), **demo_metrics}


def _mean_l2(spec: SACSpec, *means: jax.Array) -> jax.Array | float:
    """`spec.mean_l2` times the rows' mean of the summed squared excess of |pre-tanh mean| over
    `spec.mean_l2_bound` (of every row of `means`); a constant 0.0, with nothing computed, when
    the weight is 0."""
    if spec.mean_l2 == 0.0:
        return 0.0
    # a hinge, no pull inside the bound; with bound 0 it is the plain square (relu(|x|)^2 = x^2)
    excess = jax.nn.relu(jnp.abs(jnp.concatenate(means, axis=0)) - spec.mean_l2_bound)
    return spec.mean_l2 * jnp.mean(jnp.sum(excess**2, axis=-1))


def _saturation(spec: SACSpec, mean: jax.Array, log_std: jax.Array) -> dict:
    """How far the policy is into its tanh's flat tails: the pre-tanh means' mean and largest
    magnitude, and the shares of log-stds at their bounds (past a clip no gradient reaches them)."""
    return {
        "pre_tanh_abs": jnp.abs(mean).mean(),
        "pre_tanh_max": jnp.abs(mean).max(),
        "log_std_at_min": jnp.mean(log_std <= spec.log_std_min + 1e-3),
        "log_std_at_max": jnp.mean(log_std >= spec.log_std_max - 1e-3),
    }


def update(
    spec: SACSpec,
    state: SACState,
    batch: Transition,
    key: jax.Array,
    hp: Any,
    action_l2: jax.Array,
    demo: Transition | None = None,
) -> tuple[SACState, dict]:
    """One gradient step of critic, actor (and entropy coefficient if tuned)."""
    k_critic, k_actor = jax.random.split(key)
    alpha = jnp.exp(state.log_alpha)
    (_, c_metrics), c_grads = jax.value_and_grad(
        lambda p: critic_loss(spec, p, state, batch, alpha, k_critic), has_aux=True
    )(state.critic)
    critic, critic_opt = optim.step(state.critic, c_grads, state.critic_opt, hp.critic_lr)
    state = state.replace(critic=critic, critic_opt=critic_opt)
    (_, a_metrics), a_grads = jax.value_and_grad(
        lambda p: actor_loss(
            spec,
            p,
            state,
            batch,
            alpha,
            k_actor,
            action_l2,
            demo,
            hp.bc_weight,
            hp.actor_loss_weight_with_demo,
        ),
        has_aux=True,
    )(state.actor)
    actor, actor_opt = optim.step(state.actor, a_grads, state.actor_opt, hp.actor_lr)
    state = state.replace(actor=actor, actor_opt=actor_opt)
    logp = a_metrics.pop("logp")
    if spec.auto_entropy:
        target_entropy = -float(spec.action_size)
        grad = -(jax.lax.stop_gradient(logp) + target_entropy)  # d/dlog_alpha of the loss
        log_alpha, alpha_opt = optim.step(state.log_alpha, grad, state.alpha_opt, hp.actor_lr)
        state = state.replace(log_alpha=log_alpha, alpha_opt=alpha_opt)
    return state, {**c_metrics, **a_metrics, "alpha": alpha}


def polyak_update(state: SACState, polyak: jax.Array) -> SACState:
    """`target <- polyak * target + (1 - polyak) * online` (polyak 0.8 as released)."""
    target = jax.tree.map(
        lambda t, o: polyak * t + (1.0 - polyak) * o, state.target_critic, state.critic
    )
    return state.replace(target_critic=target)
