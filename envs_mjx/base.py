"""The environment API shared by every task: `State`, `Env`, goal maths and physics stepping.

Every task is a goal-conditioned MJX environment with pure `reset(key)` and `step(state, action)`
for ONE env; batches come from `jax.vmap`. Actions live in [-1, 1]. (The paper's appendix writes
[0, 1]; the mapping is `a_ours = 2 * a_paper - 1`, so a gripper command of -1 is "closed" and +1
"open".)
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

Obs = dict[str, jax.Array]


@struct.dataclass
class State:
    """The state of one environment; every field is a JAX array or a pytree of them."""

    data: mjx.Data
    obs: Obs  # "observation", "achieved_goal", "desired_goal"
    reward: jax.Array  # sparse: -1.0 or 0.0 (dense if the env was made with reward_type="dense")
    terminated: jax.Array  # physics went non-finite; a true end of the episode
    truncated: jax.Array  # time limit T reached; not a termination
    done: jax.Array  # terminated or truncated
    success: jax.Array  # is_success(achieved_goal, desired_goal) after this step
    step: jax.Array  # int32, number of steps taken since reset
    info: dict[str, Any]  # per-episode constants and controller state (e.g. the maze grid)
    metrics: dict[str, jax.Array]


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Settings every task shares; tasks subclass this with their own fields."""

    horizon: int = 50
    subgoal_period: int = 7
    distance_threshold: float = 0.05
    reward_type: str = "sparse"  # "sparse" or "dense"
    physics_dt: float = 0.005
    n_substeps: int = 8  # control step = physics_dt * n_substeps (0.04 s by default)
    # MJX's Newton solver budget per physics step. Above one iteration MJX runs a data-dependent
    # while loop whose every step waits on the device: a maze training rollout at small batch
    # ran 2.3x slower on an H100 with 4 iterations (BENCHMARKS.md, the rollout's latency). With
    # one, every task's demonstrations still succeed and the learning checks in RESULTS.md
    # (fixed maze, fixed pick and place) came out alike. Results before 2026-12-13's change
    # used 4 / 8.
    solver_iterations: int = 1
    ls_iterations: int = 4


def goal_distance(achieved_goal: jax.Array, desired_goal: jax.Array) -> jax.Array:
    """Euclidean distance over the last axis; broadcasts over leading axes."""
    return jnp.linalg.norm(achieved_goal - desired_goal, axis=-1)


class Env:
    """Base class of a goal-conditioned MJX task.

    Subclasses build `self.mj_model` (CPU) in `__init__`, call `_finish_init`, and implement
    `_reset_data`, `_apply_action`, `_observe` and (where a demonstration exists) `demo_action`.
    """

    name: ClassVar[str] = "base"
    config_cls: ClassVar[type[EnvConfig]] = EnvConfig

    def __init__(self, config: EnvConfig):
        self.config = config
        if config.reward_type not in ("sparse", "dense"):
            raise ValueError(f"reward_type must be 'sparse' or 'dense', got {config.reward_type!r}")
        if config.horizon % config.subgoal_period:
            raise ValueError(
                f"horizon ({config.horizon}) must be a multiple of subgoal_period "
                f"({config.subgoal_period})"
            )

    # ----- construction helpers -----------------------------------------------------------
    def _finish_init(self, mj_model: mujoco.MjModel) -> None:
        """Stores the CPU model and its MJX copy; call at the end of a subclass `__init__`."""
        mj_model.opt.timestep = self.config.physics_dt
        mj_model.opt.iterations = self.config.solver_iterations
        mj_model.opt.ls_iterations = self.config.ls_iterations
        self.mj_model = mj_model
        # on this process's first device: in a multi-host run the global device 0 is not ours
        self.mjx_model = mjx.put_model(mj_model, device=jax.local_devices()[0])

    # ----- attributes of the contract -------------------------------------------------------
    @property
    def horizon(self) -> int:
        return self.config.horizon

    @property
    def subgoal_period(self) -> int:
        return self.config.subgoal_period

    @property
    def distance_threshold(self) -> float:
        return self.config.distance_threshold

    @property
    def dt(self) -> float:
        return self.config.physics_dt * self.config.n_substeps

    @property
    def num_subgoals(self) -> int:
        """n = T // k high-level steps per episode."""
        return self.config.horizon // self.config.subgoal_period

    goal_size: int
    observation_size: int
    action_size: int
    subgoal_low: np.ndarray
    subgoal_high: np.ndarray

    # ----- goal maths (pure, broadcasting) --------------------------------------------------
    def compute_reward(self, achieved_goal: jax.Array, desired_goal: jax.Array) -> jax.Array:
        """Sparse reward: -1 where the goal is farther than eps, else 0."""
        far = goal_distance(achieved_goal, desired_goal) > self.config.distance_threshold
        return -far.astype(jnp.float32)

    def is_success(self, achieved_goal: jax.Array, desired_goal: jax.Array) -> jax.Array:
        """True where the achieved goal is within eps of the desired goal."""
        return goal_distance(achieved_goal, desired_goal) <= self.config.distance_threshold

    def dense_reward(self, state: State) -> jax.Array:
        """Hand-designed dense reward (SAC-Dense): negative goal distance by default."""
        return -goal_distance(state.obs["achieved_goal"], state.obs["desired_goal"])

    # ----- the task's pieces ----------------------------------------------------------------
    def _reset_data(self, key: jax.Array) -> tuple[mjx.Data, jax.Array, dict[str, Any]]:
        """Returns (data, desired_goal, info) of a fresh episode."""
        raise NotImplementedError

    def _apply_action(self, data: mjx.Data, action: jax.Array, info: dict) -> mjx.Data:
        """Writes the control for one control step into `data` (ctrl, mocap_pos, ...)."""
        raise NotImplementedError

    def _observe(self, data: mjx.Data, desired_goal: jax.Array, info: dict) -> Obs:
        """Returns the observation dict."""
        raise NotImplementedError

    def demo_action(self, state: State) -> jax.Array:
        """A scripted controller that solves the task from a reset state (pure JAX)."""
        raise NotImplementedError(f"task {self.name!r} has no scripted demonstration")

    # ----- the API ----------------------------------------------------------------------------
    def reset(self, key: jax.Array) -> State:
        """Starts a new episode (pure; vmap over keys for a batch)."""
        data, goal, info = self._reset_data(key)
        obs = self._observe(data, goal, info)
        zero = jnp.zeros((), jnp.float32)
        success = self.is_success(obs["achieved_goal"], obs["desired_goal"])
        return State(
            data=data,
            obs=obs,
            reward=zero,
            terminated=jnp.zeros((), bool),
            truncated=jnp.zeros((), bool),
            done=jnp.zeros((), bool),
            success=success,
            step=jnp.zeros((), jnp.int32),
            info=info,
            metrics={"distance": goal_distance(obs["achieved_goal"], obs["desired_goal"])},
        )

    def _physics(self, data: mjx.Data) -> mjx.Data:
        """Advances the physics by one control step (n_substeps MJX steps)."""

        def substep(d, _):
            return mjx.step(self.mjx_model, d), None

        data, _ = jax.lax.scan(substep, data, None, length=self.config.n_substeps)
        return data

    def step(self, state: State, action: jax.Array) -> State:
        """Applies `action` (shape (action_size,), clipped to [-1, 1]) for one control step."""
        action = jnp.clip(action, -1.0, 1.0)
        data = self._apply_action(state.data, action, state.info)
        data = self._physics(data)
        obs = self._observe(data, state.obs["desired_goal"], state.info)
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        # A non-finite physics state would poison the learner: report it as a termination and
        # keep the last finite state and observation instead.
        data = jax.tree.map(lambda new, old: jnp.where(finite, new, old), data, state.data)
        obs = jax.tree.map(lambda new, old: jnp.where(finite, new, old), obs, state.obs)
        if self.config.reward_type == "dense":
            reward = self.dense_reward(state.replace(data=data, obs=obs))
        else:
            reward = self.compute_reward(obs["achieved_goal"], obs["desired_goal"])
        step = state.step + 1
        terminated = ~finite
        truncated = step >= self.config.horizon
        return state.replace(
            data=data,
            obs=obs,
            reward=reward.astype(jnp.float32),
            terminated=terminated,
            truncated=truncated,
            done=terminated | truncated,
            success=self.is_success(obs["achieved_goal"], obs["desired_goal"]),
            step=step,
            metrics={"distance": goal_distance(obs["achieved_goal"], obs["desired_goal"])},
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config})"


def config_from_overrides(config_cls: type[EnvConfig], task: str, overrides: dict) -> EnvConfig:
    """Builds a task config, refusing unknown override names with the valid choices."""
    valid = [f.name for f in dataclasses.fields(config_cls)]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown override(s) {unknown} for task {task!r}; valid: {', '.join(valid)}"
        )
    return config_cls(**overrides)
