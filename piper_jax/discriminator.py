"""Discriminator Actor-Critic's reward (Kostrikov et al.): a discriminator D(s, g, a) trained to
tell the demonstration's transitions (label 1) from the agent's (label 0), with a gradient
penalty on interpolates, and the reward log D - log(1 - D), i.e. D's logit, clipped.

Absorbing states: DAC adds an absorbing state after terminal transitions so that a learned reward
cannot bias episode length. Our tasks end only by time limit (truncation, bootstrapped), so no
terminal transition, and no absorbing state, ever arises; a non-finite physics termination is a
failure, not a learned outcome.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from piper_jax import optim
from piper_jax.networks import MLP

REWARD_CLIP = 10.0  # |log D - log(1 - D)| at most this


@struct.dataclass
class DiscState:
    params: Any
    opt: Any


@dataclasses.dataclass(frozen=True)
class DiscSpec:
    hidden: tuple[int, ...]
    in_size: int  # preprocessed [obs, goal] + action
    gradient_penalty: float = 10.0

    @property
    def net(self) -> MLP:
        return MLP(self.hidden, 1, "tanh")


def init(spec: DiscSpec, key: jax.Array) -> DiscState:
    params = spec.net.init(key, jnp.zeros((1, spec.in_size)))
    return DiscState(params=params, opt=optim.init(params))


def logits(spec: DiscSpec, params: Any, x: jax.Array) -> jax.Array:
    return spec.net.apply(params, x)[..., 0]


def loss(spec: DiscSpec, params: Any, expert: jax.Array, agent: jax.Array, key: jax.Array):
    """Binary cross-entropy (expert 1, agent 0) plus the gradient penalty on interpolates."""
    bce = jnp.mean(optax.sigmoid_binary_cross_entropy(logits(spec, params, expert), 1.0))
    bce += jnp.mean(optax.sigmoid_binary_cross_entropy(logits(spec, params, agent), 0.0))
    n = min(expert.shape[0], agent.shape[0])
    mix = jax.random.uniform(key, (n, 1))
    inter = mix * expert[:n] + (1.0 - mix) * agent[:n]
    grads = jax.vmap(jax.grad(lambda x: logits(spec, params, x[None])[0]))(inter)
    penalty = jnp.mean((jnp.linalg.norm(grads, axis=-1) - 1.0) ** 2)
    return bce + spec.gradient_penalty * penalty, {"bce": bce, "gradient_penalty": penalty}


def update(
    spec: DiscSpec,
    state: DiscState,
    expert: jax.Array,
    agent: jax.Array,
    key: jax.Array,
    lr: jax.Array,
) -> tuple[DiscState, dict]:
    """One gradient step; metrics include how often D tells the two apart."""
    (_, metrics), grads = jax.value_and_grad(
        lambda p: loss(spec, p, expert, agent, key), has_aux=True
    )(state.params)
    params, opt = optim.step(state.params, grads, state.opt, lr)
    accuracy = 0.5 * (
        jnp.mean(logits(spec, state.params, expert) > 0)
        + jnp.mean(logits(spec, state.params, agent) < 0)
    )
    return DiscState(params=params, opt=opt), {**metrics, "accuracy": accuracy}


def reward(spec: DiscSpec, state: DiscState, x: jax.Array) -> jax.Array:
    """log D - log(1 - D) = D's logit, clipped to +-REWARD_CLIP."""
    return jax.lax.stop_gradient(jnp.clip(logits(spec, state.params, x), -REWARD_CLIP, REWARD_CLIP))
