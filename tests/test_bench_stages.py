"""The rollout-only stages row: its fields, env overrides on top of the preset, on a toy config."""

from toy import TINY

from experiments import bench_stages


def test_rollout_only_row_splits_the_rollout():
    row = bench_stages.bench(
        "maze",
        "piper",
        seeds=1,
        preset="paper",
        rollout_only=True,
        **{**TINY, "num_envs": 1},
        env_overrides=(("solver_iterations", 1),),
    )
    assert row["bench"] == "rollout" and "seconds" not in row  # no updates were timed
    assert row["env_overrides"] == {"solver_iterations": 1}
    assert row["rollout_physics_only_s"] > 0
    share = row["rollout_physics_only_s"] / row["rollout_s"]
    assert abs(row["physics_share_of_rollout"] - share) < 1e-2
    horizon_ms = 1e3 * row["rollout_s"] / 225
    assert abs(row["rollout_ms_per_env_step"] - horizon_ms) < 1e-2
