"""Maze: API contract, layouts, physics (walls block), BFS oracle, reproducibility."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from envs_mjx import maze_layout

B = 4


@pytest.fixture(scope="module")
def env():
    return envs_mjx.make("maze")


@pytest.fixture(scope="module")
def batch(env):
    keys = jax.random.split(jax.random.PRNGKey(0), B)
    return jax.jit(jax.vmap(env.reset))(keys)


@pytest.fixture(scope="module")
def demo_run(env, batch):
    """A vmapped scan of the BFS planner over the whole horizon (one compile for many tests)."""

    def rollout(s):
        def body(s, _):
            nxt = env.step(s, env.demo_action(s))
            return nxt, (nxt.obs["achieved_goal"], nxt.reward, nxt.obs["desired_goal"])

        return jax.lax.scan(body, s, None, length=env.horizon)

    return jax.jit(jax.vmap(rollout))(batch)


def test_registry_and_errors():
    assert envs_mjx.TASKS == ("maze", "pick_place", "push", "hollow", "kitchen")
    with pytest.raises(ValueError, match="valid tasks"):
        envs_mjx.make("mazes")
    with pytest.raises(ValueError, match=r"valid: .*horizon"):
        envs_mjx.make("maze", not_a_field=1)
    with pytest.raises(ValueError, match="multiple of subgoal_period"):
        envs_mjx.make("maze", horizon=100)


def test_attributes(env):
    assert (env.horizon, env.subgoal_period, env.distance_threshold) == (225, 15, 0.05)
    assert env.num_subgoals == 15
    assert (env.goal_size, env.action_size, env.observation_size) == (3, 4, 113)
    assert env.subgoal_low.shape == env.subgoal_high.shape == (3,)
    assert np.all(env.subgoal_low <= env.subgoal_high)
    assert env.dt == pytest.approx(0.04)


def test_reset_shapes_dtypes(env, batch):
    assert batch.obs["observation"].shape == (B, env.observation_size)
    assert batch.obs["achieved_goal"].shape == (B, 3)
    assert batch.obs["desired_goal"].shape == (B, 3)
    for v in batch.obs.values():
        assert v.dtype == jnp.float32
        assert bool(jnp.all(jnp.isfinite(v)))
    assert batch.step.dtype == jnp.int32
    assert not bool(batch.done.any())
    # the grid in the observation is the episode's layout
    np.testing.assert_array_equal(batch.obs["observation"][:, 3:], batch.info["grid"])


def test_layouts_differ_and_are_four_rooms(batch):
    grids = np.asarray(batch.info["grid"]).reshape(B, 11, 10)
    assert len({g.tobytes() for g in grids}) > 1, "every key drew the same maze"
    for g in grids:
        assert g.sum() == 10 + 11 - 1 - 4  # one row + one column of walls, four gates
        rows = np.flatnonzero(g.sum(axis=1) >= 6)
        cols = np.flatnonzero(g.sum(axis=0) >= 5)
        assert len(rows) == 1 and len(cols) == 1


def test_start_and_goal_free_and_solvable(env, batch):
    grid = batch.info["grid"]
    for pos in ("achieved_goal", "desired_goal"):
        cells = jax.vmap(env.cell_of)(batch.obs[pos])
        assert not bool(jnp.take_along_axis(grid, cells[:, None], axis=1).any())
    assert bool(jax.vmap(env.solvable)(batch).all())


def test_reset_distance_field_matches_a_fresh_bfs(env, batch):
    """The planner reads the BFS field stored at reset; it must equal one computed afresh."""
    stored = batch.info["goal_dist"]
    grids = batch.info["grid"].reshape(B, 11, 10)
    goal_cells = jax.vmap(env.cell_of)(batch.obs["desired_goal"])
    fresh = jax.vmap(maze_layout.bfs_distances)(grids, goal_cells).reshape(B, -1)
    np.testing.assert_array_equal(stored, fresh)
    assert float(stored.min()) == 0.0  # the goal cell


def test_bfs_known_answer():
    grid = jnp.zeros((3, 4)).at[1, :3].set(1.0)  # a wall row with a gap at the right end
    d = maze_layout.bfs_distances(grid, jnp.int32(0))  # goal at (0, 0)
    assert float(d[0, 3]) == 3.0
    assert float(d[2, 0]) == 3 + 2 + 3  # around through (1, 3)
    assert float(d[1, 0]) >= 12  # walls are unreachable


def test_every_random_layout_connected():
    grids = jax.vmap(lambda k: maze_layout.four_room_grid(k, 10, 11))(
        jax.random.split(jax.random.PRNGKey(3), 64)
    )

    def all_reachable(g):
        free_cell = jnp.argmin(g.reshape(-1))
        d = maze_layout.bfs_distances(g, free_cell)
        return jnp.all(jnp.where(g < 0.5, d < 110, True))

    assert bool(jax.jit(jax.vmap(all_reachable))(grids).all())


def test_planner_solves_and_never_enters_walls(env, batch, demo_run):
    final, (traj, rewards, goals) = demo_run
    assert float(final.success.mean()) >= 0.75
    cells = jax.vmap(jax.vmap(env.cell_of))(traj)
    assert not bool(jnp.take_along_axis(batch.info["grid"], cells, axis=1).any())
    # the env's sparse reward is compute_reward of what it reports
    np.testing.assert_array_equal(rewards, env.compute_reward(traj, goals))
    assert set(np.unique(rewards)) <= {-1.0, 0.0}
    assert bool(final.truncated.all()) and not bool(final.terminated.any())
    assert int(final.step[0]) == env.horizon


@pytest.mark.parametrize("solver", [None, (4, 8)], ids=["default", "four_solver_iterations"])
def test_wall_blocks_the_gripper(env, solver):
    """Drive the gripper straight into a wall for many steps: it must stay on its side, with the
    default (one Newton iteration, 4 line-search steps) and with the earlier 4 / 8."""
    if solver is not None:
        env = envs_mjx.make("maze", solver_iterations=solver[0], ls_iterations=solver[1])
    grid = jnp.zeros((11, 10)).at[:, 5].set(1.0).reshape(-1)  # a full wall at column 5
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    data = state.data.replace(
        qpos=jnp.array([0.125, 0.275]),
        ctrl=jnp.array([0.125, 0.275]),
        mocap_pos=env._wall_positions(grid.reshape(11, 10)),
    )
    state = state.replace(data=data, info={"grid": grid})

    def push(s, _):
        s = env.step(s, jnp.array([1.0, 0.0, 0.0, 0.0]))
        return s, s.obs["achieved_goal"][0]

    _, xs = jax.jit(lambda s: jax.lax.scan(push, s, None, length=40))(state)
    wall_face = 1.05 + 5 * 0.05
    assert float(xs.max()) < wall_face  # centre never crosses the face, let alone the wall
    assert float(xs[-1]) > wall_face - 0.02  # it did reach the wall (the push was real)


def test_reproducible_and_keys_differ(env, batch):
    again = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), B))
    for k in batch.obs:
        np.testing.assert_array_equal(batch.obs[k], again.obs[k])
    assert not np.array_equal(batch.obs["desired_goal"][0], batch.obs["desired_goal"][1])


def test_open_layout_and_near_goal():
    env = envs_mjx.make("maze", layout="open", goal_radius_cells=2)
    s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), 8))
    assert float(s.info["grid"].sum()) == 0.0
    d = jnp.abs(s.obs["achieved_goal"] - s.obs["desired_goal"]).max(axis=-1)
    assert float(d.max()) <= 2 * 0.05 + 1e-6 and float(d.min()) > 0
