"""The projected-budget seeds benchmark: its arithmetic, on a toy configuration."""

import pytest

from experiments import bench_seeds

TOY = dict(
    hidden=(16, 16),
    reward_hidden=(16, 16),
    low_batch_size=16,
    high_batch_size=8,
    reward_batch_size=4,
    updates_per_episode=1,
    reward_updates_per_episode=1,
    num_envs=1,
    steps_per_chunk=1,
    total_env_steps=4 * 225,
    eval_episodes=1,
)


def test_projected_row_adds_up():
    row = bench_seeds.bench_chunks("maze", "piper", seeds=2, chunks=1, **TOY)
    assert row["bench"] == "seeds_projected"
    assert row["chunks_in_budget"] == 4 and row["env_steps_per_seed"] == 4 * 225
    projected = row["compile_s"] + row["seconds_per_chunk"] * row["chunks_in_budget"]
    assert row["projected_wall_s_with_compile"] == pytest.approx(projected, abs=0.2)
    rate = 2 * 225 / row["seconds_per_chunk"]
    assert row["seed_env_steps_per_s"] == pytest.approx(rate, rel=0.05)
