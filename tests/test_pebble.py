"""PEBBLE pieces: the scripted teacher, disagreement selection, the ensemble, entropy reward."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy import MAZE_EASY, tiny

import piper_jax as pj
from piper_jax import buffers, pebble
from piper_jax.train import _repeat_if


def _segments(returns) -> pebble.Segments:
    n = len(returns)
    return pebble.Segments(
        obs=jnp.zeros((n, 2, 3)),
        goal=jnp.zeros((n, 2, 1)),
        action=jnp.zeros((n, 2, 1)),
        reward=jnp.repeat(jnp.asarray(returns, jnp.float32)[:, None] / 2, 2, axis=1),
        episode=jnp.zeros((n,), jnp.int32),
    )


def test_teacher_prefers_the_larger_dense_return_and_ties_half():
    label = pebble.teacher_label(_segments([-1.0, -3.0, -2.0]), _segments([-2.0, -1.0, -2.0]))
    np.testing.assert_array_equal(label, [1.0, 0.0, 0.5])


def test_segments_sum_the_stored_dense_reward():
    record = pj.hierarchy.LowEpisode(
        obs=jnp.zeros((5, 2)),
        ag=jnp.zeros((5, 1)),
        goal=jnp.zeros((4, 1)),
        action=jnp.zeros((4, 1)),
        reward=jnp.array([-1.0, -2.0, -3.0, -4.0]),
    )
    buf = buffers.add(buffers.init(record, 2), jax.tree.map(lambda x: x[None], record))
    seg = pebble.sample_segments(jax.random.PRNGKey(0), buf, 64, 2)
    starts = np.asarray(seg.dense_return)
    assert set(np.round(starts, 4)) <= {-3.0, -5.0, -7.0} and len(set(starts)) > 1


def test_queries_from_the_recent_episodes_only():
    """With `recent`, segments come from the latest episodes, as PEBBLE queries its 100 latest;
    each toy episode's reward is its write order, so a segment's return says which it is."""
    record = lambda i: pj.hierarchy.LowEpisode(
        obs=jnp.zeros((3, 5, 2)),
        ag=jnp.zeros((3, 5, 1)),
        goal=jnp.zeros((3, 4, 1)),
        action=jnp.zeros((3, 4, 1)),
        reward=jnp.broadcast_to(jnp.arange(i, i + 3, dtype=jnp.float32)[:, None], (3, 4)),
    )
    buf = buffers.init(jax.tree.map(lambda x: x[0], record(0)), 4)
    buf = buffers.add(buffers.add(buf, record(0)), record(3))  # episodes 0-5 in a ring of 4
    key = jax.random.PRNGKey(0)
    seg = lambda recent: pebble.sample_segments(key, buf, 256, 2, recent)
    assert set(np.asarray(seg(2).dense_return).tolist()) == {8.0, 10.0}  # episodes 4 and 5
    assert set(np.asarray(seg(0).dense_return).tolist()) == {4.0, 6.0, 8.0, 10.0}  # all held


@pytest.mark.parametrize("same", [False, True])
def test_same_episode_queries_pair_segments_of_one_episode(same):
    """The probe option: both segments of each labelled pair from one episode (told apart here
    by its observations, which hold the episode's index); by default pairs mix episodes."""
    n_ep, horizon = 6, 8
    idx = jnp.arange(n_ep, dtype=jnp.float32)
    record = pj.hierarchy.LowEpisode(
        obs=jnp.broadcast_to(idx[:, None, None], (n_ep, horizon + 1, 2)),
        ag=jnp.zeros((n_ep, horizon + 1, 1)),
        goal=jnp.zeros((n_ep, horizon, 1)),
        action=jnp.zeros((n_ep, horizon, 1)),
        reward=-jnp.broadcast_to(jnp.arange(horizon, dtype=jnp.float32), (n_ep, horizon)),
    )
    buf = buffers.add(buffers.init(jax.tree.map(lambda x: x[0], record), n_ep), record)
    spec = pebble.PebbleSpec(
        hidden=(8,), activation="relu", in_size=4, segment=3, queries=4, candidates=2, budget=8,
        same_episode=same,
    )  # fmt: skip
    inputs = lambda o, g, a: jnp.concatenate([o, g, a], -1)
    example = pebble.LabelledPair(*(jnp.zeros((3, d)) for d in (2, 1, 1, 2, 1, 1)), jnp.float32(0))
    state = pebble.init(spec, jax.random.PRNGKey(0), example)
    state, _ = pebble.query(spec, state, jax.random.PRNGKey(1), buf, inputs)
    pairs = state.labels.data
    one = np.asarray(pairs.obs1[:4, 0, 0] == pairs.obs2[:4, 0, 0])
    assert one.all() if same else not one.all()


def test_disagreement_selection_takes_the_most_disputed_pairs():
    scores = jnp.array([0.1, 0.5, 0.05, 0.4, 0.2])
    assert set(np.asarray(pebble.select_queries(scores, 2))) == {1, 3}
    # Members that agree have zero disagreement; members that disagree have some.
    spec = pebble.PebbleSpec(hidden=(8,), activation="tanh", in_size=3, members=4, segment=2)
    params = jax.vmap(lambda k: spec.net.init(k, jnp.zeros((1, 3))))(
        jax.random.split(jax.random.PRNGKey(0), 4)
    )
    same = jax.tree.map(lambda x: jnp.broadcast_to(x[:1], x.shape), params)
    first = _segments([0.0, 0.0]).replace(obs=jnp.ones((2, 2, 2)))
    second = _segments([0.0, 0.0]).replace(obs=-jnp.ones((2, 2, 2)))
    fn = lambda obs, goal, action: jnp.concatenate([obs, goal], -1)
    assert float(pebble.disagreement(spec, same, fn, first, second).max()) < 1e-6
    assert float(pebble.disagreement(spec, params, fn, first, second).min()) > 1e-4


def test_ensemble_learns_a_known_preference():
    """Segments whose mean feature is larger are preferred: every member learns it."""
    spec = pebble.PebbleSpec(hidden=(32,), activation="tanh", in_size=2, members=3, budget=256)
    key = jax.random.PRNGKey(0)
    x1, x2 = jax.random.normal(key, (2, 256, 4, 1))
    example = pebble.LabelledPair(*(jnp.zeros((4, 1)),) * 6, label=jnp.zeros(()))
    state = pebble.init(spec, jax.random.PRNGKey(1), example)
    pairs = pebble.LabelledPair(
        obs1=x1, goal1=jnp.zeros_like(x1), action1=jnp.zeros_like(x1),
        obs2=x2, goal2=jnp.zeros_like(x2), action2=jnp.zeros_like(x2),
        label=(x1.sum((1, 2)) > x2.sum((1, 2))).astype(jnp.float32),
    )  # fmt: skip
    state = state.replace(labels=buffers.add(state.labels, pairs))
    fn = lambda obs, goal, action: jnp.concatenate([obs, goal], -1)
    step = lambda s, k: pebble.update(spec, s, k, 64, fn, jnp.float32(3e-3))
    state, metrics = jax.jit(lambda s: jax.lax.scan(step, s, jax.random.split(key, 200)))(state)
    assert float(metrics["accuracy"][-10:].mean()) > 0.9


def test_entropy_reward_grows_with_isolation():
    pts = jnp.concatenate([jnp.zeros((6, 2)), jnp.array([[10.0, 0.0]])])
    r = np.asarray(pebble.entropy_reward(pts, k=2))
    assert r[-1] > r[0] >= 0.0


def test_gated_work_is_skipped_when_no_member_is_due():
    """Under vmap the ensemble's sessions must cost nothing on steps where no seed is due (a
    `lax.cond` on a batched predicate would run them on every step)."""
    calls = []

    def body(i, x):
        jax.debug.callback(lambda: calls.append(1))
        return x + i + 1.0

    run = jax.jit(jax.vmap(lambda due, x: _repeat_if(due, body, x, 3)))
    np.testing.assert_array_equal(run(jnp.array([True, False]), jnp.zeros(2)), [6.0, 0.0])
    jax.effects_barrier()
    assert len(calls) >= 3
    calls.clear()
    np.testing.assert_array_equal(run(jnp.array([False, False]), jnp.zeros(2)), [0.0, 0.0])
    jax.effects_barrier()
    assert not calls


def test_pebble_dense_end_to_end_spends_its_budget():
    cfg = tiny(
        "maze",
        "pebble_dense",
        chunks=2,
        env_overrides=MAZE_EASY,
        pebble_queries=4,
        pebble_feedback=8,
        pebble_segment=10,
        pebble_unsup_steps=1,
    )
    trainer = pj.make_train(cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze", "pebble_dense"))
    assert trainer.env.config.reward_type == "dense"
    chunk = jax.jit(trainer.run_chunk)
    state, metrics = chunk(state)
    # step 0 is pre-training (no queries, no ensemble updates), step 1 asks 4 queries
    np.testing.assert_array_equal(metrics["pebble/feedback"], [0, 4])
    assert float(metrics["pebble/loss"][0]) == 0.0 < float(metrics["pebble/loss"][1])
    state, metrics = chunk(state)
    np.testing.assert_array_equal(metrics["pebble/feedback"], [8, 8])  # the budget caps it
    assert float(metrics["pebble/loss"][1]) == 0.0  # no session, no ensemble update
    assert int(state.pebble.labels.size) == 8
    assert np.isfinite(np.asarray(metrics["low/critic_loss"])).all()


@pytest.mark.parametrize(
    "bad", [{"pebble_queries": 0}, {"pebble_members": 0}, {"pebble_recent": -1}]
)
def test_pebble_config_is_validated(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        pj.make_train(tiny("maze", "pebble_dense", **bad))
