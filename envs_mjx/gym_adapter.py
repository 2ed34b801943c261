"""Gymnasium adapters: a single env (Dict observation space) and a jitted batched vector env.

`register()` (called on import of this module) registers `envs_mjx/Maze-v0`,
`envs_mjx/PickPlace-v0`, `envs_mjx/Push-v0`, `envs_mjx/Hollow-v0` and `envs_mjx/Kitchen-v0`:

    import gymnasium, envs_mjx.gym_adapter
    env = gymnasium.make("envs_mjx/Maze-v0")
    venv = gymnasium.make_vec("envs_mjx/Maze-v0", num_envs=64)  # one jitted vmapped step

Observations and actions are numpy arrays; the JAX state stays on the device between calls.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

import envs_mjx
from envs_mjx.wrappers import AutoReset

GYM_IDS: dict[str, str] = {
    "maze": "envs_mjx/Maze-v0",
    "pick_place": "envs_mjx/PickPlace-v0",
    "push": "envs_mjx/Push-v0",
    "hollow": "envs_mjx/Hollow-v0",
    "kitchen": "envs_mjx/Kitchen-v0",
}


def _spaces(env: envs_mjx.Env) -> tuple[spaces.Dict, spaces.Box]:
    def box(n: int) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)

    obs_space = spaces.Dict(
        {
            "observation": box(env.observation_size),
            "achieved_goal": box(env.goal_size),
            "desired_goal": box(env.goal_size),
        }
    )
    act_space = spaces.Box(-1.0, 1.0, shape=(env.action_size,), dtype=np.float32)
    return obs_space, act_space


def _numpy_obs(obs: dict[str, jax.Array]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=np.float32) for k, v in obs.items()}


class GymEnv(gymnasium.Env):
    """One MJX env behind the Gymnasium API (goal-conditioned, like the Fetch tasks)."""

    metadata = {"render_modes": []}  # noqa: RUF012  (Gymnasium's convention)

    def __init__(self, task: str, **overrides: Any):
        self.task = envs_mjx.make(task, **overrides)
        self.observation_space, self.action_space = _spaces(self.task)
        self._reset = jax.jit(self.task.reset)
        self._step = jax.jit(self.task.step)
        self._state = None
        self._key = jax.random.PRNGKey(0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        self._key, key = jax.random.split(self._key)
        self._state = self._reset(key)
        return _numpy_obs(self._state.obs), {"is_success": bool(self._state.success)}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._state = self._step(self._state, jnp.asarray(action, jnp.float32))
        s = self._state
        info = {"is_success": bool(s.success)}
        return _numpy_obs(s.obs), float(s.reward), bool(s.terminated), bool(s.truncated), info

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        """Sparse reward for (batches of) goals, as Gymnasium-Robotics goal envs offer."""
        return np.asarray(
            self.task.compute_reward(jnp.asarray(achieved_goal), jnp.asarray(desired_goal))
        )


class GymVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` MJX envs stepped by one jitted, vmapped function; auto-resets finished envs."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(self, task: str, num_envs: int = 1, **overrides: Any):
        self.task = envs_mjx.make(task, **overrides)
        self._env = AutoReset(self.task)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.task)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._reset = jax.jit(jax.vmap(self._env.reset))
        self._step = jax.jit(jax.vmap(self._env.step))
        self._state = None
        self._key = jax.random.PRNGKey(0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        self._key, key = jax.random.split(self._key)
        self._state = self._reset(jax.random.split(key, self.num_envs))
        return _numpy_obs(self._state.obs), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        s = self._step(self._state, jnp.asarray(actions, jnp.float32))
        self._state = s
        info = {
            "is_success": np.asarray(s.success),
            "final_obs": _numpy_obs(s.info["final_obs"]),
        }
        return (
            _numpy_obs(s.obs),
            np.asarray(s.reward),
            np.asarray(s.terminated),
            np.asarray(s.truncated),
            info,
        )


def register() -> None:
    """Registers every task with Gymnasium (idempotent)."""
    for task, gym_id in GYM_IDS.items():
        if gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=gym_id,
            entry_point=GymEnv,
            vector_entry_point=GymVectorEnv,
            kwargs={"task": task},
        )


register()
