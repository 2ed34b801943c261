"""Flax networks: MLP, tanh-squashed Gaussian actor, twin Q critics, scalar reward model."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "relu": nn.relu,
    "tanh": jnp.tanh,
    "elu": nn.elu,
}


class MLP(nn.Module):
    """Dense layers with an activation between them; no activation after the last.

    `dtype` is the compute type (bfloat16 for mixed precision); parameters stay float32 and the
    output is returned as float32.
    """

    hidden: Sequence[int]
    out: int
    activation: str = "relu"
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = act(nn.Dense(width, dtype=self.dtype)(x))
        return nn.Dense(self.out, dtype=self.dtype)(x).astype(jnp.float32)


class Actor(nn.Module):
    """Gaussian policy head: returns (mean, log_std) of the pre-tanh action."""

    hidden: Sequence[int]
    action_size: int
    activation: str = "relu"
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    dtype: Any = jnp.float32
    # "clip" (the release): no gradient reaches a log-std past either bound, so one pushed out
    # stays there; "tanh": the bounds approached smoothly, with a gradient everywhere.
    log_std_bound: str = "clip"

    @nn.compact
    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.action_size, self.activation, self.dtype)(x)
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, bound_log_std(log_std, self.log_std_min, self.log_std_max, self.log_std_bound)


def bound_log_std(raw: jax.Array, lo: float, hi: float, kind: str = "clip") -> jax.Array:
    """The actor head's raw log-std kept in [lo, hi]: clipped, or squashed smoothly by tanh."""
    if kind == "tanh":
        return lo + 0.5 * (hi - lo) * (jnp.tanh(raw) + 1.0)
    return jnp.clip(raw, lo, hi)


class TwinCritic(nn.Module):
    """Two independent Q networks on [input, action]; returns `[..., 2]`."""

    hidden: Sequence[int]
    activation: str = "relu"
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: jax.Array, action: jax.Array) -> jax.Array:
        xa = jnp.concatenate([x, action], axis=-1)
        q1 = MLP(self.hidden, 1, self.activation, self.dtype)(xa)
        q2 = MLP(self.hidden, 1, self.activation, self.dtype)(xa)
        return jnp.concatenate([q1, q2], axis=-1)


class RewardModel(nn.Module):
    """r_hat(s, g*, g): a scalar in (-1, 1) (tanh output)."""

    hidden: Sequence[int]
    activation: str = "tanh"
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        return jnp.tanh(MLP(self.hidden, 1, self.activation, self.dtype)(x))[..., 0]


def sample_tanh_gaussian(
    key: jax.Array, mean: jax.Array, log_std: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """A reparameterised tanh-Gaussian sample in (-1, 1) and its log-probability."""
    std = jnp.exp(log_std)
    pre = mean + std * jax.random.normal(key, mean.shape)
    action = jnp.tanh(pre)
    logp = -0.5 * (((pre - mean) / std) ** 2 + 2 * log_std + jnp.log(2 * jnp.pi))
    # log|d tanh(u)/du| = 2 (log 2 - u - softplus(-2u)), numerically stable
    log_det = 2.0 * (jnp.log(2.0) - pre - jax.nn.softplus(-2.0 * pre))
    return action, jnp.sum(logp - log_det, axis=-1)
