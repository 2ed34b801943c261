"""Wrappers over the env API: auto-reset that keeps the true final observation."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs_mjx.base import Env, State


class AutoReset:
    """Resets an env when an episode ends, keeping the final observation in `info["final_obs"]`.

    The next reset's key is carried in `info["reset_key"]`, so `step` stays a pure function of
    `(state, action)`. Learners that collect whole episodes (the PIPER trainer) do not need this;
    the Gymnasium vector env does.
    """

    def __init__(self, env: Env):
        self.env = env

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, key: jax.Array) -> State:
        key, reset_key = jax.random.split(key)
        state = self.env.reset(key)
        info = dict(state.info, reset_key=reset_key, final_obs=state.obs)
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        nxt = self.env.step(state, action)
        key, subkey = jax.random.split(state.info["reset_key"])
        fresh = self.env.reset(subkey)
        fresh = fresh.replace(info=dict(fresh.info, reset_key=key, final_obs=nxt.obs))
        kept = nxt.replace(info=dict(nxt.info, reset_key=key, final_obs=nxt.obs))
        done = nxt.done

        def pick(new, old):
            return jnp.where(done, new, old)

        # Reward, done flags and success are those of the step that ended the episode.
        reset_part = jax.tree.map(
            pick,
            (fresh.data, fresh.obs, fresh.step, fresh.info),
            (kept.data, kept.obs, kept.step, kept.info),
        )
        data, obs, step, info = reset_part
        return kept.replace(data=data, obs=obs, step=step, info=info)
