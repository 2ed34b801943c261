"""Known-answer tests for the window means of logged metrics and the demo's k-step moves."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from experiments.demo_run import window_moves
from experiments.window_means import main, window_means

ROWS = [
    {"env_steps": 10, "seed": 0, "variant": "a", "success": 0.0, "reach": 0.1},
    {"env_steps": 20, "seed": 0, "variant": "a", "success": 0.5, "reach": 0.2},
    {"env_steps": 20, "seed": 1, "variant": "a", "success": 1.0},
    {"env_steps": 30, "seed": 1, "variant": "a", "success": 0.0, "reach": float("nan")},
    {"env_steps": 20, "seed": 0, "variant": "b", "success": 0.25},
    {"env_steps": 40, "seed": 0, "variant": "b", "success": 1.0},
]


def test_window_means_weighs_every_evaluation_and_splits_variants_and_seeds():
    means = window_means(ROWS, ["success", "reach"], 20, 30)
    a = means["a"]["success"]
    assert a["mean"] == pytest.approx((0.5 + 1.0 + 0.0) / 3)
    assert a["count"] == 3
    assert a["seeds"] == {0: 0.5, 1: 0.5}
    # a missing key or a non-finite value does not count
    assert means["a"]["reach"] == {"mean": 0.2, "count": 1, "seeds": {0: 0.2}}
    # step 40 is outside the window, so b has one evaluation and never logs reach
    assert means["b"] == {"success": {"mean": 0.25, "count": 1, "seeds": {0: 0.25}}}


def test_window_means_counts_a_repeated_key_once_and_skips_bools():
    rows = [{"env_steps": 1, "seed": 0, "success": 1.0, "flag": True}]
    means = window_means(rows, ["success", "success", "flag"], 0, 1)
    assert means == {"-": {"success": {"mean": 1.0, "count": 1, "seeds": {0: 1.0}}}}


def test_window_means_without_variant_or_rows_in_the_window():
    rows = [{"env_steps": 5, "seed": 2, "success": 1.0}]
    assert window_means(rows, ["success"], 0, 10)["-"]["success"]["seeds"] == {2: 1.0}
    assert window_means(rows, ["success"], 6, 10) == {}


def test_main_reads_gzipped_metrics_and_writes_json(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    with gzip.open(run / "metrics.jsonl.gz", "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in ROWS)
    out = tmp_path / "means.json"
    args = ["--run", str(run), "--from", "20", "--to", "30", "--keys", "success", "missing"]
    assert main([*args, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "success: 0.500 over 3 evaluations (seeds: 0: 0.500 1: 0.500)" in printed
    assert "missing: not logged in the window" in printed
    assert json.loads(out.read_text())[str(run)]["b"]["success"]["mean"] == 0.25
    assert main(["--run", str(run), "--from", "50", "--keys", "success"]) == 0
    assert "none of success logged in env steps 50 on" in capsys.readouterr().out


def test_main_rejects_an_empty_run_and_a_reversed_window(tmp_path, capsys):
    assert main(["--run", str(tmp_path), "--keys", "success"]) == 2
    assert main(["--run", str(tmp_path), "--from", "5", "--to", "1"]) == 2
    assert "error" in capsys.readouterr().err


def test_window_moves_on_a_straight_line_and_a_pause():
    t = np.arange(15, dtype=np.float32)
    # 14 steps, k = 7: 0.01 per step along x for the first window, still for the second
    x = np.where(t <= 7, t * 0.01, 0.07)
    ag = np.stack([x, np.zeros_like(x), np.zeros_like(x)], -1)
    np.testing.assert_allclose(window_moves(ag, 7), [0.07, 0.0], atol=1e-6)
    # batched: one row per episode
    assert window_moves(np.stack([ag, ag * 2]), 7).shape == (2, 2)


def test_demo_run_records_the_window_moves(tmp_path):
    from experiments import demo_run

    assert demo_run.run("maze", 2, str(tmp_path)) == 0
    record = json.loads((tmp_path / "metrics.jsonl").read_text().splitlines()[-1])
    assert record["subgoal_period"] > 0
    assert 0.0 < record["window_move_mean"] <= record["window_move_max"]
