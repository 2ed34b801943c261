"""The RFLAT reward probe: its summaries on known answers, and one toy run end to end."""

import numpy as np
import pytest
from toy import toy_probe_run

from experiments import probe_reward
from experiments.cli import main
from experiments.errors import UsageError


def _line(distances: list[float]) -> np.ndarray:
    """Achieved goals [1, T + 1, 2] at the given distances from a goal at the origin."""
    d = np.asarray(distances, np.float64)
    return np.stack([d, np.zeros_like(d)], axis=-1)[None]


def test_moved_counts_only_episodes_that_leave_their_start():
    ag = np.concatenate([_line([0.3, 0.3, 0.3]), _line([0.3, 0.25, 0.3])])
    np.testing.assert_array_equal(probe_reward.moved(ag, 0.01), [False, True])
    np.testing.assert_array_equal(probe_reward.moved(ag, 0.1), [False, False])


def test_success_gap_known_answers():
    reward = np.array([[0.9, 0.1, 0.1]])
    assert probe_reward.success_gap(reward, np.array([[True, False, False]])) == pytest.approx(0.8)
    assert np.isnan(probe_reward.success_gap(reward, np.zeros((1, 3), bool)))
    assert np.isnan(probe_reward.success_gap(reward, np.ones((1, 3), bool)))


def test_summarise_a_reward_that_is_the_progress():
    """An object pushed from 0.3 to 0.02 of the goal with a reward equal to each step's progress:
    it correlates with progress exactly, and the last step, inside the threshold, earns more."""
    ag = _line([0.3, 0.2, 0.15, 0.02])
    goal = np.zeros((1, 3, 2))
    progress = np.array([[0.1, 0.05, 0.13]])
    got = probe_reward.summarise(progress, ag, goal, threshold=0.05, tol=0.01)
    assert got["moved_share"] == 1.0
    assert got["moved_progress_corr"] == pytest.approx(1.0)
    assert got["learned_reward_mean"] == pytest.approx(progress.mean())
    assert got["success_gap"] == pytest.approx(0.13 - 0.075)
    # an object that stays put says nothing of direction: no moved episode, nan correlations
    still = probe_reward.summarise(progress, _line([0.3] * 4), goal, threshold=0.05, tol=0.01)
    assert still["moved_share"] == 0.0 and np.isnan(still["moved_progress_corr"])


@pytest.mark.slow  # a diagnostic probe of #8, not the product's path: a training compile
def test_probe_reads_a_toy_rflat_run(tmp_path):
    out = str(tmp_path / "run")
    toy = toy_probe_run("rflat", out)
    assert main(toy) == 0
    rows = probe_reward.probe(out, episodes=3)
    assert [(r["variant"], r["seed"]) for r in rows] == [("rflat", 0), ("rflat", 1)]
    for r in rows:
        assert r["episodes"] == 3 and r["network"] == "target"
        assert -1.0 < r["learned_reward_mean"] < 1.0  # the tanh head's range
        assert r["learned_reward_std"] >= 0.0 and 0.0 <= r["moved_share"] <= 1.0
        assert -1.0 <= r["distance_corr"] <= 1.0
    online = probe_reward.probe(out, episodes=3, online=True)
    assert all(r["network"] == "online" for r in online)


def test_probe_refuses_a_missing_run_in_one_error(tmp_path):
    with pytest.raises(UsageError):
        probe_reward.probe(str(tmp_path / "none"), episodes=2)
