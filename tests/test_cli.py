"""The piper-jax command line end to end at toy size: files, resume, SIGINT, bad input."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiments import compare_runs
from experiments.cli import main

TOY = [
    "--task",
    "maze",
    "--variant",
    "flat",
    "--seeds",
    "0",
    "1",
    "--total-steps",
    "5400",
    "--eval-every",
    "900",
    "--checkpoint-every",
    "900",
    "--eval-episodes",
    "2",
    "--set",
    "hidden=[16]",
    "--set",
    "low_batch_size=16",
    "--set",
    "updates_per_episode=1",
    "--set",
    "env_overrides=[['horizon',30],['subgoal_period',15]]",
    # the buffer's size fixed, not derived from --total-steps: a test that runs the toy longer or
    # shorter then compiles the same program as full_run and reads it from the cache
    "--set",
    "buffer_episodes=180",
    "--num-envs",
    "2",
]
VOLATILE = compare_runs.VOLATILE  # timings, which differ between any two runs


def cli(*args, **kw):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, "-m", "experiments", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        **kw,
    )


def rows(run):
    with open(os.path.join(run, "metrics.jsonl")) as f:
        return [{k: v for k, v in json.loads(line).items() if k not in VOLATILE} for line in f]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("runs") / "full")
    res = cli("train", *TOY, "--out", out, "--tensorboard")
    assert res.returncode == 0, res.stderr
    return out, res


def test_run_directory_files_and_fields(full_run):
    out, res = full_run
    assert {"config.json", "metrics.jsonl", "success.png", "checkpoints"} <= set(os.listdir(out))
    cfg = json.loads(Path(os.path.join(out, "config.json")).read_text())
    assert cfg["config"]["task"] == "maze" and cfg["seeds"] == [0, 1]
    assert "jax" in cfg["versions"] and cfg["device"]
    assert cfg["deterministic"] is False and "xla_flags" in cfg  # what XLA ran with
    assert cfg["variant_hparams"] == {cfg["config"]["variant"]: cfg["hparams"]}
    r = rows(out)
    assert len(r) == 6 * 2  # 6 evaluations x 2 seeds
    for row in r:
        assert {"env_steps", "seed", "variant", "success", "low_critic_loss"} <= set(row)
    assert sorted({row["env_steps"] for row in r}) == [900 * i for i in range(1, 7)]
    assert "compiled in" in res.stdout and "ETA" in res.stdout
    # seeds differ, and are deterministic (checked against the resumed run below)
    s0 = [x["low_critic_loss"] for x in r if x["seed"] == 0]
    s1 = [x["low_critic_loss"] for x in r if x["seed"] == 1]
    assert s0 != s1


def test_resume_after_sigkill_matches_uninterrupted(full_run, tmp_path):
    out = str(tmp_path / "killed")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiments", "train", *TOY, "--out", out],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
    )
    ckpt = os.path.join(out, "checkpoints")
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if os.path.isdir(ckpt) and any(d.isdigit() for d in os.listdir(ckpt)):
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = [int(d) for d in os.listdir(ckpt) if d.isdigit()]
    assert max(done) < 6, "the run finished before it was killed: the test proved nothing"
    res = cli("resume", "--run", out)
    assert res.returncode == 0, res.stderr
    assert rows(out) == rows(full_run[0])
    assert main(["compare", out, full_run[0]]) == 0  # the CPU: one key, one curve, bit for bit


def test_deterministic_reaches_xla_is_recorded_and_kept_by_resume(full_run, tmp_path, monkeypatch):
    """`--deterministic` adds XLA's flag once and config.json records it; a resume of such a run
    (one host's folder or several hosts') asks `configure` for it before JAX starts, and a run
    started without it is not resumed with it."""
    from envs_mjx import _jax_setup
    from experiments import cli as cli_module
    from experiments import train_run

    flag = _jax_setup.DETERMINISTIC_FLAG
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    for _ in range(2):
        _jax_setup._add_xla_flag(flag)
    assert os.environ["XLA_FLAGS"].split() == ["--xla_force_host_platform_device_count=1", flag]
    record = _jax_setup.xla_record()
    assert record == {"deterministic": True, "xla_flags": os.environ["XLA_FLAGS"]}

    asked = []
    monkeypatch.setattr(
        _jax_setup, "configure", lambda deterministic=False: asked.append(deterministic)
    )
    monkeypatch.setattr(train_run, "resume", lambda out, args=None: 0)
    one, several = tmp_path / "one", tmp_path / "several[1]" / "host0"
    for d in (one, several):
        d.mkdir(parents=True)
        (d / "config.json").write_text(json.dumps(record))
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "config.json").write_text("[")
    for argv in (
        ["resume", "--run", str(one)],
        ["resume", "--run", str(tmp_path / "several[1]")],
        ["resume", "--run", full_run[0]],  # a run without the flag
        ["resume", "--run", str(tmp_path / "broken")],  # left for resume to report
        ["tasks"],
    ):
        assert cli_module.main(argv) == 0
    assert asked == [True, True, False, False, False]
    assert cli_module._wants_determinism(
        cli_module.build_parser().parse_args(["train", "--resume", str(one)])
    )
    monkeypatch.undo()  # the real resume: a run started without the flag is refused with it
    from experiments.errors import UsageError

    with pytest.raises(UsageError, match="different config: deterministic"):
        train_run.resume(
            full_run[0], cli_module.build_parser().parse_args(["train", "--deterministic"])
        )


def test_sigint_saves_and_exits_zero(tmp_path):
    out = str(tmp_path / "interrupted")
    long = [a if a != "5400" else "900000" for a in TOY]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiments", "train", *long, "--out", out],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    for line in proc.stdout:
        if line.startswith("[1/"):
            break
    proc.send_signal(signal.SIGINT)
    tail = proc.stdout.read()
    assert proc.wait(timeout=120) == 0, tail
    assert "interrupted: saved chunk" in tail
    assert any(d.isdigit() for d in os.listdir(os.path.join(out, "checkpoints")))


def test_resume_with_other_config_is_refused(full_run, capsys):
    out = full_run[0]
    before = Path(os.path.join(out, "metrics.jsonl")).read_text()
    assert main(["train", "--resume", out, "--task", "push"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "task" in err and "different config" in err
    assert Path(os.path.join(out, "metrics.jsonl")).read_text() == before


def test_resume_after_an_env_default_changed_is_refused(full_run, tmp_path, capsys):
    """config.json keeps the env's whole config; a run whose env defaults have changed since
    (here: as if written with four solver iterations) is not resumed with other physics."""
    import shutil

    out = str(tmp_path / "old_env")
    shutil.copytree(full_run[0], out)
    path = os.path.join(out, "config.json")
    record = json.loads(Path(path).read_text())
    assert record["env"]["solver_iterations"] == 1 and record["env"]["horizon"] == 30
    record["env"]["solver_iterations"] = 4
    Path(path).write_text(json.dumps(record))
    before = Path(os.path.join(out, "metrics.jsonl")).read_text()
    assert main(["resume", "--run", out]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "solver_iterations" in err
    assert Path(os.path.join(out, "metrics.jsonl")).read_text() == before


def test_resume_after_an_hparam_default_changed_is_refused(full_run, tmp_path, capsys):
    """hparams are rebuilt from the defaults on resume; a run written under another default
    (here: the release's pref_relabel_prob 0.8, the default before 2026-12-16) is refused."""
    import shutil

    out = str(tmp_path / "old_hparams")
    shutil.copytree(full_run[0], out)
    path = os.path.join(out, "config.json")
    record = json.loads(Path(path).read_text())
    assert record["hparams"]["pref_relabel_prob"] == 1.0
    # as that code wrote it: float32 0.8 in every recorded copy, then (older still) without
    # `variant_hparams`, where only the first member's `hparams` holds it
    for values in [record["hparams"], *record["variant_hparams"].values()]:
        values["pref_relabel_prob"] = 0.800000011920929
    before = Path(os.path.join(out, "metrics.jsonl")).read_text()
    for written in (record, {k: v for k, v in record.items() if k != "variant_hparams"}):
        Path(path).write_text(json.dumps(written))
        assert main(["resume", "--run", out]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "pref_relabel_prob 0.8 -> 1" in err
        assert "--set pref_relabel_prob=0.8" in err
        assert Path(os.path.join(out, "metrics.jsonl")).read_text() == before


def test_resume_checks_every_variant_of_a_folder_for_changed_defaults(full_run):
    """A folder of several variants records each one's values (`variant_hparams`); a changed
    default of any of them refuses the resume, not only the first member's."""
    from experiments import run_dir, train_run
    from experiments.errors import UsageError

    record = json.loads(Path(os.path.join(full_run[0], "config.json")).read_text())
    cfg = run_dir.config_from_json(record["config"])
    members = [("piper_no_hr", 0), ("piper", 0)]
    hp = train_run._hparams(cfg, {}, members)
    values = train_run.variant_hparams(hp, members)
    assert values["piper_no_hr"]["pref_relabel_prob"] == 0.0
    new = {"members": members, "hparams": values["piper_no_hr"], "variant_hparams": values}
    train_run._refuse_changed_hparam_defaults("X", new, hp)  # as written: resumes
    old_piper = {**values["piper"], "pref_relabel_prob": 0.8}
    old = {**new, "variant_hparams": {**values, "piper": old_piper}}
    with pytest.raises(UsageError, match=r"pref_relabel_prob 0.8 -> 1 \(piper\)"):
        train_run._refuse_changed_hparam_defaults("X", old, hp)


def test_a_config_written_before_the_mean_pull_reads_without_it():
    """A config.json written before `low_mean_l2` existed was a run without the pull: reading it
    back gives 0, not today's default, while a written value is kept as written."""
    import piper_jax as pj
    from experiments import run_dir

    written = run_dir.config_to_json(pj.TrainConfig())
    assert written["low_mean_l2"] > 0.0  # the default since 2026-12-23
    as_written = pj.TrainConfig(learned_q_clip_scale=1.0)  # the clip in force, not None
    assert run_dir.config_from_json(written) == as_written
    old = {k: v for k, v in written.items() if k not in ("low_mean_l2", "low_mean_l2_bound")}
    cfg = run_dir.config_from_json(old)
    assert (cfg.low_mean_l2, cfg.low_mean_l2_bound) == (0.0, 0.0)
    assert cfg == dataclasses.replace(as_written, low_mean_l2=0.0, low_mean_l2_bound=0.0)
    # the high level's own pace: before it existed, the high targets followed polyak_every's
    older = {k: v for k, v in old.items() if k != "high_polyak_every"}
    assert run_dir.config_from_json(older).high_polyak_every is None


def test_resume_of_a_run_written_before_the_mean_pull(full_run, tmp_path, capsys):
    """`train --resume` with options on a run written before `low_mean_l2` existed: today's
    default is a different config (named), the old values given with --set are the same run."""
    import shutil

    out = str(tmp_path / "old_pull")
    shutil.copytree(full_run[0], out)
    path = os.path.join(out, "config.json")
    record = json.loads(Path(path).read_text())
    for field in ("low_mean_l2", "low_mean_l2_bound"):
        del record["config"][field]
    Path(path).write_text(json.dumps(record))
    assert main(["train", "--resume", out, *TOY]) == 2
    err = capsys.readouterr().err
    assert "different config: low_mean_l2, low_mean_l2_bound" in err
    old = ["--set", "low_mean_l2=0", "--set", "low_mean_l2_bound=0"]
    assert main(["train", "--resume", out, *TOY, *old]) == 0
    assert "is complete" in capsys.readouterr().out


def test_eval_and_plot(full_run, tmp_path):
    out = full_run[0]
    res = cli("eval", "--run", out, "--episodes", "3")
    assert res.returncode == 0, res.stderr
    ev = json.loads(Path(os.path.join(out, "eval.json")).read_text())
    assert [r["seed"] for r in ev["runs"]] == [0, 1] and ev["episodes"] == 3
    assert ev["policy"] == "deterministic"
    # the same episodes' resets with sampled actions: the trajectories, so where they end, differ
    assert main(["eval", "--run", out, "--episodes", "3", "--stochastic"]) == 0
    sto = json.loads(Path(os.path.join(out, "eval_stochastic.json")).read_text())
    assert sto["policy"] == "stochastic" and [r["seed"] for r in sto["runs"]] == [0, 1]
    distances = [[r["final_distance"] for r in e["runs"]] for e in (ev, sto)]
    assert all(d > 0 for d in distances[1]) and distances[0] != distances[1]
    for r in ev["runs"] + sto["runs"]:
        # success is the last step's, so never above "reached after some step"
        assert 0 <= r["success"] <= r["reached_during"] <= 1 and r["last_fifth_moved"] >= 0
        assert r["final_distance_median"] > 0
    png = str(tmp_path / "p.png")
    assert main(["plot", out, "--out", png]) == 0 and os.path.getsize(png) > 1000
    policy = str(tmp_path / "policy.msgpack")
    assert main(["export", "--run", out, "--out", policy]) == 0
    from flax import serialization

    restored = serialization.msgpack_restore(Path(policy).read_bytes())
    assert json.loads(restored["members"]) == [["flat", 0], ["flat", 1]]
    assert "actor" in restored["low"] and "normalizer" in restored["low"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["train", "--task", "nope", "--out", "X"], "unknown task"),
        (["train", "--variant", "nope", "--out", "X"], "unknown variant"),
        (["train", "--num-envs", "0", "--out", "X"], "positive integer"),
        (["train", "--total-steps", "1.5", "--out", "X"], "positive integer"),
        (["train", "--seeds", "1", "1", "--out", "X"], "duplicates"),
        (["train", "--set", "nope=1", "--out", "X"], "unknown key"),
        (["train", "--set", "hidden", "--out", "X"], "key=value"),
        (["sweep", "--tasks", "maze", "--variants", "nope", "--out", "X"], "unknown variant"),
        (["sweep", "--tasks", "maze", "--variants", "nope@bc_weight=1", "--out", "X"], "unknown"),
        (["sweep", "--tasks", "maze", "--variants", "flat@nope=1", "--out", "X"], "not a hyper"),
        (["train", "--variant", "flat@bc_weight=x", "--out", "X"], "not a number"),
        (["eval", "--run", "does-not-exist"], "not a run directory"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(args))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "Traceback" not in err and err.count("\n") == 0
    assert not os.path.exists(tmp_path / "X")


def test_existing_out_is_not_overwritten(full_run, capsys):
    out = full_run[0]
    before = Path(os.path.join(out, "metrics.jsonl")).read_text()
    assert main(["train", *TOY, "--out", out]) == 2
    assert "not empty" in capsys.readouterr().err
    assert Path(os.path.join(out, "metrics.jsonl")).read_text() == before


def test_corrupt_checkpoint_is_reported(full_run, tmp_path, capsys):
    import shutil

    out = str(tmp_path / "corrupt")
    shutil.copytree(full_run[0], out)
    latest = max(int(d) for d in os.listdir(os.path.join(out, "checkpoints")) if d.isdigit())
    for root, _, files in os.walk(os.path.join(out, "checkpoints", str(latest))):
        for name in files:
            with open(os.path.join(root, name), "wb") as f:
                f.write(b"garbage")
    assert main(["resume", "--run", out]) == 2
    err = capsys.readouterr().err.strip()
    assert "corrupt" in err and err.count("\n") == 0


def _sweep(tmp_path, *variants: str) -> str:
    out = str(tmp_path / "sweep")
    toy = [a for a in TOY if a not in ("--task", "maze", "--variant", "flat")]
    args = ("--tasks", "maze", "--variants", *variants, *toy, "--total-steps", "1800")
    res = cli("sweep", *args, "--out", out)
    assert res.returncode == 0, res.stderr
    assert sorted(os.listdir(os.path.join(out, "maze"))) == sorted(variants)
    png = str(tmp_path / "sweep.png")
    assert main(["plot", out, "--out", png]) == 0 and os.path.isfile(png)
    return out


def test_sweep_writes_a_folder_per_variant_and_plots(tmp_path):
    """The toy's own program (full_run's, read from the cache): the sweep's folders and plot."""
    from experiments.sweep import group_variants

    assert group_variants(["hier", "piper", "flat", "piper_no_v", "piper@value_reg_weight=1"]) == [
        ["hier"],
        ["piper", "piper_no_v", "piper@value_reg_weight=1"],
        ["flat"],
    ]
    out = _sweep(tmp_path, "flat")
    assert {r["seed"] for r in rows(os.path.join(out, "maze", "flat"))} == {0, 1}


def test_a_variant_with_its_own_hparams_shares_its_base_program(tmp_path):
    """flat and flat@relabel_prob=0.5 on one seed each: one program of two members (the toy's
    shapes, so its cached program), each member with its own value."""
    out = str(tmp_path / "sweep")
    toy = [a for a in TOY if a not in ("--task", "maze", "--variant", "flat")]
    toy[toy.index("--seeds") + 1 : toy.index("--seeds") + 3] = ["0"]
    spec = "flat@relabel_prob=0.5"
    res = cli("sweep", "--tasks", "maze", "--variants", "flat", spec, *toy, "--out", out)
    assert res.returncode == 0, res.stderr
    (folder,) = os.listdir(os.path.join(out, "maze"))
    assert folder == f"flat+{spec}"
    record = json.loads(Path(out, "maze", folder, "config.json").read_text())
    assert record["config"]["variant"] == "flat"
    assert record["members"] == [["flat", 0], [spec, 0]]
    assert record["variant_hparams"]["flat"]["relabel_prob"] == pytest.approx(0.8)
    assert record["variant_hparams"][spec]["relabel_prob"] == pytest.approx(0.5)
    assert {r["variant"] for r in rows(os.path.join(out, "maze", folder))} == {"flat", spec}


@pytest.mark.slow  # a second program's cold compile (about a minute on 2 cores)
def test_sweep_runs_each_group_and_plot_merges(tmp_path):
    out = _sweep(tmp_path, "flat", "sac_dense")  # sac_dense: a second single-level program
    assert {r["variant"] for r in rows(os.path.join(out, "maze", "sac_dense"))} == {"sac_dense"}


def test_render_writes_a_gif_or_says_why_not(full_run, tmp_path):
    gif = str(tmp_path / "episode.gif")
    res = cli("render", "--run", full_run[0], "--out", gif)
    if res.returncode == 0:
        assert os.path.getsize(gif) > 1000
    else:
        assert res.returncode == 2 and "OpenGL" in res.stderr, res.stderr


def test_tensorboard_event_files(full_run):
    from experiments.tensorboard import read_scalars

    root = os.path.join(full_run[0], "tensorboard")
    assert sorted(os.listdir(root)) == ["flat-seed0", "flat-seed1"]
    (name,) = os.listdir(os.path.join(root, "flat-seed0"))
    scalars = read_scalars(os.path.join(root, "flat-seed0", name))
    success = [(step, v) for tag, v, step in scalars if tag == "success"]
    expected = [(r["env_steps"], r["success"]) for r in rows(full_run[0]) if r["seed"] == 0]
    assert [s for s, _ in success] == [s for s, _ in expected]
    np_close = all(abs(a - b) < 1e-6 for (_, a), (_, b) in zip(success, expected, strict=True))
    assert np_close


def test_non_finite_training_stops_naming_the_run(tmp_path):
    out = str(tmp_path / "nan")
    res = cli("train", *TOY, "--out", out, "--set", "critic_lr=1e30", "--set", "actor_lr=1e30")
    assert res.returncode == 1
    assert "non-finite" in res.stderr and "seed" in res.stderr and "env step" in res.stderr


def test_tasks_and_variants_list(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert all(t in out for t in ("maze", "pick_place", "push", "hollow", "kitchen"))
    assert main(["variants"]) == 0
    out = capsys.readouterr().out
    assert "piper_no_target" in out and "sac_dense" in out
    # Every variant is described, not only named: its line carries its description.
    from piper_jax import VARIANTS
    from piper_jax.config import VARIANT_NOTES

    lines = {line.split()[0]: line for line in out.strip().splitlines() if line.strip()}
    for name in VARIANTS:
        assert VARIANT_NOTES[name] and VARIANT_NOTES[name] in lines[name], name


def test_bench_envs_writes_its_table(tmp_path):
    out = str(tmp_path / "bench.json")
    res = cli(
        "bench",
        "envs",
        "--tasks",
        "maze",
        "--batches",
        "2",
        "--steps",
        "5",
        "--peer-steps",
        "20",
        "--threads",
        "1",
        "--out",
        out,
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(Path(out).read_text())
    (row,) = data["rows"]
    assert row["task"] == "maze" and row["batch"] == 2 and row["env_steps_per_s"] > 0
    assert row["peer_c"] > 0 and row["finite"] and data["meta"]["backend"] == "cpu"


def test_collapsed_reward_model_is_warned_once(capsys):
    from experiments.train_run import _warn_saturated

    warned: set = set()
    rows = [
        {"variant": "piper", "seed": 0, "env_steps": 10, "reward_saturated": 0.97},
        {"variant": "piper", "seed": 1, "env_steps": 10, "reward_saturated": 0.20},
        {"variant": "hier", "seed": 0, "env_steps": 10},
    ]
    _warn_saturated(rows, warned)
    _warn_saturated(rows, warned)
    err = capsys.readouterr().err
    assert err.count("warning") == 1 and "('piper', 0)" in err and "reward_lr" in err


def test_saturated_actor_is_warned_once(capsys):
    from experiments.train_run import _warn_saturated

    warned: set = set()
    rows = [
        {
            "variant": "hier",
            "seed": 0,
            "env_steps": 10,
            "low_entropy": -242.0,
            "low_pre_tanh_max": 812.4,
        },
        {"variant": "hier", "seed": 1, "env_steps": 10, "low_entropy": -30.0},
        {"variant": "flat", "seed": 0, "env_steps": 10, "low_entropy": 2.0},
    ]
    _warn_saturated(rows, warned, action_size=4)
    _warn_saturated(rows, warned, action_size=4)
    err = capsys.readouterr().err
    assert err.count("warning") == 1 and "('hier', 0)" in err and "saturated" in err
    assert "pre-tanh mean 812" in err
    _warn_saturated(rows, set())  # without the action size there is no actor check
    assert "warning" not in capsys.readouterr().err


def test_critic_at_its_clip_is_warned_once_per_level(capsys):
    from experiments.train_run import _warn_saturated

    warned: set = set()
    rows = [
        {"variant": "rflat", "seed": 0, "env_steps": 10, "low_target_above_max": 0.99},
        {"variant": "rflat", "seed": 1, "env_steps": 10, "low_target_above_max": 0.30},
        {"variant": "piper", "seed": 0, "env_steps": 10, "high_target_above_max": 0.95},
    ]
    _warn_saturated(rows, warned)
    _warn_saturated(rows, warned)
    err = capsys.readouterr().err
    assert err.count("warning") == 2 and "learned_q_clip_scale" in err
    assert "low-level critic of (variant, seed) ('rflat', 0)" in err
    assert "high-level critic of (variant, seed) ('piper', 0)" in err


def test_env_differences_ignore_fields_a_run_predates_at_their_defaults():
    import envs_mjx
    from experiments import run_dir

    env = envs_mjx.make("push")
    written = run_dir.env_config_to_json(env)
    assert run_dir.env_differences(env, written) == [] and run_dir.env_differences(env, None) == []
    older = {k: v for k, v in written.items() if k != "dense_reach_weight"}
    assert run_dir.env_differences(env, older) == []  # added later, at its old behaviour
    probe = envs_mjx.make("push", dense_reach_weight=0.0)
    assert run_dir.env_differences(probe, older) == ["dense_reach_weight"]
    assert run_dir.env_differences(env, {**written, "horizon": 50}) == ["horizon"]
    assert run_dir.env_differences(env, {**written, "gone": 1}) == ["gone"]  # a removed field
