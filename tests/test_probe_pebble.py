"""The PEBBLE reward probe: its pieces with known answers, and a toy PEBBLE-Dense run end to end."""

import jax.numpy as jnp
import numpy as np
import pytest
from toy import toy_probe_run

from experiments import probe_pebble
from experiments.cli import main
from experiments.errors import UsageError
from piper_jax import buffers, pebble


def _ring(capacity: int, insert_pos: int, size: int) -> buffers.BufferState:
    return buffers.BufferState(
        data=jnp.zeros((capacity, 1)), insert_pos=jnp.int32(insert_pos), size=jnp.int32(size)
    )


def test_episode_slots_follow_the_write_order_across_the_wrap():
    full = _ring(5, 2, 5)  # a full ring whose next write goes to slot 2: slot 2 is the oldest
    np.testing.assert_array_equal(probe_pebble.episode_slots(full, 3), [4, 0, 1])  # the latest
    np.testing.assert_array_equal(probe_pebble.episode_slots(full, 2, first=0), [2, 3])
    np.testing.assert_array_equal(probe_pebble.episode_slots(full, 3, first=3), [0, 1, -1])
    # a ring holding two episodes: the rest are marked -1, and the count is capped at capacity
    two = _ring(5, 2, 2)
    np.testing.assert_array_equal(probe_pebble.episode_slots(two, 9), [0, 1, -1, -1, -1])


def test_start_terms_known_answers():
    """Segments that only hold their first reward are all start; a label the progress decides
    against the start counts as not by the start."""
    seg = lambda rows: pebble.Segments(
        obs=jnp.zeros((len(rows), 2, 1)),
        goal=jnp.zeros((len(rows), 2, 1)),
        action=jnp.zeros((len(rows), 2, 1)),
        reward=jnp.asarray(rows, jnp.float32),
        episode=jnp.zeros((len(rows),), jnp.int32),
    )
    first, second = seg([[-1, -1], [-3, -3]]), seg([[-2, -2], [-1, -1]])
    by_start, share = probe_pebble.start_terms(first, second, pebble.teacher_label(first, second))
    assert float(by_start) == 1.0 and float(share) == pytest.approx(1.0)
    # the first pair starts nearer (-1 against -2) but moves away: the teacher prefers the second
    first, second = seg([[-1, -9], [-3, -3]]), seg([[-2, -2], [-1, -1]])
    by_start, _ = probe_pebble.start_terms(first, second, pebble.teacher_label(first, second))
    assert float(by_start) == 0.5


def test_pearson_known_answers():
    x = np.arange(5.0)
    assert probe_pebble.pearson(x, 2 * x + 1) == pytest.approx(1.0)
    assert probe_pebble.pearson(x, -x) == pytest.approx(-1.0)
    assert np.isnan(probe_pebble.pearson(x, np.ones(5)))


def test_within_corr_leaves_constant_rows_out():
    x = np.array([[1.0, 2.0, 3.0], [1.0, 1.0, 1.0], [3.0, 2.0, 1.0]])
    y = np.array([[2.0, 4.0, 6.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    assert probe_pebble.within_corr(x, y) == pytest.approx(0.0)  # +1 and -1; the flat row out
    assert np.isnan(probe_pebble.within_corr(x[1:2], y[1:2]))


@pytest.mark.slow  # a diagnostic probe of #8, not the product's path: a training compile
def test_probe_reads_a_toy_pebble_run(tmp_path):
    out = str(tmp_path / "run")
    toy = toy_probe_run(
        "pebble_dense", out, "pebble_queries=4", "pebble_feedback=8", "pebble_segment=10"
    )
    assert main(toy) == 0
    rows = probe_pebble.probe(out, pairs=32, episodes=3)
    assert [(r["variant"], r["seed"]) for r in rows] == [("pebble_dense", 0), ("pebble_dense", 1)]
    for r in rows:
        assert r["episodes"] == 3 and r["labels"] == 8  # 4 envs' episodes held; budget spent
        for name in ("training_pairs_agreement", "fresh_pairs_agreement"):
            assert 0.0 <= r[name] <= 1.0
        for name in ("step_reward_corr", "within_episode_corr"):
            assert -1.0 <= r[name] <= 1.0
        assert -1.0 < r["learned_reward_mean"] < 1.0  # the tanh head's range
        assert 0.0 <= r["labels_by_start"] <= 1.0 and r["start_variance_share"] >= 0.0
    # the run's own normaliser, named as another run's, gives the very same numbers
    again = probe_pebble.probe(out, pairs=32, episodes=3, normalizer_run=out)
    assert [r["fresh_pairs_agreement"] for r in again] == [r["fresh_pairs_agreement"] for r in rows]
    with pytest.raises(UsageError, match="the ring holds 4 episodes"):
        probe_pebble.probe(out, pairs=32, episodes=3, first=4)


def test_probe_refuses_a_missing_run_in_one_error(tmp_path):
    with pytest.raises(UsageError):
        probe_pebble.probe(str(tmp_path / "none"), pairs=4, episodes=2)
