"""Four-room maze navigation: a closed gripper at fixed height moves across a random maze.

The table's work area is a `width x height` grid of `cell` metre cells (default 10 x 11 = 110,
as the paper). Walls are box mocap bodies, one per cell that a wall can occupy (the row `hp` and
the column `wp`: `width + height - 1` of them); at reset each is put on its cell or parked under
the table, so every env of a vmapped batch has its own maze with one shared model. Walls collide
with the gripper only (explicit contact pairs), which keeps MJX's collision work at
`width + height - 1` sphere-box tests per substep.

The gripper is a sphere on two slide joints (x, y) with position actuators; its target each step
is its position plus `0.05 m * action[:2]` (action[2] and the finger command action[3] are
ignored: the gripper is closed at fixed height). A one-cell gate leaves
`cell - 2 * gripper_radius` of clearance. The observation is [gripper position (3), grid (W*H)],
the achieved goal the gripper position.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs_mjx import maze_layout
from envs_mjx.base import Env, EnvConfig, Obs, State

TABLE_Z = 0.40
ORIGIN = (1.05, 0.475)  # lower-left corner of the grid, metres
GRIPPER_Z = 0.425


@dataclasses.dataclass(frozen=True)
class MazeConfig(EnvConfig):
    """Maze settings; numbers from the paper (T 225, k 15, eps 0.05) unless noted."""

    horizon: int = 225
    subgoal_period: int = 15
    distance_threshold: float = 0.05
    width: int = 10  # cells along x
    height: int = 11  # cells along y
    cell: float = 0.05  # metres; a gate is one cell wide
    gripper_radius: float = 0.015
    layout: str = "random"  # "random" (new maze every reset), "fixed" (key 0), "open" (no walls)
    goal_radius_cells: int = 0  # > 0: goal within this Chebyshev distance of the start cell
    action_scale: float = 0.05  # metres of target offset per unit action, per control step


def _mjcf(cfg: MazeConfig) -> str:
    """The maze's MJCF: table, gripper on two slides, one parked wall box per wall slot."""
    n_walls = cfg.width + cfg.height - 1
    span_x, span_y = cfg.width * cfg.cell, cfg.height * cfg.cell
    r = cfg.gripper_radius
    half = cfg.cell / 2
    walls = "\n".join(
        f'    <body name="wall{i}" mocap="true" pos="0 0 -1">'
        f'<geom name="wall{i}" type="box" size="{half} {half} 0.02" contype="0" conaffinity="0"'
        f' rgba="0.35 0.35 0.4 1"/></body>'
        for i in range(n_walls)
    )
    pairs = "\n".join(
        f'    <pair geom1="gripper" geom2="wall{i}" condim="1" solref="0.004 1"/>'
        for i in range(n_walls)
    )
    return f"""
<mujoco model="maze">
  <option timestep="{cfg.physics_dt}" integrator="Euler" solver="Newton" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>
  <worldbody>
    <light pos="1.3 0.75 2.0" dir="0 0 -1"/>
    <geom name="table" type="box" pos="1.3 0.75 {TABLE_Z - 0.02}" size="0.35 0.35 0.02"
          contype="0" conaffinity="0" rgba="0.8 0.7 0.55 1"/>
    <body name="gripper" pos="{ORIGIN[0]} {ORIGIN[1]} {GRIPPER_Z}">
      <joint name="gx" type="slide" axis="1 0 0" range="{r} {span_x - r}" damping="80"/>
      <joint name="gy" type="slide" axis="0 1 0" range="{r} {span_y - r}" damping="80"/>
      <geom name="gripper" type="sphere" size="{r}" mass="1" contype="0" conaffinity="0"
            rgba="0.2 0.4 0.9 1"/>
    </body>
{walls}
    <site name="goal" pos="0 0 -1" size="0.015" rgba="1 0 0 1"/>
  </worldbody>
  <contact>
{pairs}
  </contact>
  <actuator>
    <position name="ax" joint="gx" kp="2000" forcerange="-60 60" ctrlrange="{r} {span_x - r}"/>
    <position name="ay" joint="gy" kp="2000" forcerange="-60 60" ctrlrange="{r} {span_y - r}"/>
  </actuator>
</mujoco>
"""


class Maze(Env):
    """Four-room maze navigation (paper task i)."""

    name: ClassVar[str] = "maze"
    config_cls: ClassVar[type[EnvConfig]] = MazeConfig

    def __init__(self, config: MazeConfig):
        super().__init__(config)
        if config.layout not in ("random", "fixed", "open"):
            raise ValueError(f"layout must be 'random', 'fixed' or 'open', got {config.layout!r}")
        if config.width < 4 or config.height < 4:
            raise ValueError("maze width and height must be at least 4 cells")
        if 2 * config.gripper_radius >= config.cell:
            raise ValueError("gripper_radius too large: the gripper would not fit through a gate")
        self.cfg = config
        self.n_cells = config.width * config.height
        self.goal_size = 3
        self.action_size = 4
        self.observation_size = 3 + self.n_cells
        lo = np.array([ORIGIN[0], ORIGIN[1], GRIPPER_Z], np.float32)
        hi = lo + np.array([config.width * config.cell, config.height * config.cell, 0.0])
        self.subgoal_low = lo
        self.subgoal_high = hi.astype(np.float32)
        self._finish_init(mujoco.MjModel.from_xml_string(_mjcf(config)))

    # ----- geometry ---------------------------------------------------------------------
    def cell_centre(self, flat_cell: jax.Array) -> jax.Array:
        """World (x, y, z) of the centre of a row-major cell index."""
        row, col = jnp.divmod(flat_cell, self.cfg.width)
        x = ORIGIN[0] + (col + 0.5) * self.cfg.cell
        y = ORIGIN[1] + (row + 0.5) * self.cfg.cell
        return jnp.stack([x, y, jnp.full_like(x, GRIPPER_Z)]).astype(jnp.float32)

    def cell_of(self, pos: jax.Array) -> jax.Array:
        """Row-major cell index containing world position `pos` (x, y, ...)."""
        col = jnp.clip(
            ((pos[0] - ORIGIN[0]) / self.cfg.cell).astype(jnp.int32), 0, self.cfg.width - 1
        )
        row = jnp.clip(
            ((pos[1] - ORIGIN[1]) / self.cfg.cell).astype(jnp.int32), 0, self.cfg.height - 1
        )
        return row * self.cfg.width + col

    def _wall_positions(self, grid: jax.Array) -> jax.Array:
        """Mocap positions `[n_walls, 3]` for a grid whose walls lie on one row and one column."""
        cfg = self.cfg
        # Wall slots: every cell of the wall row, then every cell of the wall column but the
        # crossing. Row and column are recovered from the grid (the row full but for 2 gates).
        hp = jnp.argmax(grid.sum(axis=1))
        wp = jnp.argmax(grid.sum(axis=0))
        row_cells = hp * cfg.width + jnp.arange(cfg.width)
        col_rows = jnp.arange(cfg.height)
        col_rows = jnp.where(col_rows >= hp, col_rows + 1, col_rows)[: cfg.height - 1]
        col_cells = col_rows * cfg.width + wp
        cells = jnp.concatenate([row_cells, col_cells])
        is_wall = grid.reshape(-1)[cells] > 0.5
        centres = jax.vmap(self.cell_centre)(cells)
        centres = centres.at[:, 2].set(TABLE_Z + 0.02)
        parked = jnp.array([0.0, 0.0, -1.0])
        return jnp.where(is_wall[:, None], centres, parked)

    # ----- the task's pieces ------------------------------------------------------------
    def _grid(self, key: jax.Array) -> jax.Array:
        cfg = self.cfg
        if cfg.layout == "random":
            return maze_layout.four_room_grid(key, cfg.width, cfg.height)
        if cfg.layout == "fixed":
            return maze_layout.fixed_grid(cfg.width, cfg.height)
        return jnp.zeros((cfg.height, cfg.width), jnp.float32)

    def _reset_data(self, key: jax.Array) -> tuple[mjx.Data, jax.Array, dict[str, Any]]:
        cfg = self.cfg
        k_grid, k_start, k_goal = jax.random.split(key, 3)
        grid = self._grid(k_grid)
        free = grid < 0.5
        start = maze_layout.sample_free_cell(k_start, free)
        goal_free = free.reshape(-1).at[start].set(False)
        if cfg.goal_radius_cells > 0:
            rows, cols = jnp.divmod(jnp.arange(self.n_cells), cfg.width)
            srow, scol = jnp.divmod(start, cfg.width)
            near = jnp.maximum(jnp.abs(rows - srow), jnp.abs(cols - scol)) <= cfg.goal_radius_cells
            goal_free = goal_free & near
        goal_cell = maze_layout.sample_free_cell(k_goal, goal_free)
        start_pos = self.cell_centre(start)
        goal = self.cell_centre(goal_cell)
        data = mjx.make_data(self.mjx_model)
        qpos = (start_pos[:2] - jnp.array(ORIGIN)).astype(jnp.float32)
        data = data.replace(
            qpos=qpos,
            ctrl=qpos,
            mocap_pos=self._wall_positions(grid) if cfg.layout != "open" else data.mocap_pos,
        )
        # The planner's distance field: the maze and the goal are fixed for the episode, so the
        # BFS (height * width sequential sweeps) runs once here instead of at every step. Training
        # resets pay for it without using it: 0.36 ms of a 0.68 ms reset of 16 envs on the CPU,
        # about 0.1% of a paper-size training step; cheaper than a second reset path.
        goal_dist = maze_layout.bfs_distances(grid, goal_cell).reshape(-1)
        return data, goal, {"grid": grid.reshape(-1), "goal_dist": goal_dist}

    def _apply_action(self, data: mjx.Data, action: jax.Array, info: dict) -> mjx.Data:
        # Target relative to where the gripper is now, not to the last target, so that pushing
        # against a wall does not wind the target up into it.
        ctrl = data.qpos[:2] + self.cfg.action_scale * action[:2]
        lo, hi = self.mj_model.actuator_ctrlrange[:, 0], self.mj_model.actuator_ctrlrange[:, 1]
        return data.replace(ctrl=jnp.clip(ctrl, lo, hi))

    def gripper_position(self, data: mjx.Data) -> jax.Array:
        """World position of the gripper centre."""
        xy = data.qpos[:2] + jnp.array(ORIGIN, jnp.float32)
        return jnp.concatenate([xy, jnp.array([GRIPPER_Z], jnp.float32)])

    def _observe(self, data: mjx.Data, desired_goal: jax.Array, info: dict) -> Obs:
        pos = self.gripper_position(data)
        return {
            "observation": jnp.concatenate([pos, info["grid"]]).astype(jnp.float32),
            "achieved_goal": pos,
            "desired_goal": desired_goal.astype(jnp.float32),
        }

    # ----- scripted planner (test oracle; the paper uses no maze demo) -------------------------
    def demo_action(self, state: State) -> jax.Array:
        """Follows the BFS shortest path over the grid to the goal cell, then to the goal."""
        cfg = self.cfg
        pos = state.obs["achieved_goal"]
        goal_cell = self.cell_of(state.obs["desired_goal"])
        dist = state.info["goal_dist"].reshape(cfg.height, cfg.width)
        cell = self.cell_of(pos)
        row, col = jnp.divmod(cell, cfg.width)
        moves = maze_layout.neighbour_offsets()
        nrow, ncol = row + moves[:, 0], col + moves[:, 1]
        inside = (nrow >= 0) & (nrow < cfg.height) & (ncol >= 0) & (ncol < cfg.width)
        nd = jnp.where(
            inside, dist[jnp.clip(nrow, 0, cfg.height - 1), jnp.clip(ncol, 0, cfg.width - 1)], 1e9
        )
        best = jnp.argmin(nd)
        next_cell = jnp.clip(nrow[best], 0, cfg.height - 1) * cfg.width + jnp.clip(
            ncol[best], 0, cfg.width - 1
        )
        at_goal_cell = cell == goal_cell
        target = jnp.where(at_goal_cell, state.obs["desired_goal"], self.cell_centre(next_cell))
        err = (target - pos)[:2]
        # Straighten up first: move along the path only once the sideways error is small, so the
        # sphere does not clip the corner of a gate.
        along = jnp.abs(moves[best][::-1]).astype(jnp.float32)  # (dx, dy) axis of the move
        side_err = err * (1.0 - along)
        gate = jnp.where(at_goal_cell | (jnp.linalg.norm(side_err) < 0.008), 1.0, 0.0)
        err = side_err + gate * err * along
        move = jnp.clip(err / cfg.action_scale * 1.5, -1.0, 1.0)
        return jnp.concatenate([move, jnp.zeros(2, jnp.float32)])

    def solvable(self, state: State) -> jax.Array:
        """True when the start cell reaches the goal cell over free cells (BFS)."""
        dist = state.info["goal_dist"]
        return dist[self.cell_of(state.obs["achieved_goal"])] < self.n_cells
