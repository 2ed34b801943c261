"""The rollout-only stages row: its fields and its env settings, on a toy config; the FLOP
counter's known answer."""

import jax
import jax.numpy as jnp
from toy import TINY

import piper_jax as pj
from experiments import bench_io, bench_stages


def test_rollout_only_row_splits_the_rollout():
    row = bench_stages.bench(
        "maze",
        "piper",
        seeds=1,
        preset="paper",
        rollout_only=True,
        env_set={"solver_iterations": 4},  # not the default: it must reach the env
        **{**TINY, "num_envs": 1},
    )
    assert row["bench"] == "rollout" and "seconds" not in row  # no updates were timed
    assert row["env_overrides"] == {"solver_iterations": 4}
    assert row["env"]["solver_iterations"] == 4 and row["env"]["ls_iterations"] == 4
    assert row["rollout_physics_only_s"] > 0
    share = row["rollout_physics_only_s"] / row["rollout_s"]
    assert abs(row["physics_share_of_rollout"] - share) < 1e-2
    horizon_ms = 1e3 * row["rollout_s"] / 225
    assert abs(row["rollout_ms_per_env_step"] - horizon_ms) < 1e-2


def test_env_settings_go_on_top_of_the_presets():
    env_set = {"solver_iterations": 4, "layout": "fixed"}
    cfg = bench_stages.with_env(pj.quick_config("maze"), env_set)
    assert dict(cfg.env_overrides)["solver_iterations"] == 4
    assert dict(cfg.env_overrides)["layout"] == "fixed"  # named: replaces the preset's "open"
    assert "goal_radius_cells" in dict(cfg.env_overrides)  # not named: the preset's stays


def test_xla_flops_counts_a_matrix_product():
    """A known answer: an (m, k) x (k, n) product is 2 m k n FLOPs."""
    a = jax.ShapeDtypeStruct((32, 48), jnp.float32)
    b = jax.ShapeDtypeStruct((48, 16), jnp.float32)
    compiled = jax.jit(jnp.dot).lower(a, b).compile()
    assert bench_io.xla_flops(compiled) == 2 * 32 * 48 * 16
