"""Kitchen env: model, API contract under jit and vmap, and the scripted demo opening the door."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import envs_mjx
from envs_mjx import kitchen

BATCH = 2
DEMO_BATCH = 4


@pytest.fixture(scope="module")
def env() -> kitchen.Kitchen:
    return envs_mjx.make("kitchen")


@pytest.fixture(scope="module")
def reset_fn(env):
    return jax.jit(jax.vmap(env.reset))


@pytest.fixture(scope="module")
def step_fn(env):
    return jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="module")
def states(reset_fn):
    return reset_fn(jax.random.split(jax.random.PRNGKey(0), BATCH))


@pytest.fixture(scope="module")
def demo_rollout(env):
    """The final states and per-step door angles of DEMO_BATCH scripted episodes of T steps."""

    def rollout(key):
        def body(state, _):
            state = env.step(state, env.demo_action(state))
            return state, state.metrics["door_angle"]

        return jax.lax.scan(body, env.reset(key), None, length=env.horizon)

    keys = jax.random.split(jax.random.PRNGKey(1), DEMO_BATCH)
    return jax.jit(jax.vmap(rollout))(keys)


def _dh_forward(q: np.ndarray) -> np.ndarray:
    """Flange pose from Craig's modified DH convention, written independently of the MJCF."""
    pose = np.eye(4)
    for (a, d, alpha), theta in zip(
        (*kitchen.DH_TABLE, (0.0, kitchen.FLANGE_D, 0.0)), (*q, 0.0), strict=True
    ):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        link = np.array(
            [
                [ct, -st, 0.0, a],
                [st * ca, ct * ca, -sa, -sa * d],
                [st * sa, ct * sa, ca, ca * d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        pose = pose @ link
    return pose


def test_config_and_sizes(env):
    assert env.name == "kitchen"
    assert isinstance(env.config, kitchen.KitchenConfig)
    assert (env.horizon, env.subgoal_period, env.num_subgoals) == (225, 15, 15)
    assert env.dt == pytest.approx(0.04)
    assert (env.goal_size, env.observation_size, env.action_size) == (4, 26, 9)
    assert env.subgoal_low.shape == env.subgoal_high.shape == (4,)
    assert np.all(env.subgoal_low < env.subgoal_high)
    goal = env._desired_goal
    assert np.all(env.subgoal_low <= goal) and np.all(goal <= env.subgoal_high)
    assert goal[3] == pytest.approx(env.config.door_angle_scale * -0.75)


def test_model_is_mjx_friendly(env):
    m = env.mj_model
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert (m.opt.iterations, m.opt.ls_iterations) == (1, 4)  # the env config default
    assert (env.mjx_model.opt.iterations, env.mjx_model.opt.ls_iterations) == (1, 4)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    assert m.opt.timestep == pytest.approx(0.005)
    # Collisions come only from the explicit pairs (pads and palm with the handle).
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.npair == 3
    assert (m.nq, m.nv, m.nu) == (10, 10, 9)
    door = m.joint("door")
    np.testing.assert_allclose(door.range, [-2.094, 0.0])


def test_arm_matches_modified_dh(env):
    m = env.mj_model
    data = mujoco.MjData(m)
    hand = m.body("hand").id
    rng = np.random.default_rng(0)
    # The hand is the flange turned by -pi/4 about its axis.
    c, s = math.cos(-math.pi / 4), math.sin(-math.pi / 4)
    mount = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    for _ in range(5):
        q = rng.uniform(kitchen.ARM_LOW, kitchen.ARM_HIGH)
        data.qpos[:7] = q
        mujoco.mj_kinematics(m, data)
        pose = _dh_forward(q)
        np.testing.assert_allclose(data.xpos[hand], pose[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.xmat[hand].reshape(3, 3), pose[:3, :3] @ mount, atol=1e-8)


def test_reset_shapes_and_dtypes(env, states):
    obs = states.obs
    assert obs["observation"].shape == (BATCH, env.observation_size)
    assert obs["achieved_goal"].shape == obs["desired_goal"].shape == (BATCH, env.goal_size)
    for value in obs.values():
        assert value.dtype == jnp.float32
        assert np.all(np.isfinite(np.asarray(value)))
    assert states.step.dtype == jnp.int32 and np.all(np.asarray(states.step) == 0)
    assert not np.any(np.asarray(states.done)) and not np.any(np.asarray(states.success))
    np.testing.assert_allclose(np.asarray(states.metrics["door_angle"]), 0.0)
    # The observation carries the hand and door that the achieved goal is made of.
    observation = np.asarray(obs["observation"])
    achieved = np.asarray(obs["achieved_goal"])
    # the default goal frame: the hand relative to the handle
    np.testing.assert_allclose(achieved[:, :3], observation[:, 18:21] - observation[:, 21:24])
    np.testing.assert_allclose(achieved[:, 3], env.config.door_angle_scale * observation[:, 24])


def test_reset_reproducible_and_keys_differ(reset_fn, states):
    again = reset_fn(jax.random.split(jax.random.PRNGKey(0), BATCH))
    np.testing.assert_array_equal(np.asarray(again.data.qpos), np.asarray(states.data.qpos))
    np.testing.assert_array_equal(
        np.asarray(again.obs["observation"]), np.asarray(states.obs["observation"])
    )
    qpos = np.asarray(states.data.qpos)
    assert not np.allclose(qpos[0], qpos[1])
    other = reset_fn(jax.random.split(jax.random.PRNGKey(7), BATCH))
    assert not np.allclose(np.asarray(other.data.qpos), qpos)


def test_unbatched_reset_matches(env, states):
    key = jax.random.split(jax.random.PRNGKey(0), BATCH)[0]
    single = jax.jit(env.reset)(key)
    np.testing.assert_allclose(
        np.asarray(single.obs["observation"]), np.asarray(states.obs["observation"][0]), atol=1e-5
    )


def test_step_contract(env, step_fn, states):
    actions = jax.random.uniform(jax.random.PRNGKey(3), (BATCH, env.action_size), minval=-1.0)
    nxt = step_fn(states, actions)
    for value in nxt.obs.values():
        assert value.dtype == jnp.float32
        assert np.all(np.isfinite(np.asarray(value)))
    np.testing.assert_array_equal(np.asarray(nxt.step), 1)
    assert nxt.reward.shape == (BATCH,) and nxt.reward.dtype == jnp.float32
    expected = env.compute_reward(nxt.obs["achieved_goal"], nxt.obs["desired_goal"])
    np.testing.assert_array_equal(np.asarray(nxt.reward), np.asarray(expected))
    np.testing.assert_array_equal(
        np.asarray(nxt.success),
        np.asarray(env.is_success(nxt.obs["achieved_goal"], nxt.obs["desired_goal"])),
    )
    assert not np.any(np.asarray(nxt.terminated)) and not np.any(np.asarray(nxt.truncated))
    np.testing.assert_array_equal(
        np.asarray(nxt.obs["desired_goal"]), np.asarray(states.obs["desired_goal"])
    )
    assert set(nxt.metrics) == set(states.metrics) == {"distance", "door_angle", "door_open"}


def test_action_is_a_joint_velocity(env, step_fn, states):
    """A full positive command on joint 1 moves it forwards by about its velocity limit * dt."""
    action = jnp.zeros((BATCH, env.action_size)).at[:, 0].set(1.0)
    nxt = step_fn(states, action)
    moved = np.asarray(nxt.data.qpos[:, 0] - states.data.qpos[:, 0])
    assert np.all(moved > 0.3 * kitchen.MAX_VELOCITY[0] * env.dt)
    assert np.all(moved < 1.2 * kitchen.MAX_VELOCITY[0] * env.dt)
    others = np.asarray(nxt.data.qpos[:, 1:7] - states.data.qpos[:, 1:7])
    assert np.all(np.abs(others) < 0.02)


def test_goal_frames_and_the_world_frames_trap(env, states):
    """A hand parked where the open door's handle would be, with the door shut, must not be
    nearer the goal than a hand on the closed handle (the world frame's trap, RESULTS.md)."""
    world = kitchen.Kitchen(kitchen.KitchenConfig(goal_frame="world"))
    observation = np.asarray(states.obs["observation"])[0]
    closed_handle = observation[21:24]
    open_handle = world._desired_goal[:3]
    scaled_target = env.config.door_angle_scale * env.config.door_target

    def distances(goal_of_hand, desired):
        # [hand at the open handle's place, hand on the closed handle], door shut in both
        parked, on_handle = (np.append(goal_of_hand(h), 0.0) for h in (open_handle, closed_handle))
        return np.linalg.norm(parked - desired), np.linalg.norm(on_handle - desired)

    parked, on_handle = distances(lambda h: h, world._desired_goal)
    assert parked == pytest.approx(abs(scaled_target), abs=1e-6) and parked < on_handle
    parked, on_handle = distances(lambda h: h - closed_handle, env._desired_goal)
    assert on_handle == pytest.approx(abs(scaled_target), abs=1e-6) and on_handle < parked
    np.testing.assert_allclose(env._desired_goal, [0.0, 0.0, 0.0, scaled_target])
    assert np.all(world.subgoal_low <= world._desired_goal)
    assert np.all(world._desired_goal <= world.subgoal_high)
    with pytest.raises(ValueError, match="goal_frame"):
        kitchen.Kitchen(kitchen.KitchenConfig(goal_frame="hand"))


def test_dense_reward(env, states):
    reward = np.asarray(jax.vmap(env.dense_reward)(states))
    obs = np.asarray(states.obs["observation"])
    reach = np.linalg.norm(obs[:, 18:21] - obs[:, 21:24], axis=-1)
    np.testing.assert_allclose(reward, -reach - abs(obs[:, 24] + 0.75), rtol=1e-5)
    assert np.all(reward < 0)


def test_demo_opens_the_door(env, demo_rollout):
    final, door_angles = demo_rollout
    assert door_angles.shape == (DEMO_BATCH, env.horizon)
    assert not np.any(np.asarray(final.terminated))
    assert np.all(np.asarray(final.truncated)) and np.all(np.asarray(final.done))
    assert np.all(np.isfinite(np.asarray(final.data.qpos)))
    door = np.asarray(final.metrics["door_angle"])
    success = np.asarray(final.success)
    assert success.sum() >= DEMO_BATCH - 1, (door, success)
    within = np.abs(door - env.config.door_target) <= env.config.door_tolerance
    assert within.sum() >= DEMO_BATCH - 1, door
    np.testing.assert_array_equal(np.asarray(final.metrics["door_open"]), within.astype(np.float32))
    # The door never leaves its range and ends the episode held, not swinging.
    assert np.all(np.asarray(door_angles) >= -2.1) and np.all(np.asarray(door_angles) <= 1e-3)
    assert np.all(np.abs(np.asarray(final.obs["observation"][:, 25])) < 0.1)
