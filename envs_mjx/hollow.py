"""Hollow: pick up a square ring and lower it over a fixed vertical peg.

Paper defaults T = 100, k = 10, eps = 0.06. The peg is the released 0.01 x 0.01 x 0.04 half-size
box. The ring is four boxes, 12 cm square outside and 7 cm inside, 5 cm tall; achieved goal = the
ring's centre, desired goal = the ring's centre when it rests on the table around the peg.
The sizes make a false success impossible: resting flat beside the peg puts the centre at least
0.065 m from the goal, and resting on the peg's top puts it 0.08 m too high (eps = 0.06).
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
    ManipulationConfig,
    ManipulationEnv,
    grasp_and_carry,
    quat_rotate,
    table_box,
)

RING_OUTER = 0.06  # half-width of the outer square
RING_WALL = 0.0125  # half-thickness of a wall
RING_HALF_HEIGHT = 0.025
RING_MASS = 0.1
RING_REST_Z = gripper.TABLE_Z + RING_HALF_HEIGHT
PEG_HALF = (0.01, 0.01, 0.04)
PEG_TOP = gripper.TABLE_Z + 2 * PEG_HALF[2]
WALL_OFFSET = RING_OUTER - RING_WALL  # wall centre from the ring centre
# Ring-centre height at which the ring's bottom clears the peg's top by 1.5 cm.
CLEAR_Z = PEG_TOP + RING_HALF_HEIGHT + 0.015
CARRY_Z = CLEAR_Z + 0.02
# (name, centre, half-size): walls along y at +-x, walls along x at +-y between them.
_INNER = RING_OUTER - 2 * RING_WALL
WALLS = (
    ("wall_px", (WALL_OFFSET, 0.0), (RING_WALL, RING_OUTER)),
    ("wall_nx", (-WALL_OFFSET, 0.0), (RING_WALL, RING_OUTER)),
    ("wall_py", (0.0, WALL_OFFSET), (_INNER, RING_WALL)),
    ("wall_ny", (0.0, -WALL_OFFSET), (_INNER, RING_WALL)),
)
# The demo grasps the -y wall: its thickness lies along the fingers' closing axis.
GRASP_OFFSET = (0.0, -WALL_OFFSET, 0.0)


@dataclasses.dataclass(frozen=True)
class HollowConfig(ManipulationConfig):
    """Hollow settings; the ring starts 0.12-0.2 m from the peg in a random direction.

    With `random_peg`, the peg moves up to 0.1 m from `peg_xy` along each axis (the ring's start
    stays on the table by mirroring; keep ring_distance_high <= 0.2 for that to hold).
    """

    horizon: int = 100
    subgoal_period: int = 10
    distance_threshold: float = 0.06
    peg_xy: tuple[float, float] = gripper.TABLE_CENTER
    random_peg: bool = False  # also draw the peg within 0.1 m of `peg_xy`
    ring_distance_low: float = 0.12
    ring_distance_high: float = 0.2
    fixed_ring_xy: tuple[float, float] = (1.3, 0.6)


class Hollow(ManipulationEnv):
    """Put the ring over the peg; the peg is a mocap body, so its position can vary per env."""

    name: ClassVar[str] = "hollow"
    config_cls: ClassVar[type[HollowConfig]] = HollowConfig
    config: HollowConfig

    def __init__(self, config: HollowConfig):
        super().__init__(config)
        self._peg_mocap = int(self.mj_model.body("peg").mocapid[0])

    def object_xml(self) -> str:
        mass = RING_MASS / 4
        walls = "".join(
            f'<geom name="{name}" type="box" pos="{x} {y} 0" '
            f'size="{hx} {hy} {RING_HALF_HEIGHT}" mass="{mass}" rgba="0.9 0.5 0.1 1"/>'
            for name, (x, y), (hx, hy) in WALLS
        )
        px, py = self.config.peg_xy
        hx, hy, hz = PEG_HALF
        return (
            f'<body name="object" pos="1.3 0.6 {RING_REST_Z}"><freejoint name="object"/>'
            f'{walls}<site name="ring_centre" size="0.005"/></body>'
            f'<body name="peg" mocap="true" pos="{px} {py} {gripper.TABLE_Z + hz}">'
            f'<geom name="peg" type="box" size="{hx} {hy} {hz}" rgba="0.4 0.4 0.4 1"/></body>'
        )

    def contact_pairs(self) -> list[tuple[str, str, float]]:
        # The +-x walls span the ring's full outer square, so their corners are its lowest
        # points in any pose: table contact for those two walls alone is enough.
        table = [(w, "table", gripper.TABLE_FRICTION) for w in ("wall_px", "wall_nx")]
        peg = [(w, "peg", gripper.TABLE_FRICTION) for w, _, _ in WALLS]
        fingers = [(f, w, 1.0) for f in gripper.FINGER_GEOMS for w, _, _ in WALLS]
        return table + peg + fingers

    def _reset_data(self, key: jax.Array) -> tuple[mjx.Data, jax.Array, dict[str, Any]]:
        """Ring flat on the table 0.12-0.2 m from the peg (yaw 0); goal = ring around the peg."""
        cfg = self.config
        key_angle, key_dist, key_peg = jax.random.split(key, 3)
        peg_xy = jnp.asarray(cfg.peg_xy)
        if cfg.random_peg:
            peg_xy = peg_xy + jax.random.uniform(key_peg, (2,), minval=-0.1, maxval=0.1)
        if cfg.fixed_positions:
            ring_xy = jnp.asarray(cfg.fixed_ring_xy)
        else:
            angle = jax.random.uniform(key_angle, (), minval=-jnp.pi, maxval=jnp.pi)
            dist = jax.random.uniform(
                key_dist, (), minval=cfg.ring_distance_low, maxval=cfg.ring_distance_high
            )
            offset = dist * jnp.array([jnp.cos(angle), jnp.sin(angle)])
            # Mirror any coordinate that would leave the table: same distance, other side.
            low, high = table_box(0.05, 0.0, 0.0)
            ahead = peg_xy + offset
            outside = (ahead < low[:2]) | (ahead > high[:2])
            ring_xy = jnp.where(outside, peg_xy - offset, ahead)
        ring = jnp.concatenate([ring_xy, jnp.array([RING_REST_Z])])
        goal = jnp.concatenate([peg_xy, jnp.array([RING_REST_Z])])
        peg = jnp.concatenate([peg_xy, jnp.array([gripper.TABLE_Z + PEG_HALF[2]])])
        data = self._make_data(ring, goal, opening=gripper.FINGER_MAX, mocap={self._peg_mocap: peg})
        return data, goal, {}

    def grasp_point(self, data: mjx.Data) -> jax.Array:
        """The middle of the -y wall, at least as high as the hand can go."""
        point = self.object_pos(data) + quat_rotate(self.object_quat(data), jnp.array(GRASP_OFFSET))
        return point.at[2].max(gripper.HAND_FLOOR + 0.002)

    def reach_point(self, state: State) -> jax.Array:
        """The grasp point on the -y wall (the dense reward's first stage)."""
        return self.grasp_point(state.data)

    def demo_action(self, state: State) -> jax.Array:
        """Scripted: grasp the -y wall, lift clear of the peg, move over it, lower the ring."""
        ring = self.object_pos(state.data)
        goal = state.obs["desired_goal"]
        off_xy = jnp.linalg.norm(ring[:2] - goal[:2])
        high = ring[2] > CLEAR_Z - 0.005
        # Over the peg (or already around it): lower; else lift first, then move across high.
        over = off_xy < 0.012
        carry_xy = jnp.where(high, goal[:2], ring[:2])
        target = jnp.where(over, goal, jnp.concatenate([carry_xy, jnp.array([CARRY_Z])]))
        return grasp_and_carry(
            state.obs["observation"],
            self.grasp_point(state.data),
            ring,
            target,
            RING_WALL + 0.003,
        )
