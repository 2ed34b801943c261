"""The shared base of the Fetch-style tasks (pick and place, push, hollow).

A task supplies the XML of its object (a free body named "object") and its contact pairs, and
implements `_reset_data` and `demo_action`; this class builds the scene, applies actions and
builds the 20-d observation:
gripper pos (3), object pos (3), object - gripper (3), gripper linear velocity (3),
object linear velocity (3), object angular velocity (3, world frame), finger openings (2).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs_mjx import gripper
from envs_mjx.base import Env, EnvConfig, Obs, State, goal_distance


@dataclasses.dataclass(frozen=True)
class ManipulationConfig(EnvConfig):
    """Settings shared by the manipulation tasks.

    The physics is 0.005 s x 8 = 0.04 s per control step (the demos solve 64/64 resets of each
    task). At 0.01 s x 4 a pushed cube hops and slides on past where the pusher stops, and the
    carried ring is lost: the demos then solved push 14/16 and hollow 3/16 (pick 16/16).
    """

    horizon: int = 49  # the release uses 7 x 7 = 49 of its 50 steps
    subgoal_period: int = 7
    distance_threshold: float = 0.05
    physics_dt: float = 0.005
    n_substeps: int = 8
    fixed_positions: bool = False  # the release's fixed object start and goal
    # SAC-Dense's staged reward: -reach_weight * ||gripper - reach point|| - ||achieved - goal||;
    # 0 drops the reach stage (a probe of where its deterministic policy stalls, RESULTS.md)
    dense_reach_weight: float = 1.0


def quat_rotate(quat: jax.Array, vec: jax.Array) -> jax.Array:
    """Rotates `vec` by the unit quaternion `quat` (w, x, y, z)."""
    w, u = quat[0], quat[1:]
    t = 2.0 * jnp.cross(u, vec)
    return vec + w * t + jnp.cross(u, t)


def sample_far(
    key: jax.Array, low: jax.Array, high: jax.Array, anchor: jax.Array, min_dist: float
) -> jax.Array:
    """A uniform point of the box [low, high] at least `min_dist` from `anchor` (16 tries)."""
    low, high = jnp.asarray(low), jnp.asarray(high)
    points = jax.random.uniform(key, (16, low.shape[0]), minval=low, maxval=high)
    far = jnp.linalg.norm(points - anchor, axis=-1) >= min_dist
    # The first far candidate; if none is (probability ~0 for the boxes used), the farthest.
    index = jnp.where(
        jnp.any(far), jnp.argmax(far), jnp.argmax(jnp.linalg.norm(points - anchor, axis=-1))
    )
    return points[index]


class ManipulationEnv(Env):
    """Table, Fetch-style gripper and one free object; subclasses add the task."""

    goal_size = 3
    observation_size = 20
    action_size = 4
    subgoal_low = gripper.WORK_LOW.copy()
    subgoal_high = gripper.WORK_HIGH.copy()
    fingers_locked = False  # push keeps the gripper closed

    def __init__(self, config: ManipulationConfig):
        super().__init__(config)
        self.config: ManipulationConfig = config
        model = mujoco.MjModel.from_xml_string(self.scene_xml())
        self.gripper_ids = gripper.GripperIds.from_model(model)
        obj = model.joint("object")
        self._obj_qpos = int(obj.qposadr[0])
        self._obj_qvel = int(obj.dofadr[0])
        self._goal_mocap = int(model.body("goal").mocapid[0])
        self._finish_init(model)

    # ----- scene --------------------------------------------------------------------------
    def object_xml(self) -> str:
        """Bodies of the task (a free body named "object" and any fixed parts)."""
        raise NotImplementedError

    def contact_pairs(self) -> list[tuple[str, str, float]]:
        """(geom, geom, friction) that may touch; all else never collides (contype 0)."""
        raise NotImplementedError

    def scene_xml(self) -> str:
        """The whole MJCF of the task."""
        dt = self.config.physics_dt
        pairs = "".join(gripper.contact_pair(*pair) for pair in self.contact_pairs())
        return (
            f'<mujoco model="{self.name}">'
            '<compiler angle="radian" autolimits="true"/>'
            f"{gripper.options_xml(dt)}"
            '<default><geom contype="0" conaffinity="0"/></default>'
            "<worldbody>"
            '<light pos="1.3 0.75 2.0" dir="0 0 -1" directional="true"/>'
            f"{gripper.table_xml()}"
            f"{gripper.hand_xml(dt)}"
            f"{self.object_xml()}"
            '<body name="goal" mocap="true"><site name="goal" size="0.02" '
            'rgba="0 1 0 0.5"/></body>'
            "</worldbody>"
            f"<equality>{gripper.equality_xml()}</equality>"
            f"<actuator>{gripper.actuators_xml()}</actuator>"
            f"<contact>{pairs}</contact>"
            "</mujoco>"
        )

    # ----- reset helpers ------------------------------------------------------------------
    def _make_data(
        self, object_pos: jax.Array, goal: jax.Array, opening: float, mocap: dict | None = None
    ) -> mjx.Data:
        """Fresh data with the hand at its start, the object at `object_pos` and the goal marker."""
        data = mjx.make_data(self.mjx_model)
        qpos = jnp.asarray(self.mj_model.qpos0)
        qpos = qpos.at[self._obj_qpos : self._obj_qpos + 3].set(object_pos)
        qpos, ctrl = gripper.reset_gripper(
            qpos, data.ctrl, self.gripper_ids, jnp.asarray(gripper.HAND_START), opening
        )
        mocap_pos = data.mocap_pos.at[self._goal_mocap].set(goal)
        for index, pos in (mocap or {}).items():
            mocap_pos = mocap_pos.at[index].set(pos)
        data = data.replace(qpos=qpos, ctrl=ctrl, mocap_pos=mocap_pos)
        return mjx.forward(self.mjx_model, data)

    # ----- the Env pieces -----------------------------------------------------------------
    def _apply_action(self, data: mjx.Data, action: jax.Array, info: dict) -> mjx.Data:
        """Fetch-style: hand target = position + a[:3] * 0.05 m, fingers from a[3]."""
        return gripper.apply_gripper_action(data, action, self.gripper_ids, self.fingers_locked)

    def object_pos(self, data: mjx.Data) -> jax.Array:
        """World position of the object's origin, (3,)."""
        return data.qpos[self._obj_qpos : self._obj_qpos + 3]

    def object_quat(self, data: mjx.Data) -> jax.Array:
        """Orientation of the object (w, x, y, z), (4,)."""
        return data.qpos[self._obj_qpos + 3 : self._obj_qpos + 7]

    def _observe(self, data: mjx.Data, desired_goal: jax.Array, info: dict) -> Obs:
        """The 20-d observation, from qpos/qvel only (exact at the end of the step)."""
        ids = self.gripper_ids
        grip = gripper.hand_pos(data, ids)
        obj = self.object_pos(data)
        obj_vel = data.qvel[self._obj_qvel : self._obj_qvel + 3]
        # A free joint's angular velocity is in the body frame; report it in the world frame.
        obj_ang = quat_rotate(
            self.object_quat(data), data.qvel[self._obj_qvel + 3 : self._obj_qvel + 6]
        )
        observation = jnp.concatenate(
            [
                grip,
                obj,
                obj - grip,
                gripper.hand_vel(data, ids),
                obj_vel,
                obj_ang,
                gripper.finger_opening(data, ids),
            ]
        )
        return {
            "observation": observation.astype(jnp.float32),
            "achieved_goal": self.achieved_goal(data).astype(jnp.float32),
            "desired_goal": desired_goal.astype(jnp.float32),
        }

    def achieved_goal(self, data: mjx.Data) -> jax.Array:
        """The object's position; tasks may use another point of the object."""
        return self.object_pos(data)

    def reach_point(self, state: State) -> jax.Array:
        """Where the gripper should be to act on the object (the dense reward's first stage)."""
        return state.obs["observation"][3:6]

    def dense_reward(self, state: State) -> jax.Array:
        """Staged: -w ||gripper - reach point|| - ||achieved - desired|| (w: dense_reach_weight)."""
        grip = state.obs["observation"][:3]
        reach = self.config.dense_reach_weight * jnp.linalg.norm(grip - self.reach_point(state))
        return -reach - goal_distance(state.obs["achieved_goal"], state.obs["desired_goal"])


BLOCK_HALF = 0.025  # the 5 cm cube of pick_place and push
BLOCK_MASS = 0.1
BLOCK_REST_Z = gripper.TABLE_Z + BLOCK_HALF


def cube_xml(x: float, y: float) -> str:
    """The free cube of pick_place and push, resting on the table at (x, y)."""
    h = BLOCK_HALF
    return (
        f'<body name="object" pos="{x} {y} {BLOCK_REST_Z}"><freejoint name="object"/>'
        f'<geom name="object" type="box" size="{h} {h} {h}" mass="{BLOCK_MASS}" '
        'rgba="0.2 0.4 0.9 1"/></body>'
    )


def cube_contact_pairs() -> list[tuple[str, str, float]]:
    """Cube-table and finger-cube pairs (with their friction)."""
    return [("object", "table", gripper.TABLE_FRICTION)] + [
        (f, "object", 1.0) for f in gripper.FINGER_GEOMS
    ]


def table_box(margin: float, z_low: float, z_high: float) -> tuple[np.ndarray, np.ndarray]:
    """The box of positions `margin` inside the work area's xy, between z_low and z_high."""
    low = np.array([gripper.WORK_LOW[0] + margin, gripper.WORK_LOW[1] + margin, z_low])
    high = np.array([gripper.WORK_HIGH[0] - margin, gripper.WORK_HIGH[1] - margin, z_high])
    return low, high


def grasp_and_carry(
    observation: jax.Array,
    grasp_point: jax.Array,
    held_point: jax.Array,
    held_target: jax.Array,
    held_opening: float,
    approach_height: float = 0.06,
) -> jax.Array:
    """A phase controller whose phase is read off the observation, so it is a pure function.

    Phases: approach (fingers open, over `grasp_point` then straight down), close (at the grasp
    point), carry (once both fingers have stopped on the object: move `held_point` to
    `held_target`). Fingers narrower than `held_opening` but not shut count as holding.
    """
    grip = observation[:3]
    fingers = observation[18:20]
    rel = grasp_point - grip
    dist_xy = jnp.linalg.norm(rel[:2])
    near = (dist_xy < 0.02) & (jnp.abs(rel[2]) < 0.02)
    held = near & jnp.all(fingers < held_opening) & jnp.all(fingers > 0.004)
    # Descend only when over the grasp point, so the fingers straddle the object.
    hover = grasp_point + jnp.array([0.0, 0.0, approach_height])
    approach = jnp.where(dist_xy < 0.012, grasp_point, hover)
    move = jnp.where(
        held,
        gripper.move_action(held_point, held_target, 0.8),
        gripper.move_action(grip, jnp.where(near, grasp_point, approach), 1.2),
    )
    finger = jnp.where(near, -1.0, 1.0)
    return jnp.concatenate([move, finger[None]]).astype(jnp.float32)
