"""Tests of the Fetch-style MJX tasks (pick and place, push, hollow) on CPU.

Each task compiles ONE jitted, vmapped rollout (reset, then a scan over T steps whose action is
the scripted demo's or a given one); every test reuses it at batch 4, so the file compiles three
functions in all.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from envs_mjx import gripper
from envs_mjx.hollow import CLEAR_Z, RING_REST_Z
from envs_mjx.pick_place import BLOCK_REST_Z

TASKS = ("pick_place", "push", "hollow")
BATCH = 4
EXPECTED = {  # (T, k, eps)
    "pick_place": (49, 7, 0.05),
    "push": (49, 7, 0.05),
    "hollow": (100, 10, 0.06),
}


class Rollout:
    """A task and its compiled rollout: `run(keys, actions, use_demo)` over a batch."""

    def __init__(self, name: str):
        self.env = envs_mjx.make(name)
        env = self.env

        def rollout(key, actions, use_demo):
            state0 = env.reset(key)

            def body(state, action):
                action = jnp.where(use_demo, env.demo_action(state), action)
                state = env.step(state, action)
                out = {
                    "observation": state.obs["observation"],
                    "achieved_goal": state.obs["achieved_goal"],
                    "desired_goal": state.obs["desired_goal"],
                    "reward": state.reward,
                    "success": state.success,
                    "terminated": state.terminated,
                    "truncated": state.truncated,
                    "step": state.step,
                }
                return state, out

            final, traj = jax.lax.scan(body, state0, actions)
            return state0, final, traj

        self.run = jax.jit(jax.vmap(rollout))

    def demo(self, seed: int):
        """Scripted-demo rollouts from BATCH random resets."""
        keys = jax.random.split(jax.random.PRNGKey(seed), BATCH)
        actions = jnp.zeros((BATCH, self.env.horizon, self.env.action_size))
        return self.run(keys, actions, jnp.ones(BATCH, bool))

    def random(self, keys: jax.Array, seed: int):
        """Random actions that always push the hand down (a[2] = -1); envs 0 and 1 share them."""
        shape = (BATCH, self.env.horizon, self.env.action_size)
        actions = jax.random.uniform(jax.random.PRNGKey(seed), shape, minval=-1.0, maxval=1.0)
        actions = actions.at[..., 2].set(-1.0)
        actions = actions.at[1].set(actions[0])
        return self.run(keys, actions, jnp.zeros(BATCH, bool))


@pytest.fixture(scope="module", params=TASKS)
def task(request):
    """Builds each task once, with its demo and random rollouts (compiled once)."""
    rollout = Rollout(request.param)
    key = jax.random.PRNGKey(7)
    k0, k1, k2 = jax.random.split(key, 3)
    # Envs 0 and 1 get the same key and actions (reproducibility); 2 and 3 other keys.
    random_keys = jnp.stack([k0, k0, k1, k2])
    rollout.demo_out = jax.device_get(rollout.demo(seed=0))
    rollout.random_out = jax.device_get(rollout.random(random_keys, seed=1))
    return rollout


def test_registry_and_config(task):
    env = task.env
    horizon, period, eps = EXPECTED[env.name]
    assert isinstance(env, envs_mjx.env_class(env.name))
    assert (env.horizon, env.subgoal_period, env.distance_threshold) == (horizon, period, eps)
    assert env.num_subgoals == horizon // period == (10 if env.name == "hollow" else 7)
    assert env.dt == pytest.approx(0.04)
    assert (env.goal_size, env.observation_size, env.action_size) == (3, 20, 4)
    assert env.subgoal_low.shape == env.subgoal_high.shape == (3,)
    assert np.all(env.subgoal_low < env.subgoal_high)


def test_shapes_dtypes_and_finite(task):
    env = task.env
    state0, final, traj = task.random_out
    assert state0.obs["observation"].shape == (BATCH, env.observation_size)
    assert traj["observation"].shape == (BATCH, env.horizon, env.observation_size)
    for key in ("achieved_goal", "desired_goal"):
        assert state0.obs[key].shape == (BATCH, env.goal_size)
        assert traj[key].shape == (BATCH, env.horizon, env.goal_size)
    for value in (*state0.obs.values(), *traj.values()):
        if value.dtype.kind == "f":
            assert value.dtype == np.float32
            assert np.all(np.isfinite(value))
    assert not traj["terminated"].any()
    np.testing.assert_array_equal(traj["step"][0], np.arange(1, env.horizon + 1))
    assert traj["truncated"][:, -1].all() and not traj["truncated"][:, :-1].any()
    assert np.all(final.done)


def test_reward_matches_compute_reward(task):
    for _, _, traj in (task.random_out, task.demo_out):
        expected = task.env.compute_reward(traj["achieved_goal"], traj["desired_goal"])
        np.testing.assert_array_equal(traj["reward"], np.asarray(expected))
        success = task.env.is_success(traj["achieved_goal"], traj["desired_goal"])
        np.testing.assert_array_equal(traj["success"], np.asarray(success))


def test_reproducible_and_keys_differ(task):
    state0, _, traj = task.random_out
    obs = state0.obs["observation"]
    # Same key and same actions: the same episode.
    np.testing.assert_array_equal(obs[0], obs[1])
    np.testing.assert_array_equal(traj["observation"][0], traj["observation"][1])
    # Different keys: different object starts.
    objects = obs[:, 3:6]
    assert np.linalg.norm(objects[0] - objects[2]) > 1e-3
    assert np.linalg.norm(objects[2] - objects[3]) > 1e-3


def test_reset_layout(task):
    """The object rests on the table inside the work area, the goal is not already met."""
    env = task.env
    state0, _, _ = task.demo_out
    obj = state0.obs["achieved_goal"]
    goal = state0.obs["desired_goal"]
    assert np.all(obj[:, :2] >= gripper.WORK_LOW[:2]) and np.all(
        obj[:, :2] <= gripper.WORK_HIGH[:2]
    )
    assert np.all(goal[:, :2] >= gripper.WORK_LOW[:2]) and np.all(
        goal[:, :2] <= gripper.WORK_HIGH[:2]
    )
    assert not np.any(state0.success)
    np.testing.assert_allclose(
        obj[:, 2], RING_REST_Z if env.name == "hollow" else BLOCK_REST_Z, atol=2e-3
    )


def test_demo_succeeds(task):
    """The scripted controller solves most of 4 random resets within T steps."""
    _, final, traj = task.demo_out
    assert np.all(np.isfinite(traj["observation"]))
    assert final.success.sum() >= 3, final.metrics["distance"]


def test_dense_reward_improves_during_demo(task):
    """The staged dense reward is finite, non-positive and higher after a successful demo."""
    state0, final, _ = task.demo_out
    first = jax.tree.map(lambda x: x[0], state0)
    last = jax.tree.map(lambda x: x[0], final)
    r0, r1 = float(task.env.dense_reward(first)), float(task.env.dense_reward(last))
    assert np.isfinite(r0) and np.isfinite(r1) and r0 <= 0 and r1 <= 0
    assert r1 > r0
    # without its reach stage the reward is the goal distance alone (dense_reach_weight=0)
    goal_only = envs_mjx.make(task.env.name, dense_reach_weight=0.0)
    distance = np.linalg.norm(first.obs["achieved_goal"] - first.obs["desired_goal"])
    np.testing.assert_allclose(float(goal_only.dense_reward(first)), -distance, rtol=1e-6)
    assert float(goal_only.dense_reward(first)) > r0  # the reach term costs something at reset


def test_hand_stays_above_table(task):
    """Pressing down with random xy motion: the pads never go through the table top."""
    _, _, traj = task.random_out
    obs = traj["observation"]
    pad_bottom = (
        obs[..., 2] + gripper.FINGER_OFFSET_Z - gripper.FINGER_HALF_LENGTH - gripper.FINGER_RADIUS
    )
    assert pad_bottom.min() > gripper.TABLE_Z - 2e-3
    # The object is not pushed into the table either.
    assert obs[..., 5].min() > BLOCK_REST_Z - 0.01


def test_physics_sanity(task):
    """Pick lifts the cube, push moves it along the table, hollow lifts the ring over the peg."""
    name = task.env.name
    state0, final, traj = task.demo_out
    start = state0.obs["achieved_goal"]
    path = traj["achieved_goal"]
    if name == "pick_place":
        assert np.all(path[..., 2].max(axis=1) > BLOCK_REST_Z + 0.02)
        # Held: the cube ends near the gripper, with the fingers closed on it.
        rel = traj["observation"][:, -1, 6:9]
        assert np.all(np.linalg.norm(rel, axis=-1) < 0.02)
    elif name == "push":
        moved = np.linalg.norm(final.obs["achieved_goal"][:, :2] - start[:, :2], axis=-1)
        assert np.all(moved > 0.05)
        # Pushed, not carried: the cube stays on the table.
        assert path[..., 2].max() < BLOCK_REST_Z + 0.02
    else:
        assert np.all(path[..., 2].max(axis=1) > CLEAR_Z - 0.01)
        # Around the peg means resting on the table (on the peg's top it would sit 8 cm higher).
        end = final.obs["achieved_goal"]
        ok = (np.abs(end[:, 2] - RING_REST_Z) < 0.005) & (
            np.linalg.norm(end[:, :2] - final.obs["desired_goal"][:, :2], axis=-1) < 0.03
        )
        assert ok.sum() >= 3


@pytest.mark.parametrize("name", TASKS)
def test_fixed_positions(name):
    """`fixed_positions=True` starts every episode at the released layout."""
    env = envs_mjx.make(name, fixed_positions=True)
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    state = jax.device_get(jax.jit(jax.vmap(env.reset))(keys))
    obj, goal = state.obs["achieved_goal"], state.obs["desired_goal"]
    cfg = env.config
    expected_obj = (*cfg.fixed_ring_xy, RING_REST_Z) if name == "hollow" else cfg.fixed_object
    expected_goal = (*cfg.peg_xy, RING_REST_Z) if name == "hollow" else cfg.fixed_goal
    np.testing.assert_allclose(obj, np.broadcast_to(expected_obj, obj.shape), atol=1e-5)
    np.testing.assert_allclose(goal, np.broadcast_to(expected_goal, goal.shape), atol=1e-6)


def test_hollow_random_peg_layouts():
    """With a random peg, the goal follows the peg and the ring starts clear of it, on the table."""
    env = envs_mjx.make("hollow", random_peg=True)
    keys = jax.random.split(jax.random.PRNGKey(5), 64)
    state = jax.device_get(jax.jit(jax.vmap(env.reset))(keys))
    ring, goal = state.obs["achieved_goal"], state.obs["desired_goal"]
    assert np.ptp(goal[:, 0]) > 0.05 and np.ptp(goal[:, 1]) > 0.05
    gap = np.linalg.norm(ring[:, :2] - goal[:, :2], axis=-1)
    assert gap.min() >= env.config.ring_distance_low - 1e-5
    assert np.all(ring[:, :2] >= gripper.WORK_LOW[:2]) and np.all(
        ring[:, :2] <= gripper.WORK_HIGH[:2]
    )
    peg = state.data.mocap_pos[:, env._peg_mocap]
    np.testing.assert_allclose(peg[:, :2], goal[:, :2], atol=1e-6)
