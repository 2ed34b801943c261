"""The high-level critic probe's summary on hand-made critic reads with known answers (the probe
on a trained toy run is in test_probe_subgoals.py, marked slow)."""

import numpy as np

from experiments.probe_high_critic import summarise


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
