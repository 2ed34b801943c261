"""Gymnasium adapters, auto-reset and record_demo, on the cheapest task (maze)."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs_mjx
import envs_mjx.gym_adapter
from envs_mjx.wrappers import AutoReset


def test_gym_single_env_passes_checker():
    env = gymnasium.make("envs_mjx/Maze-v0", horizon=30, subgoal_period=15)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _info = env.reset(seed=3)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert obs["observation"].dtype == np.float32
    total = 0
    for _ in range(30):
        obs, r, term, trunc, _info = env.step(env.action_space.sample())
        total += 1
        if term or trunc:
            break
    assert trunc and total == 30
    r2 = env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"])
    assert float(r2) == r


def test_gym_vector_env_autoresets():
    venv = gymnasium.make_vec("envs_mjx/Maze-v0", num_envs=3, horizon=30, subgoal_period=15)
    obs, _ = venv.reset(seed=0)
    assert obs["observation"].shape == (3, 113)
    first_goal = obs["desired_goal"].copy()
    for _t in range(30):
        obs, r, _term, trunc, info = venv.step(np.zeros((3, 4), np.float32))
    assert trunc.all() and r.shape == (3,)
    # after the episode ended, the envs were reset: new goals, final obs kept in info
    assert not np.array_equal(obs["desired_goal"], first_goal)
    np.testing.assert_array_equal(info["final_obs"]["desired_goal"], first_goal)


def test_autoreset_keeps_final_obs():
    env = AutoReset(envs_mjx.make("maze", horizon=30, subgoal_period=15))
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    goal0 = s.obs["desired_goal"]
    for _ in range(30):
        s = step(s, jnp.zeros(4))
    assert bool(s.done) and int(s.step) == 0
    np.testing.assert_array_equal(s.info["final_obs"]["desired_goal"], goal0)
    assert not np.array_equal(s.obs["desired_goal"], goal0)


@pytest.mark.parametrize("key", [0, 1])
def test_record_demo_maze(key):
    env = envs_mjx.make("maze")
    demo = jax.jit(lambda k: envs_mjx.record_demo(env, k, num_candidates=2))(
        jax.random.PRNGKey(key)
    )
    assert bool(demo.success)
    assert demo.observations.shape == (env.horizon + 1, env.observation_size)
    assert demo.actions.shape == (env.horizon, env.action_size)
    assert bool(env.is_success(demo.achieved_goals[-1], demo.desired_goal))
    assert float(jnp.abs(demo.actions).max()) <= 1.0
    # its start key puts an env back where the demo began (the trainer's demo-waypoint check)
    start = jax.jit(env.reset)(demo.start_key)
    np.testing.assert_array_equal(start.obs["observation"], demo.observations[0])
    np.testing.assert_array_equal(start.obs["desired_goal"], demo.desired_goal)


@pytest.mark.slow
@pytest.mark.parametrize("gym_id", sorted(envs_mjx.gym_adapter.GYM_IDS.values()))
def test_every_task_passes_the_gym_checker(gym_id):
    env = gymnasium.make(gym_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
