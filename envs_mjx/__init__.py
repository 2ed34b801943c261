"""Batched MuJoCo MJX versions of the PIPER paper's five sparse-reward tasks.

`make(name, **overrides)` builds a task; `TASKS` lists the names. Every env is pure:
`reset(key) -> State`, `step(state, action) -> State`, batched with `jax.vmap`.
"""

from __future__ import annotations

import importlib

from envs_mjx.base import Env, EnvConfig, State, config_from_overrides, goal_distance

# name -> (module, class); modules are imported on first use so `import envs_mjx` stays cheap.
_REGISTRY: dict[str, tuple[str, str]] = {
    "maze": ("envs_mjx.maze", "Maze"),
    "pick_place": ("envs_mjx.pick_place", "PickPlace"),
    "push": ("envs_mjx.push", "Push"),
    "hollow": ("envs_mjx.hollow", "Hollow"),
    "kitchen": ("envs_mjx.kitchen", "Kitchen"),
}
TASKS: tuple[str, ...] = tuple(_REGISTRY)


def env_class(name: str) -> type[Env]:
    """The class of task `name`; raises ValueError naming the valid tasks."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}")
    module, cls = _REGISTRY[name]
    return getattr(importlib.import_module(module), cls)


def make(name: str, **overrides) -> Env:
    """Builds task `name` with config fields replaced by `overrides`."""
    cls = env_class(name)
    return cls(config_from_overrides(cls.config_cls, name, overrides))


def record_demo(env: Env, key, **kwargs):
    """One successful scripted demonstration; see `envs_mjx.demos.record_demo`."""
    from envs_mjx.demos import record_demo as _record_demo

    return _record_demo(env, key, **kwargs)


__all__ = [
    "TASKS",
    "Env",
    "EnvConfig",
    "State",
    "env_class",
    "goal_distance",
    "make",
    "record_demo",
]
