"""`piper-jax figures`: one curve per method per task from a manifest, and the methods table."""

import json
import os

import pytest

from experiments import figures, plots
from experiments.errors import UsageError


def _fake_run(path, task, finals, config=None, hparams=None, old_hparams=None):
    """A run folder: `finals` maps variant -> each seed's last success (a first evaluation at
    0.0 before it, 2,000 env steps at the last); `config` the fields config.json records beside
    the task; `hparams` each variant's, or `old_hparams` the first member's only (as records
    written before `variant_hparams` existed)."""
    os.makedirs(path)
    record = {
        "config": {"task": task, "total_env_steps": 2000, **(config or {})},
        "members": [[v, s] for v, seeds in finals.items() for s in range(len(seeds))],
        "device": "NVIDIA H200",
    }
    if hparams is not None:
        record["variant_hparams"] = hparams
    if old_hparams is not None:
        record["hparams"] = old_hparams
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
    # the fake curves only rise (0.0, then the final), so no seed ever fell
    assert "| push | piper | 0.75 +/- 0.25 | 0.00 | 2 | 2,000 | episode / step |" in text
    assert (out / "push" / "methods.png").exists()  # matplotlib is in the test extra
    # the figure draws piper alone from folder a, which holds hier too
    a = str(two_runs / "a")
    assert {r["variant"] for r in plots.plotted_rows([a], only={a: {"piper"}})} == {"piper"}
    assert {r["variant"] for r in plots.plotted_rows([a])} == {"piper", "hier"}


def test_a_kept_variant_alone_decides_a_pooling_warning(tmp_path):
    """Two folders' hier differ in settings, but a figure that keeps only piper from one of
    them pools nothing."""
    _fake_run(str(tmp_path / "a"), "push", {"piper": [1.0], "hier": [0.0]}, {"num_envs": 32})
    _fake_run(str(tmp_path / "b"), "push", {"hier": [0.5]}, {"num_envs": 8})
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    assert plots.pooling_conflicts([a, b]) != []
    assert plots.pooling_conflicts([a, b], only={a: {"piper"}}) == []


def test_settings_of_old_records_raps_and_rflat(tmp_path):
    """A folder of several variants from before each one's hparams were written says so; RAPS
    has no low-level pace or pull; RFLAT's second pace is its reward model's."""
    old = {"piper": [0.0], "piper_no_v": [0.0]}
    _fake_run(str(tmp_path / "old"), "pick_place", old, old_hparams={"pref_relabel_prob": 0.8})
    _fake_run(str(tmp_path / "raps"), "pick_place", {"raps": [0.0]}, {"polyak_every": "step"})
    _fake_run(str(tmp_path / "rflat"), "pick_place", {"rflat": [0.0]}, {"polyak_every": 320})
    entries = [
        {"variant": "piper", "run": "old", "date": "d"},
        {"variant": "piper_no_v", "run": "old", "date": "d"},
        {"variant": "raps", "run": "raps", "date": "d"},
        {"variant": "rflat", "run": "rflat", "date": "d"},
    ]
    path = _manifest(tmp_path, {"pick_place": entries})
    rows = {r["variant"]: r for r in figures.table_rows(figures.load_manifest(path))}
    assert rows["piper"]["labelling"] == "0.8"  # float32's 0.800000011920929 as written
    assert rows["piper_no_v"]["labelling"] == "not recorded"
    assert (rows["raps"]["targets"], rows["raps"]["mean pull"]) == ("- / step", "-")
    assert rows["rflat"]["targets"] == "every 320 updates / every 320 updates (reward model)"


def test_a_run_cut_short_is_marked(tmp_path):
    _fake_run(str(tmp_path / "a"), "push", {"flat": [0.5]}, {"total_env_steps": 4000})
    path = _manifest(tmp_path, {"push": [{"variant": "flat", "run": "a", "date": "d"}]})
    text = figures.markdown(figures.table_rows(figures.load_manifest(path)), str(tmp_path))
    assert "| 2,000 (cut: 50% of 4,000) |" in text


def test_a_flat_learned_reward_at_the_old_critic_clip_falls_short(tmp_path):
    """RFLAT's clip was 1/(1-gamma) before 2026-12-25 (recorded 1.0, or absent) and is twice
    that today (None); PIPER's high level keeps 1, so its old runs stay in the protocol."""
    runs = {"old": ("rflat", 1.0), "today": ("rflat", None), "piper": ("piper", 1.0)}
    rows = {}
    for name, (variant, clip) in runs.items():
        _fake_run(str(tmp_path / name), "maze", {variant: [0.5]}, {"learned_q_clip_scale": clip})
        path = _manifest(tmp_path, {"maze": [{"variant": variant, "run": name, "date": "d"}]})
        (rows[name],) = figures.table_rows(figures.load_manifest(path))
    assert [rows[n]["critic clip"] for n in runs] == ["1x", "2x", "1x"]
    short = {n: figures.protocol_gaps([r])["maze"]["differs"] for n, r in rows.items()}
    assert "critic clip 1x" in short["old"]["rflat"]
    assert not any("critic clip" in why for why in short["today"]["rflat"])
    assert not any("critic clip" in why for why in short["piper"]["piper"])


def test_a_hierarchy_written_before_the_high_pace_shows_one_pace(tmp_path):
    _fake_run(str(tmp_path / "a"), "maze", {"hier": [0.5]}, {"polyak_every": "step"})
    path = _manifest(tmp_path, {"maze": [{"variant": "hier", "run": "a", "date": "d"}]})
    (row,) = figures.table_rows(figures.load_manifest(path))
    assert row["targets"] == "step / step"


@pytest.mark.parametrize(
    "entries, match",
    [
        ([{"variant": "piper", "run": "missing", "date": "d"}], "is no run folder"),
        ([{"variant": "raps", "run": "a", "date": "d"}], "holds no 'raps' rows"),
        ([{"variant": "piper", "run": "a", "date": "d"}] * 2, "names 'piper' twice"),
        ([{"variant": "piper", "run": "a"}], "is not {variant, run, date}"),
        (["a"], "is not {variant, run, date}"),
    ],
)
def test_figures_refuses_a_bad_manifest(two_runs, entries, match):
    with pytest.raises(UsageError, match=match):
        figures.load_manifest(_manifest(two_runs, {"push": entries}))


def test_figures_refuses_a_run_of_another_task_or_no_tasks(two_runs):
    entries = [{"variant": "piper", "run": "a", "date": "d"}]
    with pytest.raises(UsageError, match="is a run of 'push', not 'maze'"):
        figures.load_manifest(_manifest(two_runs, {"maze": entries}))
    path = two_runs / "list.json"
    path.write_text("[]")
    with pytest.raises(UsageError, match='no "tasks" object'):
        figures.load_manifest(str(path))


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
    # the alpha ablation's runs: PIPER at weights a variant spec names (piper@value_reg_weight=)
    alpha = figures.load_alpha(os.path.join(root, figures.DEFAULT_MANIFEST))
    assert alpha and {e.variant.split("@")[0] for e in alpha} == {"piper"}


def test_figures_command_reports_a_missing_manifest_in_one_line(tmp_path, capsys):
    from experiments import cli

    assert cli.main(["figures", "--manifest", str(tmp_path / "none.json")]) == 2
    err = capsys.readouterr().err
    assert "no such manifest" in err and err.count("\n") == 1


def test_protocol_gaps_name_what_is_missing_and_what_differs(two_runs):
    """Against the protocol (every variant, 5 seeds, the paper's budget, today's defaults): a
    method with no run is listed, a run is checked setting by setting against today's."""
    import piper_jax

    entries = [
        {"variant": "piper", "run": "a", "date": "d"},
        {"variant": "flat", "run": "b", "date": "d"},
    ]
    rows = figures.table_rows(figures.load_manifest(_manifest(two_runs, {"push": entries})))
    gaps = figures.protocol_gaps(rows)
    assert list(gaps) == ["maze", "pick_place", "push", "hollow", "kitchen"]
    assert gaps["maze"]["not run"] == list(piper_jax.VARIANTS)
    push = gaps["push"]
    assert "hier" in push["not run"] and "piper" not in push["not run"]
    # piper ran with today's settings; only its two seeds and 2,000 of 650,000 steps fall short
    assert push["differs"]["piper"] == ["2 seeds", "cut at 0%"]
    assert push["differs"]["flat"][:2] == ["targets step", "pull none"]
    text = "\n".join(figures.gaps_markdown(gaps))
    assert "| push | piper_no_v, piper_no_hr, piper_no_target, hier, rflat," in text
    assert "flat (targets step, pull none, 1 seed, cut at 0%)" in text
    # the calls that close the gaps: the missing PIPER ablations as one vmapped group
    commands = figures.fill_commands(gaps)
    assert commands[0].startswith('bash experiments/gpu_bench.sh reproduce maze "piper,')
    missing_push = next(c for c in commands if " push " in c)
    assert '"piper_no_v,piper_no_hr,piper_no_target hier rflat sac_dense' in missing_push
    assert commands[-1] == 'bash experiments/gpu_bench.sh reproduce push "piper flat"'
    assert f"- `{commands[-1]}`" in text


def test_a_run_past_the_budget_stands_at_the_step_its_entry_names(tmp_path):
    """`until` reads a longer run as it was at that many env steps: the table's final success,
    env steps and curve stop there, and the row says how far the run went."""
    _fake_run(str(tmp_path / "a"), "push", {"piper": [1.0, 0.5]})
    entry = {"variant": "piper", "run": "a", "date": "d", "until": 1000}
    path = _manifest(tmp_path, {"push": [entry]})
    (row,) = figures.table_rows(figures.load_manifest(path))
    assert (row["final_success_mean"], row["env_steps"], row["run_env_steps"]) == (0.0, 1000, 2000)
    text = figures.markdown([row], str(tmp_path))
    assert "| 1,000 (read there; the run went to 2,000) |" in text and "(cut:" not in text
    a = str(tmp_path / "a")
    assert {r["env_steps"] for r in plots.plotted_rows([a], until={a: 1000})} == {1000}
    figures.write_figures(figures.load_manifest(path), str(tmp_path / "out"))
    assert (tmp_path / "out" / "push" / "methods.png").exists()


@pytest.mark.parametrize(
    "until, match",
    [
        (0, "is not a positive whole number"),
        ("1e3", "is not a positive whole number"),
        (500, "has no evaluation at or before 500"),
    ],
)
def test_figures_refuses_a_bad_until(tmp_path, until, match):
    _fake_run(str(tmp_path / "a"), "push", {"piper": [1.0]})
    entry = {"variant": "piper", "run": "a", "date": "d", "until": until}
    with pytest.raises(UsageError, match=match):
        figures.load_manifest(_manifest(tmp_path, {"push": [entry]}))


def test_figures_refuses_one_folder_read_at_two_steps(tmp_path):
    """A figure draws a folder's kept variants to one step, so its entries must agree."""
    _fake_run(str(tmp_path / "a"), "push", {"piper": [1.0], "hier": [0.0]})
    entries = [
        {"variant": "piper", "run": "a", "date": "d", "until": 1000},
        {"variant": "hier", "run": "a", "date": "d"},
    ]
    with pytest.raises(UsageError, match="read to two different steps"):
        figures.load_manifest(_manifest(tmp_path, {"push": entries}))


def test_paper_figures_draw_their_methods_a_panel_per_task_in_the_papers_order(tmp_path):
    """Each of the paper's figures keeps its own methods, one panel per task in the paper's
    order whatever the manifest's; a task with one of its curves, or a figure with no such
    task, compares nothing and is left out."""
    _fake_run(str(tmp_path / "p"), "push", {"piper": [1.0], "piper_no_hr": [0.5], "hier": [0.0]})
    _fake_run(str(tmp_path / "m"), "maze", {"piper": [0.25], "flat": [0.75]})
    tasks = {
        "push": [{"variant": v, "run": "p", "date": "d"} for v in ("piper", "piper_no_hr", "hier")],
        "maze": [{"variant": v, "run": "m", "date": "d"} for v in ("piper", "flat")],
    }
    path = _manifest(tmp_path, tasks)
    entries = figures.load_manifest(path)
    comparison = figures.figure_panels(entries, figures.PAPER_FIGURES[0][2])
    assert [task for task, _ in comparison] == ["maze", "push"]
    assert [sorted({r["variant"] for r in rows}) for _, rows in comparison] == [
        ["flat", "piper"],
        ["hier", "piper"],
    ]
    no_hr = figures.figure_panels(entries, ("piper", "piper_no_hr"))
    assert [task for task, _ in no_hr] == ["push"]  # the maze has PIPER alone
    assert figures.figure_panels(entries, ("piper", "sac_dense", "pebble_dense")) == []
    assert figures.run(path, str(tmp_path / "out")) == 0
    drawn = sorted(os.listdir(tmp_path / "out" / "paper"))
    assert drawn == ["ablation_no_hr.png", "success_rate_comparison.png"]


def _alpha_manifest(root, alpha):
    path = os.path.join(root, "figures.json")
    tasks = {"maze": [{"variant": "piper", "run": "m", "date": "d"}]}
    with open(path, "w") as f:
        json.dump({"tasks": tasks, "alpha": alpha}, f)
    return path


def test_the_alpha_ablation_draws_a_curve_per_label(tmp_path):
    """The manifest's "alpha" entries: one folder's vmapped weights and another folder's
    default, each curve named by its label and read to its `until`."""
    weights = {"piper@value_reg_weight=1e-3": [0.5], "piper@value_reg_weight=1e-1": [0.0]}
    _fake_run(str(tmp_path / "w"), "maze", weights)
    _fake_run(str(tmp_path / "m"), "maze", {"piper": [1.0]})
    alpha = {
        "maze": [
            {"label": "1e-5", "variant": "piper", "run": "m", "date": "d", "until": 1000},
            {"label": "1e-3", "variant": "piper@value_reg_weight=1e-3", "run": "w", "date": "d"},
            {"label": "1e-1", "variant": "piper@value_reg_weight=1e-1", "run": "w", "date": "d"},
        ]
    }
    path = _alpha_manifest(tmp_path, alpha)
    ((task, rows),) = figures.figure_panels(figures.load_alpha(path))
    assert task == "maze"
    curves = plots.curves(rows)
    assert sorted(curves) == ["1e-1", "1e-3", "1e-5"]
    assert list(curves["1e-5"][0]) == [1000]  # read to its until: the 1.0 at 2,000 is left out
    assert list(curves["1e-3"][1]) == [0.0, 0.5]
    figures.run(path, str(tmp_path / "out"))
    assert (tmp_path / "out" / "paper" / "ablation_alpha.png").exists()


@pytest.mark.parametrize(
    "alpha, match",
    [
        ({"maze": [{"label": "a", "variant": "piper", "run": "m", "date": "d"}] * 2}, "'a' twice"),
        ({"maze": [{"variant": "piper", "run": "m", "date": "d"}]}, "is not {label, variant"),
        ({"maze": [{"label": "", "variant": "piper", "run": "m", "date": "d"}]}, "is not a name"),
        ({"maze": [{"label": "a", "variant": "hier", "run": "m", "date": "d"}]}, "no 'hier' rows"),
        ([], '"alpha" is not an object'),
    ],
)
def test_figures_refuses_bad_alpha_entries(tmp_path, alpha, match):
    _fake_run(str(tmp_path / "m"), "maze", {"piper": [1.0]})
    with pytest.raises(UsageError, match=match):
        figures.load_alpha(_alpha_manifest(tmp_path, alpha))


def test_matrix_has_a_cell_per_method_and_task_marking_short_and_missing_runs(two_runs):
    entries = [
        {"variant": "piper", "run": "a", "date": "2026-12-24"},
        {"variant": "flat", "run": "b", "date": "2026-12-13"},
    ]
    rows = figures.table_rows(figures.load_manifest(_manifest(two_runs, {"push": entries})))
    lines = figures.matrix_markdown(rows)
    assert lines[0] == "| method | maze | pick_place | push | hollow | kitchen |"
    from piper_jax import VARIANTS

    cells = [line.strip("| ").split(" | ") for line in lines[2 : 2 + len(VARIANTS)]]
    assert len(cells) == len(VARIANTS) and lines[2 + len(VARIANTS)] == ""
    by_method = {row[0]: row[1:] for row in cells}
    # piper: 2 seeds, so short of the protocol's 5; flat ran at the old pace; hier not named
    assert by_method["piper"][2] == "0.75 +/- 0.25*"
    assert by_method["flat"][2] == "0.25 +/- 0.00*"
    assert by_method["hier"] == ["-"] * 5
    assert by_method["piper"][0] == "-"


def test_readme_matrix_is_rewritten_between_its_markers_and_refused_without_them(two_runs, capsys):
    from experiments import cli

    entries = [{"variant": "piper", "run": "a", "date": "2026-12-24"}]
    path = _manifest(two_runs, {"push": entries})
    readme = two_runs / "README.md"
    readme.write_text(f"# A\n\n{figures.README_START}\nold table\n{figures.README_END}\n\ntail\n")
    args = ["figures", "--manifest", path, "--out", str(two_runs / "out"), "--readme"]
    assert cli.main([*args, str(readme)]) == 0
    text = readme.read_text()
    assert "old table" not in text and "| piper | - | - | 0.75 +/- 0.25* | - | - |" in text
    assert text.startswith("# A\n\n") and text.endswith(f"{figures.README_END}\n\ntail\n")
    assert cli.main([*args, str(readme)]) == 0 and readme.read_text() == text  # idempotent
    bare = two_runs / "BARE.md"
    bare.write_text("no markers\n")
    capsys.readouterr()
    assert cli.main([*args, str(bare)]) == 2
    assert "no final-success block" in capsys.readouterr().err
    assert bare.read_text() == "no markers\n"  # left as it was


def test_the_committed_readme_matrix_follows_the_committed_manifest():
    """README.md's final-success matrix is what `piper-jax figures --readme README.md` writes
    from experiments/results/figures.json: a changed manifest without the rerun fails here."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rows = figures.table_rows(figures.load_manifest(os.path.join(root, figures.DEFAULT_MANIFEST)))
    with open(os.path.join(root, "README.md")) as f:
        text = f.read()
    fresh = figures.readme_with_matrix(text, figures.matrix_markdown(rows))
    assert fresh == text, "README.md's matrix is stale: run `piper-jax figures --readme README.md`"
