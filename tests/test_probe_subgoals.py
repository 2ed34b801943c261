"""The subgoal-feasibility probe on a toy hierarchical pick-and-place run (random positions:
the demo's waypoints are followed from the demo's own start)."""

import json
import pathlib

import numpy as np
import pytest

from experiments import probe_subgoals
from experiments.cli import main

# -m slow: diagnostic probes of #8, not the product's path; minutes of compiling on CI
pytestmark = pytest.mark.slow

HORIZON, K = 21, 7  # three windows: the demo grasps, carries, then holds the cube at the goal


def _toy_run(out: str, seeds: list[str], steps: int) -> None:
    """A toy hierarchical pick-and-place run with one checkpoint at its end."""
    env = f"[['horizon',{HORIZON}],['subgoal_period',{K}]]"
    toy = [
        "train", "--task", "pick_place", "--variant", "hier", "--seeds", *seeds,
        "--total-steps", str(steps), "--eval-every", str(steps),
        "--checkpoint-every", str(steps), "--eval-episodes", "1", "--num-envs", "2",
        "--set", "hidden=[16]", "--set", "low_batch_size=16", "--set", "high_batch_size=8",
        "--set", "demo_batch_size=4", "--set", "updates_per_episode=1",
        "--set", "demo_candidates=2", "--set", f"env_overrides={env}", "--out", out,
    ]  # fmt: skip
    assert main(toy) == 0


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory) -> str:
    """One two-seed toy run that both probes read (a training compile is most of their cost)."""
    out = str(tmp_path_factory.mktemp("probe") / "run")
    _toy_run(out, ["0", "1"], 2 * 2 * HORIZON)
    return out


def test_probe_reports_each_member(toy_run):
    out = toy_run
    rows = probe_subgoals.probe(out, episodes=2)
    # every evaluation of training reports the same demo check
    text = pathlib.Path(out, "metrics.jsonl").read_text()
    logged = [json.loads(line) for line in text.splitlines()]
    assert [r["seed"] for r in logged] == [0, 1]
    for r, row in zip(logged, rows, strict=True):
        assert 0.0 <= r["eval_demo_waypoints_reached"] <= 1.0
        assert r["eval_demo_follow_success"] in (0.0, 1.0)
        # the probe reads the checkpoint written at that evaluation: the same numbers
        assert r["eval_demo_waypoints_reached"] == pytest.approx(row["demo_waypoints_reached"])
    assert [(r["variant"], r["seed"]) for r in rows] == [("hier", 0), ("hier", 1)]
    for r in rows:
        assert len(r["demo_waypoints_reached_per_window"]) == HORIZON // K
        for name in (
            "demo_waypoints_reached",
            "success_following_demo_waypoints",
            "own_subgoals_reached",
            "success_own_high_level",
        ):
            assert 0.0 <= r[name] <= 1.0
        assert np.isfinite(r["own_subgoal_distance_m"]) and r["own_subgoal_distance_m"] >= 0.0


def test_actor_probe_reads_agent_and_demo_states(toy_run):
    from experiments import probe_actor

    rows = probe_actor.probe(toy_run, states=16)
    assert [(r["variant"], r["seed"]) for r in rows] == [("hier", 0), ("hier", 1)]
    row = rows[1]
    assert row["agent"]["states"] == 16 and row["demo"]["states"] == HORIZON
    assert len(row["demo_per_step"]) == HORIZON
    assert np.array(row["agent"]["pre_tanh_percentiles"]).shape == (4, 5)  # action dims x pcts
    assert 0.0 <= row["demo"]["share_states_with_clipped_input"] <= 1.0
    for term in ("entropy", "q"):
        grads = row["agent_loss_term_gradients"][term]
        assert len(grads["mean_bias"]) == len(grads["log_std_bias"]) == 4
        assert np.isfinite(grads["log_std_bias"]).all()


def test_high_critic_probe_reads_the_high_level(toy_run):
    from experiments import probe_high_critic

    rows = probe_high_critic.probe(toy_run, states=8, actions=4, radius=0.1)
    assert [(r["variant"], r["seed"]) for r in rows] == [("hier", 0), ("hier", 1)]
    for r in rows:
        assert r["states"] == 8
        for name in ("q_actor", "q_uniform", "actor_entropy"):
            assert np.isfinite(r[name])
        for name in ("q_spread_std", "q_spread_range", "q_local_range"):
            assert np.isfinite(r[name])
        assert 0.0 <= r["actor_beats_uniform"] <= 1.0
        for term in ("entropy", "q"):
            grads = r["loss_term_gradients"][term]
            assert len(grads["mean_bias"]) == len(grads["log_std_bias"]) == 3  # subgoal dims
            assert np.isfinite(grads["log_std_bias"]).all()
