"""The member axis (seeds x variants) of a vmapped run, sharded over devices.

Every leaf of a vmapped `TrainState` (and of the metrics) has the member axis first, and members
never interact, so one `shard_map` of the vmapped function over a 1-d mesh runs each device's
block of members with no communication at all. Member counts that do not divide the device count
are padded with copies of the last member, whose results are dropped.

    mesh = member_mesh(jax.devices())
    state = place(pad(state, padded_count(n, mesh.size)), mesh)
    run = member_chunk(trainer.run_chunk, mesh)   # jitted, the state donated
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "members"


def member_mesh(devices: Sequence[jax.Device]) -> Mesh:
    """A 1-d mesh over `devices` whose axis carries the members."""
    return Mesh(np.asarray(devices), (AXIS,))


def member_sharding(mesh: Mesh) -> NamedSharding:
    """Leading axis split over the mesh, the rest whole on each device."""
    return NamedSharding(mesh, PartitionSpec(AXIS))


def padded_count(members: int, devices: int) -> int:
    """The smallest multiple of `devices` that holds `members`."""
    return math.ceil(members / devices) * devices


def pad(tree: Any, count: int) -> Any:
    """`tree` with its leading axis grown to `count` by repeating the last entry."""

    def grow(x):
        extra = count - x.shape[0]
        if extra < 0:
            raise ValueError(f"cannot pad {x.shape[0]} members down to {count}")
        if extra == 0:
            return x
        return jnp.concatenate([x, jnp.repeat(x[-1:], extra, axis=0)], axis=0)

    return jax.tree.map(grow, tree)


def unpad(tree: Any, count: int) -> Any:
    """The first `count` members of `tree`."""
    return jax.tree.map(lambda x: x[:count], tree)


def place(tree: Any, mesh: Mesh) -> Any:
    """`tree` laid out with its members split over `mesh`."""
    return jax.device_put(tree, member_sharding(mesh))


def sharded(fn: Callable, mesh: Mesh) -> Callable:
    """`jax.vmap(fn)` run blockwise on every device of `mesh` (members are independent)."""
    spec = PartitionSpec(AXIS)
    # No collective runs inside, so the replication type checks (which constants inside
    # `lax.cond` branches trip) add nothing: every value is per device.
    return jax.shard_map(jax.vmap(fn), mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False)


def member_chunk(run_chunk: Callable, mesh: Mesh | None = None, donate: bool = True) -> Callable:
    """`run_chunk` over the member axis (vmapped, or sharded over `mesh`), jitted with its state
    donated.

    Donation lets XLA write the new state into the old one's buffers: without it a chunk holds
    an input and an output copy of every replay buffer, twice the state's memory (what capped
    the seeds per card when driving a run chunk by chunk). The caller must not read the state
    it passed in after the call. `donate=False` only serves to measure that difference.
    """
    fn = jax.vmap(run_chunk) if mesh is None else sharded(run_chunk, mesh)
    return jax.jit(fn, donate_argnums=0 if donate else ())
