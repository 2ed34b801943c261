"""`piper-jax figures`: one curve per method per task from a manifest, and the methods table."""

import json
import os

import pytest

from experiments import figures, plots
from experiments.errors import UsageError


def _fake_run(path, task, finals, config=None, hparams=None, device="NVIDIA H200"):
    """A run folder: `finals` maps variant -> each seed's last success (a first evaluation at
    0.0 before it); `config` the fields config.json records beside the task."""
    os.makedirs(path)
    record = {
        "config": {"task": task, **(config or {})},
        "members": [[v, s] for v, seeds in finals.items() for s in range(len(seeds))],
        "device": device,
    }
    if hparams is not None:
        record["variant_hparams"] = hparams
    with open(os.path.join(path, "config.json"), "w") as f:
        json.dump(record, f)
    with open(os.path.join(path, "metrics.jsonl"), "w") as f:
        for variant, seeds in finals.items():
            for seed, final in enumerate(seeds):
                for steps, success in ((1000, 0.0), (2000, final)):
                    row = {"env_steps": steps, "seed": seed, "variant": variant}
                    f.write(json.dumps({**row, "success": success, "wall_time_s": 30.0}) + "\n")


def _manifest(root, tasks):
    path = os.path.join(root, "figures.json")
    with open(path, "w") as f:
        json.dump({"tasks": tasks}, f)
    return path


@pytest.fixture
def two_runs(tmp_path):
    """A folder of two vmapped variants (piper, hier) with today's defaults and an old flat
    run written before the high pace and the mean pull existed."""
    today = {
        "polyak_every": "episode",
        "high_polyak_every": "step",
        "low_mean_l2": 1e-3,
        "low_mean_l2_bound": 5.0,
    }
    hp = {"piper": {"pref_relabel_prob": 1.0}, "hier": {"pref_relabel_prob": 0.8}}
    _fake_run(str(tmp_path / "a"), "push", {"piper": [1.0, 0.5], "hier": [0.0, 0.0]}, today, hp)
    _fake_run(str(tmp_path / "b"), "push", {"flat": [0.25]}, {"polyak_every": "step"})
    return tmp_path


def test_figures_table_and_one_curve_per_method(two_runs):
    entries = [
        {"variant": "piper", "run": "a", "date": "2026-12-24"},
        {"variant": "flat", "run": "b", "date": "2026-12-13"},
    ]
    path = _manifest(two_runs, {"push": entries})
    out = two_runs / "out"
    assert figures.run(path, str(out)) == 0
    rows = {r["variant"]: r for r in json.loads((out / "methods.json").read_text())}
    assert set(rows) == {"piper", "flat"}  # hier is in folder a but not in the manifest
    assert rows["piper"]["final_success_mean"] == pytest.approx(0.75)
    assert rows["piper"]["final_success_std"] == pytest.approx(0.25)
    assert rows["piper"]["targets"] == "episode / step"
    assert rows["piper"]["mean pull"] == "hinge (0.001 beyond 5)"
    assert rows["piper"]["labelling"] == "1.0"
    # the old run reads back as it ran: one pace, no pull; flat has no high level or labels
    assert rows["flat"]["targets"] == "step" and rows["flat"]["mean pull"] == "none"
    assert rows["flat"]["labelling"] == "-" and rows["flat"]["run"] == "../b"
    text = (out / "methods.md").read_text()
    assert "| push | piper | 0.75 +/- 0.25 | 2 | 2,000 | episode / step |" in text
    assert (out / "push" / "methods.png").exists()  # matplotlib is in the test extra
    names = plots.legend_names([str(two_runs / "a")], only={str(two_runs / "a"): {"piper"}})
    assert list(names.values()) == ["piper"]


def test_a_hierarchy_written_before_the_high_pace_shows_one_pace(tmp_path):
    _fake_run(str(tmp_path / "a"), "maze", {"hier": [0.5]}, {"polyak_every": "step"})
    path = _manifest(tmp_path, {"maze": [{"variant": "hier", "run": "a", "date": "d"}]})
    (row,) = figures.table_rows(figures.load_manifest(path))
    assert row["targets"] == "step / step"


@pytest.mark.parametrize(
    "entries, match",
    [
        ([{"variant": "piper", "run": "missing", "date": "d"}], "holds no metrics"),
        ([{"variant": "raps", "run": "a", "date": "d"}], "holds no 'raps' rows"),
        ([{"variant": "piper", "run": "a", "date": "d"}] * 2, "names 'piper' twice"),
        ([{"variant": "piper", "run": "a"}], "lacks"),
    ],
)
def test_figures_refuses_a_bad_manifest(two_runs, entries, match):
    with pytest.raises(UsageError, match=match):
        figures.load_manifest(_manifest(two_runs, {"push": entries}))


def test_the_committed_manifest_names_runs_that_exist():
    """Every entry of experiments/results/figures.json is a run folder holding its variant, of
    a known task and variant, so `piper-jax figures` works on a fresh clone."""
    import envs_mjx
    import piper_jax

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    entries = figures.load_manifest(os.path.join(root, figures.DEFAULT_MANIFEST))
    assert {e.task for e in entries} == set(envs_mjx.TASKS)
    assert {e.variant for e in entries} <= set(piper_jax.VARIANTS)
    for entry in entries:
        with open(os.path.join(entry.run, "config.json")) as f:
            assert json.load(f)["config"]["task"] == entry.task


def test_figures_command_reports_a_missing_manifest_in_one_line(tmp_path, capsys):
    from experiments import cli

    assert cli.main(["figures", "--manifest", str(tmp_path / "none.json")]) == 2
    assert "no such manifest" in capsys.readouterr().err
