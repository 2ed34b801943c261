"""The high-level critic probe's pieces with known answers: the summary on hand-made reads, the
states it samples from a hand-built buffer, the critic reads of a fresh level (the probe on a
trained toy run is in test_probe_subgoals.py, marked slow)."""

import dataclasses
import types

import jax
import jax.numpy as jnp
import numpy as np
from toy import TINY_SAC_SPEC

from experiments.probe_high_critic import critic_reads, high_states, summarise
from piper_jax import sac

# three subgoal dimensions, as the manipulation tasks' high level has
SPEC = dataclasses.replace(TINY_SAC_SPEC, action_size=3)


def _read(q_actor, q_uniform, q_local, entropy=0.5):
    return {
        "q_actor": np.asarray(q_actor, np.float32),
        "q_uniform": np.asarray(q_uniform, np.float32),
        "q_local": np.asarray(q_local, np.float32),
        "entropy": entropy,
    }


def test_a_flat_critic_has_no_spread():
    flat = _read([-7.0, -7.0], [[-7.0] * 4] * 2, [[-7.0] * 3] * 2)
    row = summarise(flat)
    assert row["states"] == 2
    assert row["q_spread_std"] == row["q_spread_range"] == row["q_local_range"] == 0.0
    assert row["actor_beats_uniform"] == 0.0  # ties do not count as beating the median
    assert row["q_actor"] == row["q_uniform"] == -7.0


def test_spreads_and_the_actor_against_the_median():
    # state 0: uniform Q in {-4, -3, -2, -1}, the actor above their median (-2.5); state 1:
    # uniform Q in {-8, -6, -6, -4}, the actor below theirs (-6)
    read = _read(
        [-2.0, -7.0],
        [[-4.0, -3.0, -2.0, -1.0], [-8.0, -6.0, -6.0, -4.0]],
        [[-2.0, -2.5, -1.5], [-7.0, -7.0, -7.0]],
        entropy=1.25,
    )
    row = summarise(read)
    assert row["q_spread_range"] == 3.5  # (3 + 4) / 2
    np.testing.assert_allclose(row["q_spread_std"], (np.std([-4, -3, -2, -1]) + np.sqrt(2)) / 2)
    assert row["q_local_range"] == 0.5  # (1 + 0) / 2
    assert row["actor_beats_uniform"] == 0.5
    assert row["q_actor"] == -4.5 and row["q_uniform"] == -4.25
    assert row["actor_entropy"] == 1.25


def test_high_states_are_filled_slots_where_a_subgoal_was_set():
    # 4 slots, 3 filled; 2 windows (3 observations) per episode; obs encode (episode, step)
    cap, windows = 4, 2
    ep = np.arange(cap, dtype=np.float32)[:, None, None]
    step = np.arange(windows + 1, dtype=np.float32)[None, :, None]
    obs = np.concatenate(np.broadcast_arrays(ep, step, 0 * ep + 0 * step), axis=-1)
    data = types.SimpleNamespace(
        obs=obs, desired_goal=np.stack([np.arange(cap), -np.arange(cap)], -1).astype(np.float32)
    )
    member = types.SimpleNamespace(high_buffer=types.SimpleNamespace(data=data, size=3))
    got_obs, got_goal = high_states(member, 100, np.random.default_rng(0))
    pairs = sorted(map(tuple, got_obs[:, :2].astype(int).tolist()))
    assert pairs == [(e, t) for e in range(3) for t in range(windows)]  # no last obs, no slot 3
    np.testing.assert_array_equal(got_goal[:, 0], got_obs[:, 0])  # each its episode's goal
    np.testing.assert_array_equal(got_goal[:, 1], -got_obs[:, 0])
    assert len(high_states(member, 4, np.random.default_rng(0))[0]) == 4


def test_critic_reads_the_actors_subgoal_and_its_neighbourhood():
    level = sac.init(SPEC, jax.random.PRNGKey(0), jnp.float32(0.05))
    obs = jax.random.normal(jax.random.PRNGKey(1), (5, 3))
    goal = jax.random.normal(jax.random.PRNGKey(2), (5, 2))
    read = critic_reads(SPEC, level, obs, goal, 7, 0.0, jax.random.PRNGKey(3))
    assert read["q_uniform"].shape == read["q_local"].shape == (5, 7)
    x = sac.preprocess(SPEC, level.normalizer, obs, goal)
    own = sac.act(SPEC, level, obs, goal, jax.random.PRNGKey(4), deterministic=True)
    expected = SPEC.critic_net.apply(level.critic, x, own).min(-1)
    np.testing.assert_allclose(read["q_actor"], expected, rtol=1e-5, atol=1e-6)
    # radius 0: every local subgoal is the actor's own
    np.testing.assert_allclose(
        read["q_local"], np.repeat(read["q_actor"][:, None], 7, 1), rtol=1e-5
    )
    wide = critic_reads(SPEC, level, obs, goal, 7, 0.5, jax.random.PRNGKey(3))
    assert summarise(wide)["q_local_range"] > 0.0
    assert np.isfinite(wide["entropy"])
