"""`piper-jax report`: sweeps collected into per-task folders, plot and final-success table."""

import json
import os

import pytest

from experiments import report


def _fake_run(path, task, variant, finals, device="NVIDIA H100 80GB HBM3", host=(0, 1)):
    os.makedirs(path)
    members = [[variant, s] for s in range(len(finals))]
    record = {"config": {"task": task}, "members": members, "device": device}
    record["host"] = {"index": host[0], "count": host[1]}
    with open(os.path.join(path, "config.json"), "w") as f:
        json.dump(record, f)
    with open(os.path.join(path, "metrics.jsonl"), "w") as f:
        for seed, final in enumerate(finals):
            for steps, success in ((1000, 0.0), (2000, final)):
                row = {"env_steps": steps, "seed": seed, "variant": variant, "success": success}
                f.write(json.dumps({**row, "wall_time_s": steps / 100}) + "\n")


def test_report_tables_final_success_per_task_and_method(tmp_path):
    sweep = tmp_path / "sweep"
    _fake_run(str(sweep / "maze" / "piper"), "maze", "piper", [1.0, 0.5])
    _fake_run(str(sweep / "maze" / "hier"), "maze", "hier", [0.0, 0.0])
    _fake_run(str(sweep / "push" / "flat" / "host0"), "push", "flat", [0.25], host=(0, 2))
    out = tmp_path / "results"
    assert report.run([str(sweep)], str(out)) == 0
    rows = json.loads((out / "summary.json").read_text())
    table = {(r["task"], r["variant"]): r for r in rows}
    assert table[("maze", "piper")]["final_success_mean"] == pytest.approx(0.75)
    assert table[("maze", "piper")]["final_success_std"] == pytest.approx(0.25)
    assert table[("maze", "hier")]["seeds"] == 2 and table[("push", "flat")]["seeds"] == 1
    assert table[("maze", "piper")]["wall_time_s"] == pytest.approx(20.0)
    assert (out / "maze" / "piper" / "metrics.jsonl").exists()  # one host: no suffix
    assert (out / "push" / "flat-host0" / "metrics.jsonl").exists()
    assert "| maze | piper | 2 | 0.75 +/- 0.25 |" in (out / "summary.md").read_text()
    assert (out / "maze" / "success.png").exists()  # matplotlib is in the test extra


def test_largest_fall_is_the_deepest_drop_below_an_earlier_best():
    assert report.largest_fall([0.0, 0.5, 1.0]) == 0.0  # never falls
    assert report.largest_fall([0.0, 0.8, 0.2, 0.9, 0.5]) == pytest.approx(0.6)
    assert report.largest_fall([1.0, 0.0, 1.0]) == pytest.approx(1.0)  # a full recovery too
    assert report.largest_fall([0.3]) == 0.0


def test_summary_falls_read_each_seed_in_env_step_order(tmp_path):
    """Rows out of order and a repeated row (a resume's) still give each seed's own curve: the
    later of two rows at one env step counts."""
    run = tmp_path / "maze" / "piper"
    os.makedirs(run)
    record = {"config": {"task": "maze"}, "members": [["piper", 0], ["piper", 1]]}
    (run / "config.json").write_text(json.dumps(record))
    rows = [  # (env steps, seed, success)
        (3000, 0, 0.5),
        (1000, 0, 0.2),
        (2000, 0, 1.0),  # seed 0: 0.2, 1.0, 0.5 -> fell 0.5 (0.3 in the file's order)
        (1000, 1, 0.4),
        (2000, 1, 0.0),
        (2000, 1, 0.6),  # the repeat counts: seed 1 0.4, 0.6 -> never fell
    ]
    with open(run / "metrics.jsonl", "w") as f:
        for steps, seed, success in rows:
            row = {"env_steps": steps, "seed": seed, "variant": "piper", "success": success}
            f.write(json.dumps({**row, "wall_time_s": 1.0}) + "\n")
    (found,) = report.summarise([str(run)])
    assert found["largest_fall_mean"] == pytest.approx(0.25)
    assert found["final_success_mean"] == pytest.approx(0.55)  # 0.5 and 0.6, the last rows


def test_report_in_place_over_its_own_output(tmp_path):
    """A results folder laid out as report writes it can be reported again where it is."""
    out = tmp_path / "results"
    _fake_run(str(out / "maze" / "piper"), "maze", "piper", [1.0, 0.5])
    before = (out / "maze" / "piper" / "metrics.jsonl").read_text()
    assert report.run([str(out)], str(out)) == 0
    assert (out / "maze" / "piper" / "metrics.jsonl").read_text() == before
    assert "| maze | piper | 2 | 0.75 +/- 0.25 |" in (out / "summary.md").read_text()


def test_report_refuses_a_folder_without_runs(tmp_path):
    with pytest.raises(report.UsageError, match="no run directory"):
        report.run([str(tmp_path)], str(tmp_path / "out"))


def test_report_refuses_two_runs_of_one_task_and_method(tmp_path):
    """Two sweeps' runs of push/piper would share one destination folder and overwrite."""
    _fake_run(str(tmp_path / "a" / "push" / "piper"), "push", "piper", [0.5])
    _fake_run(str(tmp_path / "b" / "push" / "piper"), "push", "piper", [0.25])
    with pytest.raises(report.UsageError, match="are both push/piper"):
        report.run([str(tmp_path / "a"), str(tmp_path / "b")], str(tmp_path / "out"))


def test_plot_step_ticks_are_short():
    from experiments.plots import _steps_label

    labels = [_steps_label(x, 0) for x in (0, 500, 50_000, 150_000, 1_500_000)]
    assert labels == ["0", "500", "50k", "150k", "1.5M"]


def _edit_record(run, **fields):
    path = os.path.join(run, "config.json")
    with open(path) as f:
        record = json.load(f)
    with open(path, "w") as f:
        json.dump({**record, **fields}, f)


def test_plot_warns_when_it_pools_runs_of_different_settings(tmp_path, capsys):
    from experiments import plots

    a, b, c = (str(tmp_path / n) for n in "abc")
    _fake_run(a, "push", "piper", [0.5, 0.25])
    _fake_run(b, "push", "piper", [0.75])
    _fake_run(c, "push", "hier", [0.0])
    assert plots.pooling_conflicts([a, b, c]) == []  # same settings: seeds of one experiment
    _edit_record(b, hparam_changes={"pref_relabel_prob": 0.8})
    lines = plots.pooling_conflicts([a, b, c])
    assert len(lines) == 1 and "'piper'" in lines[0] and "hparams.pref_relabel_prob" in lines[0]
    plots.success_plot([a, b, c], str(tmp_path / "s.png"))
    assert "warning" in capsys.readouterr().err
    # The values in force are compared where recorded: `--set` of a default is no difference,
    # and a folder of several variants is read for the variant plotted.
    _edit_record(a, hparams={"pref_relabel_prob": 1.0})
    _edit_record(b, hparam_changes={"pref_relabel_prob": 1.0}, hparams={"pref_relabel_prob": 1.0})
    assert plots.pooling_conflicts([a, b]) == []
    _edit_record(
        b,
        members=[["piper_no_hr", 0], ["piper", 0]],
        hparams={"pref_relabel_prob": 0.0},
        hparam_changes={},
        variant_hparams={
            "piper_no_hr": {"pref_relabel_prob": 0.0},
            "piper": {"pref_relabel_prob": 0.8},
        },
    )
    lines = plots.pooling_conflicts([a, b])
    assert len(lines) == 1 and "hparams.pref_relabel_prob" in lines[0]


def test_plot_labels_draw_runs_of_one_variant_apart(tmp_path, capsys):
    """`LABEL=DIR` names a folder's curve, so two settings of one variant are two curves and
    no pooling warning; a label over several variants keeps them apart by name."""
    from experiments import plots
    from experiments.cli import main

    a, b, c = (str(tmp_path / n) for n in "abc")
    _fake_run(a, "push", "piper", [0.5, 0.25])
    _fake_run(b, "push", "piper", [1.0])
    _edit_record(b, hparam_changes={"pref_relabel_prob": 0.8})
    assert plots.pooling_conflicts([a, b]) != []
    labels = {b: "piper 0.8"}
    assert plots.pooling_conflicts([a, b], labels) == []
    names = plots.legend_names([a, b], labels)
    assert names == {(a, "piper"): "piper", (b, "piper"): "piper 0.8"}
    _fake_run(c, "push", "hier", [0.0])
    with open(os.path.join(c, "metrics.jsonl"), "a") as f:  # a second variant in folder c
        f.write(json.dumps({"env_steps": 2000, "seed": 0, "variant": "flat", "success": 0.5}))
    names = plots.legend_names([a, c], {c: "old"})
    assert names[c, "hier"] == "old: hier" and names[c, "flat"] == "old: flat"
    png = str(tmp_path / "s.png")
    assert main(["plot", a, f"piper 0.8={b}", "--out", png]) == 0 and os.path.isfile(png)
    assert "warning" not in capsys.readouterr().err
    assert main(["plot", f"={b}", "--out", png]) == 2  # an empty label: a usage error
    assert "empty label" in capsys.readouterr().err


def test_gzipped_metrics_read_as_plain(tmp_path):
    """experiments/results/ keeps metrics gzipped: plot, report and figures read them as they
    read a run's plain metrics.jsonl."""
    import gzip

    from experiments import figures, plots

    plain, packed = str(tmp_path / "plain"), str(tmp_path / "packed")
    _fake_run(plain, "maze", "piper", [1.0, 0.5])
    _fake_run(packed, "maze", "piper", [1.0, 0.5])
    src, dst = os.path.join(packed, "metrics.jsonl"), os.path.join(packed, "metrics.jsonl.gz")
    with open(src, "rb") as f, gzip.open(dst, "wb") as g:
        g.write(f.read())
    os.remove(src)
    assert plots.read_metrics(packed) == plots.read_metrics(plain)
    assert report.find_runs([packed]) == [packed]
    assert report.run([packed], str(tmp_path / "out")) == 0
    assert (tmp_path / "out" / "maze" / "piper" / "metrics.jsonl.gz").exists()
    assert report.run([plain], str(tmp_path / "out")) == 0  # plain over gzipped: one copy left
    assert not (tmp_path / "out" / "maze" / "piper" / "metrics.jsonl.gz").exists()
    manifest = tmp_path / "figures.json"
    manifest.write_text(
        json.dumps({"tasks": {"maze": [{"variant": "piper", "run": "packed", "date": "d"}]}})
    )
    (row,) = figures.table_rows(figures.load_manifest(str(manifest)))
    assert row["final_success_mean"] == pytest.approx(0.75)
