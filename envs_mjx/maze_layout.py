"""Pure-JAX four-room maze layouts (the paper's appendix A.4 generator) and a BFS oracle.

A layout is a `[height, width]` 0/1 grid (1 = wall). A horizontal wall runs along row `hp` and a
vertical wall along column `wp`; each of the four half-walls has one gate (a free cell). The paper
draws gates from `(1, wp-1)` and `(wp+1, W-2)`, ranges that are empty when the wall sits next to the
border; we draw from the whole half-wall (`[0, wp-1]`, `[wp+1, W-1]`), which always has a cell, so
every layout is four rooms connected through four gates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def four_room_grid(key: jax.Array, width: int, height: int) -> jax.Array:
    """A random four-room layout, `[height, width]` float32, 1 where a wall stands."""
    k_wp, k_hp, k_g = jax.random.split(key, 3)
    wp = jax.random.randint(k_wp, (), 1, width - 1)  # vertical wall column in [1, W-2]
    hp = jax.random.randint(k_hp, (), 1, height - 1)  # horizontal wall row in [1, H-2]
    kg = jax.random.split(k_g, 4)
    # One gate per half-wall: columns of the horizontal wall left/right of wp, rows of the
    # vertical wall below/above hp.
    gate_left = jax.random.randint(kg[0], (), 0, wp)
    gate_right = jax.random.randint(kg[1], (), wp + 1, width)
    gate_low = jax.random.randint(kg[2], (), 0, hp)
    gate_high = jax.random.randint(kg[3], (), hp + 1, height)
    cols = jnp.arange(width)[None, :]
    rows = jnp.arange(height)[:, None]
    horizontal = (rows == hp) & (cols != gate_left) & (cols != gate_right)
    vertical = (cols == wp) & (rows != gate_low) & (rows != gate_high)
    # The crossing cell (hp, wp) is always wall: neither gate can sit there.
    return (horizontal | vertical).astype(jnp.float32)


def fixed_grid(width: int, height: int) -> jax.Array:
    """The layout of key 0, the same for every episode (the released code's fixed maze)."""
    return four_room_grid(jax.random.PRNGKey(0), width, height)


def sample_free_cell(key: jax.Array, free: jax.Array) -> jax.Array:
    """Index (flattened, row-major) of a uniformly drawn cell where `free` is true."""
    logits = jnp.where(free.reshape(-1), 0.0, -jnp.inf)
    return jax.random.categorical(key, logits)


def bfs_distances(grid: jax.Array, goal_cell: jax.Array) -> jax.Array:
    """Shortest path length (in cells, 4-connected) from every cell to `goal_cell`.

    Walls and unreachable cells get a large value (`height * width`). Computed by repeated
    relaxation, which is exact after `height * width` sweeps and traceable with a static count.
    """
    height, width = grid.shape
    big = jnp.float32(height * width)
    free = grid < 0.5
    dist = jnp.full((height * width,), big).at[goal_cell].set(0.0).reshape(height, width)

    def sweep(_, d):
        pad = jnp.pad(d, 1, constant_values=big)
        neighbours = jnp.minimum(
            jnp.minimum(pad[:-2, 1:-1], pad[2:, 1:-1]), jnp.minimum(pad[1:-1, :-2], pad[1:-1, 2:])
        )
        return jnp.where(free, jnp.minimum(d, neighbours + 1.0), big)

    return jax.lax.fori_loop(0, height * width, sweep, dist)


def neighbour_offsets() -> jax.Array:
    """The four moves as (drow, dcol)."""
    return jnp.array([[-1, 0], [1, 0], [0, -1], [0, 1]], jnp.int32)
