"""The memory benchmark's plan of the chunk program: donation must remove the second copy."""

import pytest
from toy import TINY

from experiments import bench_memory

# -m slow: checks a benchmark script (run it before a GPU call); a minute of compiling on CI
pytestmark = pytest.mark.slow


def test_donated_chunk_plans_one_copy_of_the_state(full_xla):
    toy = {**TINY, "num_envs": 1, "steps_per_chunk": 1, "total_env_steps": 4 * 225}
    kept, donated = (
        bench_memory.program_memory("maze", "piper", 2, donate, **toy) for donate in (False, True)
    )
    assert kept["state_gb"] == donated["state_gb"] > 0
    assert kept["alias_gb"] == 0
    # (nearly) the whole state is aliased to the output: the plan drops by one copy of it
    assert donated["alias_gb"] == pytest.approx(donated["state_gb"], rel=0.05)
    saved = kept["planned_peak_gb"] - donated["planned_peak_gb"]
    assert saved == pytest.approx(donated["state_gb"], rel=0.05)
