"""Hand-designed primitives with continuous arguments, for the RAPS baseline (Dalal et al.).

A primitive library turns one high-level action in [-1, 1]^(n + m) into an env action at every
low-level step, by a fixed controller: the first n entries choose the primitive (argmax, RAPS's
continuous relaxation; absent when n = 1), the last m are the arguments, mapped affinely onto
`arg_low ... arg_high`. Every primitive reads the same arguments (a target point) or none.

- maze: `reach(x, y)`, a proportional controller on a straight line to the point.
- pick_place, push, hollow: `gripper_reach(x, y, z)` (fingers keep their state),
  `gripper_open`, `gripper_close` (the hand holds still).
- kitchen: `ee_reach(x, y, z)` (resolved-rate control of the grasp site, the hand facing the
  door; fingers keep their state), `ee_open`, `ee_close` (the arm holds still).

"Fingers keep their state": the gripper tasks repeat the fingers' last command, read from the
position targets in `data.ctrl` (a grasp stays shut while the hand moves, even with the fingers
stopped on the block far from closed); the kitchen hand, whose finger targets track the joints,
counts fingers closed past half their range as shut.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs_mjx.base import Env, State

# (state, primitive index, target in argument units) -> env action
Controller = Callable[[State, jax.Array, jax.Array], jax.Array]


@dataclasses.dataclass(frozen=True)
class Primitives:
    """A task's primitive library: names, argument box and the controller executing them."""

    names: tuple[str, ...]
    arg_low: np.ndarray
    arg_high: np.ndarray
    controller: Controller

    @property
    def num(self) -> int:
        return len(self.names)

    @property
    def choice_size(self) -> int:
        """Entries of the high-level action that choose the primitive (none for one)."""
        return self.num if self.num > 1 else 0

    @property
    def action_size(self) -> int:
        """Size of the high-level action: choice entries, then the arguments."""
        return self.choice_size + self.arg_low.size

    def decode(self, high_action: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(primitive index, target) of a high-level action in [-1, 1]."""
        n = self.choice_size
        index = jnp.argmax(high_action[:n]) if n else jnp.int32(0)
        centre = jnp.asarray((self.arg_low + self.arg_high) / 2, jnp.float32)
        half = jnp.asarray((self.arg_high - self.arg_low) / 2, jnp.float32)
        return index, centre + half * jnp.clip(high_action[n:], -1.0, 1.0)

    def action(self, state: State, high_action: jax.Array) -> jax.Array:
        """The env action of the primitive `high_action` names, at `state`."""
        index, target = self.decode(high_action)
        return self.controller(state, index, target)


def _held_command(openings: jax.Array, finger_max: float) -> jax.Array:
    """-1 (stay shut) for fingers closed past half their range, else +1 (stay open)."""
    return jnp.where(jnp.mean(openings) < 0.5 * finger_max, -1.0, 1.0)


def _maze(env: Env) -> Primitives:
    scale = env.cfg.action_scale

    def controller(state: State, index: jax.Array, target: jax.Array) -> jax.Array:
        err = target - state.obs["achieved_goal"][:2]
        move = jnp.clip(err / scale * 1.5, -1.0, 1.0)
        return jnp.concatenate([move, jnp.zeros(2, jnp.float32)]).astype(jnp.float32)

    lo, hi = np.asarray(env.subgoal_low), np.asarray(env.subgoal_high)
    return Primitives(("reach",), lo[:2], hi[:2], controller)


def _gripper(env: Env) -> Primitives:
    from envs_mjx import gripper

    ids = env.gripper_ids

    def controller(state: State, index: jax.Array, target: jax.Array) -> jax.Array:
        obs = state.obs["observation"]
        last_target = jnp.mean(state.data.ctrl[ids.finger_ctrl])  # 0 shut ... FINGER_MAX open
        held = _held_command(last_target, gripper.FINGER_MAX)
        move = jnp.where(index == 0, gripper.move_action(obs[:3], target, 1.2), 0.0)
        finger = jnp.select([index == 1, index == 2], [1.0, -1.0], held)
        return jnp.concatenate([move, finger[None]]).astype(jnp.float32)

    names = ("gripper_reach", "gripper_open", "gripper_close")
    low, high = gripper.WORK_LOW.astype(np.float32), gripper.WORK_HIGH.astype(np.float32)
    return Primitives(names, low, high, controller)


def _kitchen(env: Env) -> Primitives:
    from envs_mjx import kitchen

    def controller(state: State, index: jax.Array, target: jax.Array) -> jax.Array:
        obs = state.obs["observation"]
        held = _held_command(obs[7:9], kitchen.FINGER_MAX)
        finger = jnp.select([index == 1, index == 2], [1.0, -1.0], held)
        reach = env.reach_action(state, target, finger)
        arm = jnp.where(index == 0, reach[:7], 0.0)
        return jnp.concatenate([arm, jnp.stack([finger, finger])]).astype(jnp.float32)

    # reach targets are world positions, whatever frame the goals use
    return Primitives(("ee_reach", "ee_open", "ee_close"), env.hand_low, env.hand_high, controller)


_LIBRARIES: dict[str, Callable[[Env], Primitives]] = {
    "maze": _maze,
    "pick_place": _gripper,
    "push": _gripper,
    "hollow": _gripper,
    "kitchen": _kitchen,
}


def make_primitives(env: Env) -> Primitives:
    """The primitive library of `env`'s task."""
    if env.name not in _LIBRARIES:
        raise ValueError(f"no primitive library for task {env.name!r}")
    return _LIBRARIES[env.name](env)
