"""Running mean/std normaliser of network inputs, kept in the training state."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Normalizer:
    """Running statistics of a `[size]` input (Chan et al.'s parallel merge of moments)."""

    count: jax.Array  # scalar float32
    mean: jax.Array  # [size]
    m2: jax.Array  # [size], sum of squared deviations

    @classmethod
    def create(cls, size: int) -> Normalizer:
        zeros = jnp.zeros((size,), jnp.float32)
        return cls(count=jnp.zeros((), jnp.float32), mean=zeros, m2=zeros)

    def update(self, x: jax.Array) -> Normalizer:
        """Merges the rows of `x` (`[..., size]`) into the statistics."""
        x = x.reshape(-1, x.shape[-1]).astype(jnp.float32)
        n = jnp.float32(x.shape[0])
        batch_mean = x.mean(axis=0)
        batch_m2 = ((x - batch_mean) ** 2).sum(axis=0)
        total = self.count + n
        delta = batch_mean - self.mean
        mean = self.mean + delta * n / total
        m2 = self.m2 + batch_m2 + delta**2 * self.count * n / total
        return Normalizer(count=total, mean=mean, m2=m2)

    def std(self, eps: float) -> jax.Array:
        var = self.m2 / jnp.maximum(self.count, 1.0)
        return jnp.sqrt(jnp.maximum(var, eps**2))

    def normalize(self, x: jax.Array, eps: float, clip: float) -> jax.Array:
        """`clip((x - mean) / max(std, eps), -clip, clip)`."""
        return jnp.clip((x - self.mean) / self.std(eps), -clip, clip)
