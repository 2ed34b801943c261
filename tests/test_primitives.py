"""RAPS primitives: decoding of high-level actions, and every controller reaching its target."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from envs_mjx import gripper, kitchen
from envs_mjx.primitives import make_primitives

# (env, primitives, steps) by id -> one compiled episode for any high action (the closure keeps
# env and primitives alive, so their ids stay theirs)
_EPISODES: dict = {}


def _run(env, prims, high_action, steps: int, key=0):
    """The state after `steps` env steps of one primitive, from a reset."""
    name = (id(env), id(prims), steps)
    if name not in _EPISODES:

        def episode(k, action):
            def body(state, _):
                return env.step(state, prims.action(state, action)), None

            return jax.lax.scan(body, env.reset(k), None, length=steps)[0]

        _EPISODES[name] = jax.jit(episode)
    return _EPISODES[name](jax.random.PRNGKey(key), jnp.asarray(high_action))


def _args_for(prims, target) -> np.ndarray:
    centre = (prims.arg_low + prims.arg_high) / 2
    half = (prims.arg_high - prims.arg_low) / 2
    return (np.asarray(target) - centre) / half


def test_decode_picks_argmax_and_maps_arguments():
    env = envs_mjx.make("push")
    prims = make_primitives(env)
    assert prims.names == ("gripper_reach", "gripper_open", "gripper_close")
    assert prims.action_size == 6
    index, target = prims.decode(jnp.array([-0.2, 0.9, 0.1, -1.0, 0.0, 1.0]))
    assert int(index) == 1
    lo, hi = gripper.WORK_LOW, gripper.WORK_HIGH
    np.testing.assert_allclose(target, [lo[0], (lo[1] + hi[1]) / 2, hi[2]], atol=1e-6)


def test_maze_reach_goes_to_the_point():
    env = envs_mjx.make("maze", layout="open")
    prims = make_primitives(env)
    assert prims.action_size == 2  # one primitive: no choice entries
    start = np.asarray(jax.jit(env.reset)(jax.random.PRNGKey(0)).obs["achieved_goal"])
    target = start[:2] + np.array([0.06, -0.04])
    target = np.clip(target, prims.arg_low + 0.02, prims.arg_high - 0.02)
    state = _run(env, prims, jnp.asarray(_args_for(prims, target), jnp.float32), env.subgoal_period)
    reached = np.asarray(state.obs["achieved_goal"][:2])
    assert np.linalg.norm(reached - target) < 0.01, (reached, target)


def test_gripper_primitives_reach_open_and_close():
    env = envs_mjx.make("pick_place")
    prims = make_primitives(env)
    target = np.array([1.25, 0.70, 0.55])
    reach = jnp.asarray(np.concatenate([[1.0, -1.0, -1.0], _args_for(prims, target)]), jnp.float32)
    state = _run(env, prims, reach, env.subgoal_period)
    grip = np.asarray(state.obs["observation"][:3])
    assert np.linalg.norm(grip - target) < 0.01, (grip, target)
    shut = jnp.asarray([-1.0, -1.0, 1.0, 0.0, 0.0, 0.0], jnp.float32)
    fingers = np.asarray(_run(env, prims, shut, 10).obs["observation"][18:20])
    assert np.all(fingers < 0.1 * gripper.FINGER_MAX), fingers
    opened = jnp.asarray([-1.0, 1.0, -1.0, 0.0, 0.0, 0.0], jnp.float32)
    fingers = np.asarray(_run(env, prims, opened, 10).obs["observation"][18:20])
    assert np.all(fingers > 0.8 * gripper.FINGER_MAX), fingers


def test_kitchen_ee_reach_goes_to_the_handle():
    env = envs_mjx.make("kitchen")
    prims = make_primitives(env)
    handle = np.asarray(jax.jit(env.reset)(jax.random.PRNGKey(0)).obs["observation"][21:24])
    target = handle - np.array([0.08, 0.0, 0.0])  # in front of the handle
    reach = jnp.asarray(np.concatenate([[1.0, -1.0, -1.0], _args_for(prims, target)]), jnp.float32)
    state = _run(env, prims, reach, 2 * env.subgoal_period)
    hand = np.asarray(state.obs["observation"][18:21])
    assert np.linalg.norm(hand - target) < 0.02, (hand, target)
    fingers = np.asarray(state.obs["observation"][7:9])
    assert np.all(fingers > 0.8 * kitchen.FINGER_MAX)  # reach keeps the fingers open


def test_gripper_reach_keeps_a_grasp_on_the_block():
    """Fingers stopped on the cube (far from shut) must stay commanded closed while reaching."""
    env = envs_mjx.make("pick_place")
    prims = make_primitives(env)

    def body(state, _):
        return env.step(state, env.demo_action(state)), None

    def episode(k):
        return jax.lax.scan(body, env.reset(k), None, length=20)

    state, _ = jax.jit(episode)(jax.random.PRNGKey(0))
    opening = np.asarray(state.obs["observation"][18:20])
    assert np.all(opening > 0.4 * gripper.FINGER_MAX), opening  # on the block, not shut
    reach = jnp.asarray([1.0, -1.0, -1.0, 0.0, 0.0, 1.0], jnp.float32)
    assert float(prims.action(state, reach)[3]) == -1.0
