"""The projected-budget seeds benchmark: its arithmetic, on a toy configuration."""

import pytest
from toy import TINY

from experiments import bench_seeds

# -m slow: checks a benchmark script (run it before a GPU call); a minute of compiling on CI
pytestmark = pytest.mark.slow


def test_projected_row_adds_up():
    toy = {**TINY, "num_envs": 1, "steps_per_chunk": 1, "total_env_steps": 4 * 225}
    row = bench_seeds.bench_chunks("maze", "piper", seeds=2, chunks=1, **toy)
    assert row["bench"] == "seeds_projected"
    assert row["chunks_in_budget"] == 4 and row["env_steps_per_seed"] == 4 * 225
    projected = row["compile_s"] + row["seconds_per_chunk"] * row["chunks_in_budget"]
    assert row["projected_wall_s_with_compile"] == pytest.approx(projected, abs=0.2)
    rate = 2 * 225 / row["seconds_per_chunk"]
    assert row["seed_env_steps_per_s"] == pytest.approx(rate, rel=0.05)
    assert row["peak_device_bytes"] is None  # the CPU reports no memory stats
    assert row["env"]["solver_iterations"] == 1  # the row names the physics it timed
