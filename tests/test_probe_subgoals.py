"""The subgoal-feasibility probe on a toy hierarchical pick-and-place run (fixed positions)."""

import numpy as np

from experiments import probe_subgoals
from experiments.cli import main

HORIZON, K = 21, 7  # three windows: the demo grasps, carries, then holds the cube at the goal


def test_probe_reports_each_member(tmp_path):
    out = str(tmp_path / "run")
    toy = [
        "train", "--task", "pick_place", "--variant", "hier", "--seeds", "0", "1",
        "--total-steps", str(2 * 2 * HORIZON), "--eval-every", str(2 * 2 * HORIZON),
        "--checkpoint-every", str(2 * 2 * HORIZON), "--eval-episodes", "1", "--num-envs", "2",
        "--set", "hidden=[16]", "--set", "low_batch_size=16", "--set", "high_batch_size=8",
        "--set", "demo_batch_size=4", "--set", "updates_per_episode=1",
        "--set", "demo_candidates=2", "--set",
        f"env_overrides=[['horizon',{HORIZON}],['subgoal_period',{K}],['fixed_positions',True]]",
        "--out", out,
    ]  # fmt: skip
    assert main(toy) == 0
    rows = probe_subgoals.probe(out, episodes=2)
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


def test_actor_probe_reads_agent_and_demo_states(tmp_path):
    from experiments import probe_actor

    out = str(tmp_path / "run")
    toy = [
        "train", "--task", "pick_place", "--variant", "hier", "--seeds", "3",
        "--total-steps", str(2 * HORIZON), "--eval-every", str(2 * HORIZON),
        "--checkpoint-every", str(2 * HORIZON), "--eval-episodes", "1", "--num-envs", "2",
        "--set", "hidden=[16]", "--set", "low_batch_size=16", "--set", "high_batch_size=8",
        "--set", "demo_batch_size=4", "--set", "updates_per_episode=1",
        "--set", "demo_candidates=2", "--set",
        f"env_overrides=[['horizon',{HORIZON}],['subgoal_period',{K}]]",
        "--out", out,
    ]  # fmt: skip
    assert main(toy) == 0
    (row,) = probe_actor.probe(out, states=16)
    assert (row["variant"], row["seed"]) == ("hier", 3)
    assert row["agent"]["states"] == 16 and row["demo"]["states"] == HORIZON
    assert len(row["demo_per_step"]) == HORIZON
    assert np.array(row["agent"]["pre_tanh_percentiles"]).shape == (4, 5)  # action dims x pcts
    assert 0.0 <= row["demo"]["share_states_with_clipped_input"] <= 1.0
    for term in ("entropy", "q"):
        grads = row["agent_loss_term_gradients"][term]
        assert len(grads["mean_bias"]) == len(grads["log_std_bias"]) == 4
        assert np.isfinite(grads["log_std_bias"]).all()
