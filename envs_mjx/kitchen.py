"""Kitchen: a 9-DoF Franka-like arm opens a microwave door (the PIPER paper's kitchen task).

Model. A 7-hinge arm built from the Franka Panda's published modified-DH table (Craig convention:
each link frame sits at `(a, -d sin(alpha), d cos(alpha))` in its parent, rotated by `alpha` about
x, and turns about its local z), Franka-like link masses on capsule links, gravity compensation,
armature and damping, position actuators. A hand with two box finger pads on slides (0-0.04 m
each). A microwave whose door turns on a vertical hinge (range [-2.094, 0] rad, opening is
negative) carries a vertical capsule handle on a standoff. Only three contact pairs exist: each
pad and the palm with the handle; every other geom is visual.

Action (9-d, in [-1, 1]): joint-velocity commands for the 7 arm joints and the 2 fingers, as in
D4RL's Franka kitchen: position targets = current qpos + a * max_velocity * dt, clipped to the
joint ranges (max velocity 2.175 rad/s for joints 1-4, 2.61 rad/s for 5-7, 0.2 m/s per finger).

Observation (26-d, float32): arm and finger joint positions (9), their velocities (9), the hand's
grasp-site position (3), the handle position (3), the door angle and angular velocity (2).

Goal space (4-d), shared by achieved goals, desired goals and subgoals:
`[hand - handle (x, y, z), door_angle_scale * door angle]`, the grasp site (between the finger
pads) relative to the handle, and `door_angle_scale` = 0.25 m/rad. The desired goal is
`[0, 0, 0, door_angle_scale * target]` (target -0.75 rad): the hand on the handle of a door opened
to the target. Success (and sparse reward 0) is `||achieved - desired|| <= eps` with eps = 0.08:
with the hand on the handle that means the door within 0.32 rad of the target (D4RL counts 0.3
rad); with the door exactly at the target, the hand within 8 cm of the handle.
`state.metrics["door_angle"]` reports the angle and `state.metrics["door_open"]` D4RL's criterion
(|angle - target| <= 0.3 rad).

`goal_frame="world"` gives the first version's goal, `[hand x, y, z, door_angle_scale * door
angle]` with the handle's position at the open door as the desired hand position. That goal has a
trap: the hand passes through the door (only the pads and palm collide, with the handle), so a hand
parked at the open handle's position with the door shut is 0.1875 from the goal, closer than a hand
on the closed handle (0.276), and every way to success first moves away from the goal. At the
paper's size PIPER never succeeded with it (RESULTS.md; where its hand ended was not recorded). In
the handle's frame a hand off the handle is always farther from the goal than a hand on it.

Dense reward (SAC-Dense baseline): `-||hand - handle|| - |door angle - target|` (metres plus
radians), which first pulls the hand to the handle and then rewards opening the door to the target.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs_mjx.base import Env, EnvConfig, Obs, State

# Franka Panda modified DH parameters (a_{i-1}, d_i, alpha_{i-1}) of joints 1-7, metres/radians.
DH_TABLE: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
FLANGE_D = 0.107
ARM_LOW = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
ARM_HIGH = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
LINK_MASSES = (4.97, 0.646, 3.228, 3.587, 1.226, 1.666, 0.735)
FINGER_MAX = 0.04
# Joint-velocity limits of the 7 arm joints and the 2 fingers (rad/s, m/s).
MAX_VELOCITY = np.array([2.175] * 4 + [2.61] * 3 + [0.2] * 2)
# The Franka "ready" posture; episodes start near it with the fingers open.
HOME_QPOS = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])
# Hinge of the door (world) and the handle in the door's frame. Raised to 0.70 m and tilted
# grasps keep the wrist (joint 6) about 1 rad inside its limits along the whole arc.
HINGE_POS = (0.7, 0.1, 0.7)
HANDLE_LOCAL = (-0.06, -0.27, 0.0)
DOOR_RANGE = (-2.094, 0.0)
GOAL_FRAMES = ("handle", "world")
# Subgoal box of the hand's offset from the handle in the "handle" goal frame (metres).
HAND_OFFSET_RANGE = ((-0.45, -0.35, -0.30), (0.15, 0.35, 0.20))


@dataclasses.dataclass(frozen=True)
class KitchenConfig(EnvConfig):
    """Kitchen settings; T and k from the paper, the door target from the released data."""

    horizon: int = 225
    subgoal_period: int = 15
    distance_threshold: float = 0.08
    door_target: float = -0.75  # rad; opening is negative
    door_angle_scale: float = 0.25  # metres of goal distance per radian of door angle
    goal_frame: str = "handle"  # the hand part of goals: "handle" (relative to it) or "world"
    door_tolerance: float = 0.3  # rad; D4RL's task criterion, reported as metrics["door_open"]
    arm_noise: float = 0.1  # rad; uniform noise on the arm joints at reset
    grasp_pitch: float = 0.5  # rad the demo tilts the approach axis down (wrist-limit margin)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _arm_xml() -> str:
    """Nested link bodies from the DH table, then the hand, as MJCF text."""
    offsets = [(a, -d * math.sin(al), d * math.cos(al)) for a, d, al in DH_TABLE]
    next_offsets = [*offsets[1:], (0.0, 0.0, FLANGE_D)]
    opening = ""
    for i, (pos, nxt) in enumerate(zip(offsets, next_offsets, strict=True)):
        al = DH_TABLE[i][2]
        quat = (math.cos(al / 2), math.sin(al / 2), 0.0, 0.0)
        mass = LINK_MASSES[i]
        if np.linalg.norm(nxt) < 1e-9:  # joints 1-2 and 5-6 share an origin: a round link
            geom = f'<geom type="sphere" size="0.06" mass="{mass}"/>'
        else:
            geom = f'<geom type="capsule" size="0.05" fromto="0 0 0 {_fmt(nxt)}" mass="{mass}"/>'
        opening += (
            f'<body name="link{i + 1}" pos="{_fmt(pos)}" quat="{_fmt(quat)}" gravcomp="1">'
            f'<joint name="joint{i + 1}" range="{ARM_LOW[i]} {ARM_HIGH[i]}"/>{geom}\n'
        )
    # Franka mounts its hand at -pi/4 about the flange axis; fingers slide along the hand's y.
    hand_quat = (math.cos(-math.pi / 8), 0.0, 0.0, math.sin(-math.pi / 8))
    fingers = ""
    for side, sign in (("l", 1), ("r", -1)):
        fingers += f"""
      <body name="finger_{side}" pos="0 0 0.0584" gravcomp="1">
        <joint name="finger_{side}" type="slide" axis="0 {sign} 0" range="0 {FINGER_MAX}"
               armature="0.05" damping="10"/>
        <geom type="box" size="0.01 0.006 0.012" pos="0 {0.03 * sign} 0.012" mass="0.05"/>
        <geom name="pad_{side}" type="box" size="0.012 0.006 0.022" pos="0 {0.006 * sign} 0.045"
              mass="0.05" rgba="0.2 0.2 0.2 1"/>
      </body>"""
    hand = f"""
    <body name="hand" pos="0 0 {FLANGE_D}" quat="{_fmt(hand_quat)}" gravcomp="1">
      <geom name="palm" type="box" size="0.025 0.1 0.029" pos="0 0 0.029" mass="0.6"/>
      <site name="grasp" pos="0 0 0.1034" size="0.006" rgba="1 0 0 1"/>{fingers}
    </body>"""
    return opening + hand + "</body>" * len(DH_TABLE)


def _model_xml() -> str:
    """The whole scene as MJCF text (MJX-friendly options, primitives, three contact pairs)."""
    actuators = ""
    for i in range(7):
        torque = 87 if i < 4 else 12
        actuators += (
            f'<position name="act{i + 1}" joint="joint{i + 1}" kp="1000" kv="20" '
            f'forcerange="{-torque} {torque}" ctrlrange="{ARM_LOW[i]} {ARM_HIGH[i]}"/>\n'
        )
    for side in "lr":
        actuators += (
            f'<position name="act_finger_{side}" joint="finger_{side}" kp="1500" '
            f'forcerange="-20 20" ctrlrange="0 {FINGER_MAX}"/>\n'
        )
    pair = (
        'condim="3" friction="1 1 0.005 1e-4 1e-4" solref="0.01 1" solimp="0.95 0.99 0.001 0.5 2"'
    )
    hx, hy, hz = HANDLE_LOCAL
    return f"""
<mujoco model="kitchen">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler" solver="Newton"
          cone="pyramidal"><flag eulerdamp="disable"/></option>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.85 0.85 0.85 1"/>
    <joint armature="0.1" damping="1" axis="0 0 1"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom type="plane" size="2 2 0.1" rgba="0.3 0.3 0.3 1"/>
    <geom type="cylinder" size="0.08 0.05" pos="0 0 0.05"/>
    <geom type="capsule" size="0.06" fromto="0 0 0.1 0 0 0.25"/>
    {_arm_xml()}
    <body name="microwave" pos="{_fmt(HINGE_POS)}">
      <geom type="box" size="0.17 0.16 0.13" pos="0.18 -0.16 0" rgba="0.5 0.5 0.5 1"/>
      <geom type="box" size="0.17 0.16 {(HINGE_POS[2] - 0.13) / 2}"
            pos="0.18 -0.16 {-(HINGE_POS[2] + 0.13) / 2}" rgba="0.4 0.3 0.2 1"/>
      <body name="door">
        <joint name="door" range="{DOOR_RANGE[0]} {DOOR_RANGE[1]}" damping="1" armature="0.01"/>
        <geom name="door" type="box" size="0.01 0.155 0.125" pos="0 -0.16 0" mass="1.5"
              rgba="0.6 0.6 0.7 1"/>
        <geom type="box" size="0.025 0.006 0.006" pos="{hx / 2 - 0.005} {hy} {hz + 0.06}"/>
        <geom type="box" size="0.025 0.006 0.006" pos="{hx / 2 - 0.005} {hy} {hz - 0.06}"/>
        <geom name="handle" type="capsule" size="0.012 0.07" pos="{_fmt(HANDLE_LOCAL)}"
              mass="0.1" rgba="0.1 0.1 0.1 1"/>
        <site name="handle" pos="{_fmt(HANDLE_LOCAL)}" size="0.006"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="pad_l" geom2="handle" {pair}/>
    <pair geom1="pad_r" geom2="handle" {pair}/>
    <pair geom1="palm" geom2="handle" {pair}/>
  </contact>
  <actuator>
{actuators}  </actuator>
</mujoco>
"""


def _rotz(angle: jax.Array) -> jax.Array:
    """Rotation matrix about the world z axis."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Kitchen(Env):
    """A Franka-like arm must open a microwave door to -0.75 rad and hold its handle."""

    name: ClassVar[str] = "kitchen"
    config_cls: ClassVar[type[EnvConfig]] = KitchenConfig
    config: KitchenConfig

    def __init__(self, config: KitchenConfig):
        super().__init__(config)
        mj_model = mujoco.MjModel.from_xml_string(_model_xml())
        self._arm_qadr = np.array([mj_model.joint(f"joint{i + 1}").qposadr[0] for i in range(7)])
        self._finger_qadr = np.array([mj_model.joint(f"finger_{s}").qposadr[0] for s in "lr"])
        self._robot_qadr = np.concatenate([self._arm_qadr, self._finger_qadr])
        self._robot_dofadr = np.array(
            [mj_model.joint(f"joint{i + 1}").dofadr[0] for i in range(7)]
            + [mj_model.joint(f"finger_{s}").dofadr[0] for s in "lr"]
        )
        self._door_qadr = int(mj_model.joint("door").qposadr[0])
        self._door_dofadr = int(mj_model.joint("door").dofadr[0])
        self._grasp_site = mj_model.site("grasp").id
        self._handle_site = mj_model.site("handle").id
        self._hand_body = mj_model.body("hand").id
        self._robot_low = np.concatenate([ARM_LOW, [0.0, 0.0]])
        self._robot_high = np.concatenate([ARM_HIGH, [FINGER_MAX, FINGER_MAX]])
        self._finish_init(mj_model)

        if config.goal_frame not in GOAL_FRAMES:
            raise ValueError(
                f"goal_frame={config.goal_frame!r}: expected one of {', '.join(GOAL_FRAMES)}"
            )
        target = config.door_target
        c, s = math.cos(target), math.sin(target)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        open_handle = np.asarray(HINGE_POS) + rot @ np.asarray(HANDLE_LOCAL)
        self.goal_size = 4
        self.observation_size = 26
        self.action_size = 9
        scaled_door = [config.door_angle_scale * DOOR_RANGE[0], config.door_angle_scale * 0.0]
        # The hand's workspace around the microwave (the handle sweeps x 0.42-0.64, y -0.17-0.29
        # at z 0.70 over the door's range), in world coordinates: RAPS's reach targets.
        self.hand_low = np.array([0.30, -0.35, 0.45], np.float32)
        self.hand_high = np.array([0.80, 0.35, 0.95], np.float32)
        if config.goal_frame == "handle":
            hand_goal = np.zeros(3)
            # Offsets of the hand from the handle: the start (about -0.34, 0.19, -0.25 from the
            # closed handle) and the handle itself, with room around both.
            offset_low, offset_high = HAND_OFFSET_RANGE
        else:
            hand_goal = open_handle
            offset_low, offset_high = self.hand_low, self.hand_high
        self._desired_goal = np.concatenate([hand_goal, [config.door_angle_scale * target]]).astype(
            np.float32
        )
        self.subgoal_low = np.array([*offset_low, scaled_door[0]], np.float32)
        self.subgoal_high = np.array([*offset_high, scaled_door[1]], np.float32)

    # ----- the task's pieces ----------------------------------------------------------------
    def _reset_data(self, key: jax.Array) -> tuple[mjx.Data, jax.Array, dict[str, Any]]:
        """Arm near the ready posture (uniform joint noise), fingers open, door closed."""
        noise = jax.random.uniform(
            key, (7,), minval=-self.config.arm_noise, maxval=self.config.arm_noise
        )
        arm = jnp.clip(HOME_QPOS + noise, ARM_LOW, ARM_HIGH)
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        qpos = qpos.at[self._arm_qadr].set(arm)
        qpos = qpos.at[self._finger_qadr].set(FINGER_MAX)
        data = mjx.make_data(self.mjx_model).replace(qpos=qpos)
        data = data.replace(ctrl=qpos[self._robot_qadr])
        data = mjx.forward(self.mjx_model, data)
        return data, jnp.asarray(self._desired_goal), {}

    def _apply_action(self, data: mjx.Data, action: jax.Array, info: dict) -> mjx.Data:
        """Joint-velocity commands become position targets one control step ahead."""
        target = data.qpos[self._robot_qadr] + action * MAX_VELOCITY * self.dt
        return data.replace(ctrl=jnp.clip(target, self._robot_low, self._robot_high))

    def _door(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        return data.qpos[self._door_qadr], data.qvel[self._door_dofadr]

    def _observe(self, data: mjx.Data, desired_goal: jax.Array, info: dict) -> Obs:
        """Joint state, hand and handle positions, door angle and velocity; the goal pair."""
        hand = data.site_xpos[self._grasp_site]
        handle = data.site_xpos[self._handle_site]
        angle, speed = self._door(data)
        observation = jnp.concatenate(
            [
                data.qpos[self._robot_qadr],
                data.qvel[self._robot_dofadr],
                hand,
                handle,
                jnp.stack([angle, speed]),
            ]
        )
        if self.config.goal_frame == "handle":
            hand = hand - handle
        achieved = jnp.concatenate([hand, (self.config.door_angle_scale * angle)[None]])
        return {
            "observation": observation.astype(jnp.float32),
            "achieved_goal": achieved.astype(jnp.float32),
            "desired_goal": desired_goal.astype(jnp.float32),
        }

    def _door_metrics(self, state: State) -> State:
        """Adds the door angle and D4RL's success criterion to the step metrics."""
        angle = state.data.qpos[self._door_qadr]
        door_open = jnp.abs(angle - self.config.door_target) <= self.config.door_tolerance
        door_open = door_open.astype(jnp.float32)
        metrics = {**state.metrics, "door_angle": angle, "door_open": door_open}
        return state.replace(metrics=metrics)

    def reset(self, key: jax.Array) -> State:
        """Starts a new episode (pure; vmap over keys for a batch)."""
        return self._door_metrics(super().reset(key))

    def step(self, state: State, action: jax.Array) -> State:
        """Applies `action` for one control step and reports the door angle in the metrics."""
        return self._door_metrics(super().step(state, action))

    def dense_reward(self, state: State) -> jax.Array:
        """-||hand - handle|| - |door - target|: reach the handle, then open to the target."""
        obs = state.obs["observation"]
        reach = jnp.linalg.norm(obs[18:21] - obs[21:24])
        return -reach - jnp.abs(obs[24] - self.config.door_target)

    # ----- the scripted demonstration -------------------------------------------------------
    def demo_action(self, state: State) -> jax.Array:
        """Approach, grasp and pull the handle along the door's arc (pure JAX, resolved IK)."""
        data = state.data
        hand, hand_rot, jac = self._hand_kinematics(data)
        angle, _ = self._door(data)
        return _demo_controller(
            qpos=data.qpos[self._robot_qadr],
            hand=hand,
            hand_rot=hand_rot,
            jac=jac,
            handle=data.site_xpos[self._handle_site],
            door_angle=angle,
            door_target=self.config.door_target,
            pitch=self.config.grasp_pitch,
        )

    def reach_action(self, state: State, target: jax.Array, finger: jax.Array) -> jax.Array:
        """Resolved-rate action moving the grasp site towards `target` (world xyz), the hand
        facing the door as in the demo's approach, with finger command `finger` (-1 closes)."""
        data = state.data
        hand, hand_rot, jac = self._hand_kinematics(data)
        angle, _ = self._door(data)
        qpos = data.qpos[self._robot_qadr]
        rot = _grasp_rotation(angle, self.config.grasp_pitch)
        arm = _resolved_rate(qpos, hand, hand_rot, jac, target, rot)
        return jnp.concatenate([arm, jnp.stack([finger, finger])]).astype(jnp.float32)

    def _hand_kinematics(self, data: mjx.Data) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Grasp-site position, its rotation and the (6, 7) Jacobian over the arm joints."""
        hand = data.site_xpos[self._grasp_site]
        jacp, jacr = mjx.jac(self.mjx_model, data, hand, self._hand_body)
        arm_dofs = self._robot_dofadr[:7]
        jac = jnp.concatenate([jacp[arm_dofs].T, jacr[arm_dofs].T])
        return hand, data.site_xmat[self._grasp_site], jac


# A posture in the middle of the pull (IK of the handle at -0.4 rad): the null-space pull keeps
# the redundant joint near it, far from the limits.
_NOMINAL_QPOS = np.array([-0.35, -0.45, 0.15, -1.95, -0.3, 2.5, 1.2])


def _grasp_rotation(door_angle: jax.Array, pitch: float) -> jax.Array:
    """Hand frame that faces the door: z into it (tilted down), y along it, x roughly up."""
    c, s = jnp.cos(door_angle), jnp.sin(door_angle)
    z = jnp.stack([c * math.cos(pitch), s * math.cos(pitch), -jnp.full_like(c, math.sin(pitch))])
    y = jnp.stack([s, -c, jnp.zeros_like(c)])
    x = jnp.cross(y, z)
    return jnp.stack([x, y, z], axis=1)


def _demo_controller(
    qpos: jax.Array,
    hand: jax.Array,
    hand_rot: jax.Array,
    jac: jax.Array,
    handle: jax.Array,
    door_angle: jax.Array,
    door_target: float,
    pitch: float,
) -> jax.Array:
    """Resolved-rate controller of the demo; its phase comes from the state alone.

    `jac` is the (6, 7) position-and-rotation Jacobian of the grasp site over the arm joints.
    Phases: the target stands off the handle along the approach axis by an amount that shrinks
    with the sideways error (a funnel), the fingers close once the hand is at the handle, and a
    closed grasp moves the target along the door's arc towards the target angle, the hand's yaw
    following the door.
    """
    hinge = jnp.asarray(HINGE_POS)
    fingers = qpos[7:9]
    error = handle - hand
    distance = jnp.linalg.norm(error)
    grasped = (distance < 0.025) & (jnp.sum(fingers) < 0.034)
    close = grasped | (distance < 0.012)

    # Approach: stand off along the approach axis while the sideways error is large.
    approach_rot = _grasp_rotation(door_angle, pitch)
    axis = approach_rot[:, 2]
    sideways = error - jnp.dot(error, axis) * axis
    standoff = jnp.clip(4.0 * (jnp.linalg.norm(sideways) - 0.004), 0.0, 0.12)
    approach_target = handle - standoff * axis

    # Pull: lead the handle along its arc by at most 0.15 rad towards the target angle.
    lead = jnp.clip(door_target - door_angle, -0.15, 0.15)
    pull_angle = door_angle + lead
    pull_target = hinge + _rotz(lead) @ (hand - hinge)
    target = jnp.where(grasped, pull_target, approach_target)
    target_rot = jnp.where(grasped, _grasp_rotation(pull_angle, pitch), approach_rot)

    arm = _resolved_rate(qpos, hand, hand_rot, jac, target, target_rot)
    finger = jnp.where(close, -1.0, 1.0)
    return jnp.concatenate([arm, jnp.stack([finger, finger])]).astype(jnp.float32)


def _resolved_rate(
    qpos: jax.Array,
    hand: jax.Array,
    hand_rot: jax.Array,
    jac: jax.Array,
    target: jax.Array,
    target_rot: jax.Array,
) -> jax.Array:
    """Normalised arm joint velocities (7) driving the hand to `target` and `target_rot`."""
    linear = 5.0 * (target - hand)
    linear = linear / jnp.maximum(1.0, jnp.linalg.norm(linear) / 0.4)  # at most 0.4 m/s
    rot_error = 0.5 * jnp.sum(jnp.cross(hand_rot.T, target_rot.T), axis=0)
    angular = 4.0 * rot_error
    twist = jnp.concatenate([linear, angular])

    # Damped least squares plus a null-space pull to the nominal posture.
    damping = 0.05**2 * jnp.eye(6)
    pinv = jac.T @ jnp.linalg.solve(jac @ jac.T + damping, jnp.eye(6))
    null = jnp.eye(7) - pinv @ jac
    dq = pinv @ twist + null @ (1.0 * (jnp.asarray(_NOMINAL_QPOS) - qpos[:7]))
    arm = dq / MAX_VELOCITY[:7]
    return arm / jnp.maximum(1.0, jnp.max(jnp.abs(arm)))  # keep the direction when saturating
