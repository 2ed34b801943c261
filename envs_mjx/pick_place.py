"""Pick and place: grasp a 5 cm cube on the table and bring it to a goal in the air.

Paper defaults T = 50, k = 7, eps = 0.05; as released, 7 x 7 = 49 steps are used (horizon 49)
and eps was 0.10 (pass `distance_threshold=0.10` for the released threshold).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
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
    grasp_and_carry,
    sample_far,
    table_box,
)


@dataclasses.dataclass(frozen=True)
class PickPlaceConfig(ManipulationConfig):
    """Pick-and-place settings; goal heights are drawn from [goal_z_low, goal_z_high]."""

    goal_z_low: float = 0.45
    goal_z_high: float = 0.65
    min_goal_distance: float = 0.1  # keeps the goal from being solved at reset
    fixed_object: tuple[float, float, float] = (1.3, 0.65, BLOCK_REST_Z)
    fixed_goal: tuple[float, float, float] = (1.45, 0.8, 0.66)


class PickPlace(ManipulationEnv):
    """Grasp the cube and hold it at the goal; achieved goal = the cube's centre."""

    name: ClassVar[str] = "pick_place"
    config_cls: ClassVar[type[PickPlaceConfig]] = PickPlaceConfig
    config: PickPlaceConfig

    def object_xml(self) -> str:
        return cube_xml(1.3, 0.65)

    def contact_pairs(self) -> list[tuple[str, str, float]]:
        return cube_contact_pairs()

    def _reset_data(self, key: jax.Array) -> tuple[mjx.Data, jax.Array, dict[str, Any]]:
        """Cube on the table within 0.15 m of the centre; goal above the table, >= 0.1 m away."""
        cfg = self.config
        if cfg.fixed_positions:
            obj = jnp.asarray(cfg.fixed_object)
            goal = jnp.asarray(cfg.fixed_goal)
        else:
            key_obj, key_goal = jax.random.split(key)
            low, high = table_box(0.1, BLOCK_REST_Z, BLOCK_REST_Z)
            obj = jax.random.uniform(key_obj, (3,), minval=low, maxval=high)
            low, high = table_box(0.1, cfg.goal_z_low, cfg.goal_z_high)
            goal = sample_far(key_goal, low, high, obj, cfg.min_goal_distance)
        data = self._make_data(obj, goal, opening=gripper.FINGER_MAX)
        return data, goal, {}

    def demo_action(self, state: State) -> jax.Array:
        """Scripted: over the cube, down with open fingers, close, carry the cube to the goal."""
        obj = self.object_pos(state.data)
        return grasp_and_carry(
            state.obs["observation"], obj, obj, state.obs["desired_goal"], BLOCK_HALF + 0.003
        )
