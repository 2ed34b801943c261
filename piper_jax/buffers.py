"""Pure-JAX ring buffers of whole episodes: O(1) insert by modular index, uniform sampling.

Both levels store episode-major records (`[capacity, steps, ...]` per field), which makes
'future' hindsight relabelling and trajectory pairs simple: a sample is an (episode, step) pair.
"""

from __future__ import annotations

from typing import Any

import chex
import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class BufferState:
    """A ring of `capacity` episodes; `data` is a pytree of `[capacity, ...]` arrays."""

    data: Any
    insert_pos: jax.Array  # int32, next slot to write
    size: jax.Array  # int32, number of filled slots

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init(example_episode: Any, capacity: int) -> BufferState:
    """An empty buffer whose slots have the shapes and dtypes of `example_episode`."""
    data = jax.tree.map(
        lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example_episode
    )
    return BufferState(data=data, insert_pos=jnp.int32(0), size=jnp.int32(0))


def add(state: BufferState, episodes: Any) -> BufferState:
    """Writes a batch of episodes (leading axis B <= capacity) at the ring position."""
    batch = jax.tree.leaves(episodes)[0].shape[0]
    capacity = state.capacity
    chex.assert_trees_all_equal_structs(state.data, episodes)
    if batch > capacity:
        raise ValueError(f"cannot add {batch} episodes to a buffer of {capacity}")
    idx = (state.insert_pos + jnp.arange(batch)) % capacity
    data = jax.tree.map(lambda d, e: d.at[idx].set(e.astype(d.dtype)), state.data, episodes)
    return BufferState(
        data=data,
        insert_pos=(state.insert_pos + batch) % capacity,
        size=jnp.minimum(state.size + batch, capacity),
    )


def sample_episode_indices(state: BufferState, key: jax.Array, n: int) -> jax.Array:
    """`n` episode slots drawn uniformly from the filled part (`[0, size)`)."""
    return jax.random.randint(key, (n,), 0, jnp.maximum(state.size, 1))


def sample_recent_indices(state: BufferState, key: jax.Array, n: int, recent: int) -> jax.Array:
    """`n` episode slots drawn uniformly from the `recent` latest written: with `recent` 0 the
    very draws of `sample_episode_indices`; past what the ring holds, every filled slot (in
    other draws)."""
    if recent == 0:
        return sample_episode_indices(state, key, n)
    window = jnp.minimum(recent, jnp.maximum(state.size, 1))
    back = jax.random.randint(key, (n,), 0, window)  # 0 = the latest episode
    return (state.insert_pos - 1 - back) % state.capacity


def gather(state: BufferState, episode_idx: jax.Array) -> Any:
    """The episodes at `episode_idx` (`[n]` -> leading axis n)."""
    return jax.tree.map(lambda d: d[episode_idx], state.data)
