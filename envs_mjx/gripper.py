"""The Fetch-style end effector: a hand on three world-aligned slides with two capsule fingers.

The hand body sits at the world origin on slide joints along x, y and z, so its joint positions
ARE its world position (no forward kinematics needed to observe it). Position actuators drive the
slides; as in Fetch, each control step moves the target to `current position + a[:3] * 0.05 m`
(re-anchoring at the current position means a blocked hand never winds up). The fingers are
vertical capsules on slide joints along +y and -y: opening q in [0, 0.045] per finger, so the gap
between the pads is 2 q; an equality keeps the two openings equal, as in a parallel gripper.
The floor of the z slide keeps the pads just above the table top, which stops the hand at the
table without finger-table contact pairs (constraint rows are the cost).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

TABLE_Z = 0.40  # table top
TABLE_CENTER = (1.3, 0.75)
TABLE_HALF = (0.25, 0.35)
# The released work area (the higher level's subgoal box).
WORK_LOW = np.array([1.05, 0.48, 0.41])
WORK_HIGH = np.array([1.55, 1.02, 0.70])

ACTION_SCALE = 0.05  # metres of target motion per control step at |a| = 1
FINGER_RADIUS = 0.008
FINGER_HALF_LENGTH = 0.012
FINGER_OFFSET_Z = 0.0  # capsule centre above the grip point
FINGER_MAX = 0.045  # opening of one finger, m
# Lowest grip point: the capsule bottoms end 1 mm above the table.
HAND_FLOOR = TABLE_Z + FINGER_HALF_LENGTH + FINGER_RADIUS - FINGER_OFFSET_Z + 0.001
# The hand's target box: the work area widened so it can get behind an object at its edge.
HAND_LOW = np.array([1.0, 0.43, HAND_FLOOR])
HAND_HIGH = np.array([1.6, 1.07, 0.80])
HAND_START = np.array([1.3, 0.75, 0.55])

HAND_KP = 2000.0
HAND_FORCE = 60.0
FINGER_KP = 300.0
FINGER_FORCE = 15.0
HAND_MASS = 1.0
FINGER_MASS = 0.05

# Contact settings that held a 0.1 kg cube in MJX (see the reference notes).
CONTACT_ATTRS = 'condim="3" solref="0.01 1" solimp="0.95 0.99 0.001 0.5 2"'
# Object-table sliding friction. A cube pushed at height h tips once h > half-width / friction:
# at 1.0 a push at mid-height is on that edge (and tipped cubes in trials), so objects slide at 0.5.
TABLE_FRICTION = 0.5
FINGER_GEOMS = ("finger_l", "finger_r")


def hand_damping(physics_dt: float) -> float:
    """Slide damping of the hand: explicit Euler is stable while damping * dt / mass stays small."""
    return float(min(80.0, 0.4 / physics_dt))


def options_xml(physics_dt: float) -> str:
    """The solver options every manipulation scene uses (measured to work in MJX); the solver's
    iteration budget comes from the env config (`Env._finish_init`)."""
    return (
        f'<option timestep="{physics_dt}" integrator="Euler" cone="pyramidal" solver="Newton">'
        '<flag eulerdamp="disable"/></option>'
    )


def table_xml() -> str:
    """The table top as a plane at z = 0.40 (infinite for collision) and a visual slab."""
    cx, cy = TABLE_CENTER
    hx, hy = TABLE_HALF
    return (
        f'<geom name="table" type="plane" pos="{cx} {cy} {TABLE_Z}" size="{hx} {hy} 0.01" '
        'rgba="0.6 0.5 0.4 1"/>'
        f'<geom name="table_slab" type="box" pos="{cx} {cy} {TABLE_Z - 0.2}" '
        f'size="{hx} {hy} 0.2" rgba="0.6 0.5 0.4 1" group="1"/>'
    )


def hand_xml(physics_dt: float) -> str:
    """The hand body with its three slides, a visual palm, a grip site and two fingers."""
    damp = hand_damping(physics_dt)
    r, h, oz = FINGER_RADIUS, FINGER_HALF_LENGTH, FINGER_OFFSET_Z
    fingers = []
    for name, sign in (("finger_l", 1), ("finger_r", -1)):
        y = sign * r
        fingers.append(
            f'<body name="{name}" gravcomp="1">'
            f'<joint name="{name}" type="slide" axis="0 {sign} 0" range="0 {FINGER_MAX}" '
            'damping="2"/>'
            f'<geom name="{name}" type="capsule" fromto="0 {y} {oz - h} 0 {y} {oz + h}" '
            f'size="{r}" mass="{FINGER_MASS}" rgba="0.2 0.2 0.2 1"/>'
            "</body>"
        )
    slides = "".join(
        f'<joint name="hand_{ax}" type="slide" axis="{v}" damping="{damp}"{rng}/>'
        for ax, v, rng in (
            ("x", "1 0 0", ""),
            ("y", "0 1 0", ""),
            ("z", "0 0 1", f' range="{HAND_FLOOR} 2.0"'),
        )
    )
    return (
        '<body name="hand" gravcomp="1">'
        f"{slides}"
        f'<geom name="palm" type="box" pos="0 0 {oz + h + 0.02}" size="0.015 0.06 0.012" '
        f'mass="{HAND_MASS}" rgba="0.3 0.3 0.35 1"/>'
        '<site name="grip" size="0.006" rgba="1 0 0 1"/>'
        f"{''.join(fingers)}"
        "</body>"
    )


def actuators_xml() -> str:
    """Position actuators for the three hand slides and the two fingers."""
    hand = "".join(
        f'<position name="hand_{ax}" joint="hand_{ax}" kp="{HAND_KP}" '
        f'forcerange="{-HAND_FORCE} {HAND_FORCE}"/>'
        for ax in "xyz"
    )
    fingers = "".join(
        f'<position name="{f}" joint="{f}" kp="{FINGER_KP}" ctrlrange="0 {FINGER_MAX}" '
        f'forcerange="{-FINGER_FORCE} {FINGER_FORCE}"/>'
        for f in FINGER_GEOMS
    )
    return hand + fingers


def equality_xml() -> str:
    """Couples the fingers (one equality row): a free finger pair lets a held object slide out."""
    return '<joint joint1="finger_l" joint2="finger_r" solref="0.02 1"/>'


def contact_pair(geom1: str, geom2: str, friction: float = 1.0) -> str:
    """One explicit contact pair with the shared settings and sliding `friction`."""
    return (
        f'<pair geom1="{geom1}" geom2="{geom2}" {CONTACT_ATTRS} '
        f'friction="{friction} {friction} 0.005 0.0001 0.0001"/>'
    )


@dataclasses.dataclass(frozen=True)
class GripperIds:
    """Addresses of the gripper in qpos, qvel and ctrl, resolved once from the CPU model."""

    hand_qpos: np.ndarray  # (3,)
    hand_qvel: np.ndarray  # (3,)
    finger_qpos: np.ndarray  # (2,)
    hand_ctrl: np.ndarray  # (3,)
    finger_ctrl: np.ndarray  # (2,)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> GripperIds:
        """Looks the gripper's joints and actuators up by name."""
        hand = [model.joint(f"hand_{ax}") for ax in "xyz"]
        fingers = [model.joint(f) for f in FINGER_GEOMS]
        return cls(
            hand_qpos=np.array([j.qposadr[0] for j in hand]),
            hand_qvel=np.array([j.dofadr[0] for j in hand]),
            finger_qpos=np.array([j.qposadr[0] for j in fingers]),
            hand_ctrl=np.array([model.actuator(f"hand_{ax}").id for ax in "xyz"]),
            finger_ctrl=np.array([model.actuator(f).id for f in FINGER_GEOMS]),
        )


def hand_pos(data: mjx.Data, ids: GripperIds) -> jax.Array:
    """World position of the grip point, (3,)."""
    return data.qpos[ids.hand_qpos]


def hand_vel(data: mjx.Data, ids: GripperIds) -> jax.Array:
    """World linear velocity of the hand, (3,)."""
    return data.qvel[ids.hand_qvel]


def finger_opening(data: mjx.Data, ids: GripperIds) -> jax.Array:
    """Opening of each finger in metres, (2,)."""
    return data.qpos[ids.finger_qpos]


def finger_target(command: jax.Array) -> jax.Array:
    """Maps a finger command in [-1, 1] (-1 closed, +1 open) to a per-finger opening."""
    return (jnp.clip(command, -1.0, 1.0) + 1.0) * (0.5 * FINGER_MAX)


def apply_gripper_action(
    data: mjx.Data, action: jax.Array, ids: GripperIds, fingers_locked: bool = False
) -> mjx.Data:
    """Sets hand targets to position + a[:3] * 0.05 (clipped to the hand box) and the fingers."""
    target = hand_pos(data, ids) + action[:3] * ACTION_SCALE
    target = jnp.clip(target, HAND_LOW, HAND_HIGH)
    opening = jnp.zeros(()) if fingers_locked else finger_target(action[3])
    ctrl = data.ctrl.at[ids.hand_ctrl].set(target).at[ids.finger_ctrl].set(opening)
    return data.replace(ctrl=ctrl)


def reset_gripper(
    qpos: jax.Array, ctrl: jax.Array, ids: GripperIds, pos: jax.Array, opening: float
) -> tuple[jax.Array, jax.Array]:
    """Puts the hand at `pos` with both fingers at `opening`, targets equal to the state."""
    qpos = qpos.at[ids.hand_qpos].set(pos).at[ids.finger_qpos].set(opening)
    ctrl = ctrl.at[ids.hand_ctrl].set(pos).at[ids.finger_ctrl].set(opening)
    return qpos, ctrl


def move_action(grip: jax.Array, target: jax.Array, gain: float = 1.0) -> jax.Array:
    """The 3-d action of a proportional controller that moves the grip point to `target`."""
    return jnp.clip(gain * (target - grip) / ACTION_SCALE, -1.0, 1.0)
