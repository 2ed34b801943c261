"""Push: with the gripper blocked closed, push a 5 cm cube to a goal on the table.

Paper defaults T = 50, k = 7, eps = 0.05; as released, 7 x 7 = 49 steps are used (horizon 49).
The release could not launch this task; its demo started the cube at (1.2, 0.65, 0.425) with the
goal at (1.45, 0.8, 0.42), which `fixed_positions=True` reproduces.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs_mjx import gripper
from envs_mjx.base import State
from envs_mjx.manipulation import (
    BLOCK_HALF,
    BLOCK_REST_Z,
    ManipulationConfig,
    ManipulationEnv,
    cube_contact_pairs,
    cube_xml,
    sample_far,
    table_box,
)

PUSH_Z = BLOCK_REST_Z  # grip-point height while pushing: the pads sit inside the face
TRAVEL_Z = BLOCK_REST_Z + 0.06  # height that clears the cube
STANDOFF = 0.055  # distance behind the cube's centre before going down
SLIDE_TIME = 0.08  # s: how far ahead the cube's velocity is extrapolated
CONTACT = BLOCK_HALF + gripper.FINGER_RADIUS  # centre-to-grip distance when touching a face


@dataclasses.dataclass(frozen=True)
class PushConfig(ManipulationConfig):
    """Push settings; the goal is at least `min_goal_distance` from the cube's start."""

    min_goal_distance: float = 0.1
    fixed_object: tuple[float, float, float] = (1.2, 0.65, BLOCK_REST_Z)
    fixed_goal: tuple[float, float, float] = (1.45, 0.8, 0.42)


class Push(ManipulationEnv):
    """Push the cube to the goal; achieved goal = the cube's centre."""

    name: ClassVar[str] = "push"
    config_cls: ClassVar[type[PushConfig]] = PushConfig
    config: PushConfig
    fingers_locked = True
    # The cube never leaves the table: subgoals live in the table-height band.
    subgoal_low = np.array([gripper.WORK_LOW[0], gripper.WORK_LOW[1], 0.41])
    subgoal_high = np.array([gripper.WORK_HIGH[0], gripper.WORK_HIGH[1], 0.45])

    def object_xml(self) -> str:
        return cube_xml(1.2, 0.65)

    def contact_pairs(self) -> list[tuple[str, str, float]]:
        return cube_contact_pairs()

    def _reset_data(self, key: jax.Array) -> tuple[mjx.Data, jax.Array, dict[str, Any]]:
        """Cube and goal on the table within 0.15 m of the centre, >= 0.1 m apart."""
        cfg = self.config
        if cfg.fixed_positions:
            obj = jnp.asarray(cfg.fixed_object)
            goal = jnp.asarray(cfg.fixed_goal)
        else:
            key_obj, key_goal = jax.random.split(key)
            low, high = table_box(0.1, BLOCK_REST_Z, BLOCK_REST_Z)
            obj = jax.random.uniform(key_obj, (3,), minval=low, maxval=high)
            goal = sample_far(key_goal, low, high, obj, cfg.min_goal_distance)
        data = self._make_data(obj, goal, opening=0.0)
        return data, goal, {}

    def _push_direction(self, obj: jax.Array, goal: jax.Array) -> jax.Array:
        """Unit xy direction from the cube to the goal, (2,)."""
        delta = goal[:2] - obj[:2]
        return delta / jnp.maximum(jnp.linalg.norm(delta), 1e-6)

    def reach_point(self, state: State) -> jax.Array:
        """The pushing position: behind the cube on the far side from the goal."""
        obj = state.obs["achieved_goal"]
        direction = self._push_direction(obj, state.obs["desired_goal"])
        return jnp.concatenate([obj[:2] - CONTACT * direction, jnp.array([PUSH_Z])])

    def demo_action(self, state: State) -> jax.Array:
        """Scripted: travel high to behind the cube, go down, push along the cube-goal line."""
        grip = state.obs["observation"][:3]
        obj = state.obs["achieved_goal"]
        goal = state.obs["desired_goal"]
        direction = self._push_direction(obj, goal)
        dist = jnp.linalg.norm(goal[:2] - obj[:2])
        rel = grip[:2] - obj[:2]
        along = rel @ direction  # negative when the gripper is behind the cube
        lateral = jnp.linalg.norm(rel - along * direction)
        low = grip[2] < PUSH_Z + 0.015
        behind = along < -(CONTACT - 0.005)
        # Once down behind the cube, keep pushing with a looser lateral tolerance.
        pushing = low & behind & (lateral < 0.02)
        ready = behind & (lateral < 0.01) & (jnp.abs(along + STANDOFF) < 0.015)
        # A pushed cube keeps sliding after the pusher stops: judge the push by where the cube
        # is heading (its velocity is in the observation), not by where it is.
        heading = obj[:2] + SLIDE_TIME * state.obs["observation"][12:14]
        dist_ahead = jnp.linalg.norm(goal[:2] - heading)
        # Push: aim the grip point past the touching position on the cube-goal line, by a lead
        # that shrinks near the goal.
        lead = jnp.clip(0.5 * dist_ahead, 0.003, 0.012)
        push_xy = obj[:2] + (lead - CONTACT) * direction
        standoff_xy = obj[:2] - STANDOFF * direction
        # Rising while touching the cube would lift its side by friction: back away as it rises,
        # and only cross over to the standoff point once clear of the cube's top.
        near = jnp.linalg.norm(rel) < 0.08
        away_xy = obj[:2] + 0.08 * rel / jnp.maximum(jnp.linalg.norm(rel), 1e-6)
        rise_xy = jnp.where(near, away_xy, grip[:2])
        travel_xy = jnp.where(grip[2] > TRAVEL_Z - 0.01, standoff_xy, rise_xy)
        target = jnp.where(
            pushing,
            jnp.concatenate([push_xy, jnp.array([PUSH_Z])]),
            jnp.where(
                ready,
                jnp.concatenate([standoff_xy, jnp.array([PUSH_Z])]),
                jnp.concatenate([travel_xy, jnp.array([TRAVEL_Z])]),
            ),
        )
        # Stop at the goal; a small overshoot (< 3 cm) is not worth going around the cube again.
        stop = (dist_ahead < 0.01) | (~pushing & (dist < 0.03))
        target = jnp.where(stop, grip, target)
        move = gripper.move_action(grip, target, 1.0)
        return jnp.concatenate([move, jnp.array([-1.0])]).astype(jnp.float32)
