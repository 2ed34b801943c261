"""The `piper-jax` command line: train, sweep, eval, resume, plot, report, figures, compare,
render, export, demo, bench, tasks, variants.

Bad input (unknown task or variant, bad numbers, duplicate seeds, an existing --out, a corrupt
checkpoint, an unknown --set key) is reported as one line on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from experiments.errors import UsageError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of a usage dump."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value >= 0:  # NaN too
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {value}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative seed, got {value}")
    return value


def _check_names(kind: str, names: list[str], valid: tuple[str, ...]) -> None:
    for name in names:
        if name not in valid:
            raise UsageError(f"unknown {kind} {name!r}; valid: {', '.join(valid)}")


def _check_variants(names: list[str]) -> None:
    """Each name a known variant, optionally with "@key=value,..." hyper-parameter values."""
    import piper_jax
    from piper_jax.config import split_variant

    for name in names:
        try:
            base, _ = split_variant(name)
        except ValueError as err:
            raise UsageError(str(err)) from None
        _check_names("variant", [base], piper_jax.VARIANTS)


def _cmd_tasks(args) -> int:
    import envs_mjx

    for name in envs_mjx.TASKS:
        env = envs_mjx.make(name)
        print(
            f"{name:11s} T={env.horizon:<4d} k={env.subgoal_period:<3d} n={env.num_subgoals:<3d}"
            f"eps={env.distance_threshold:<5g} obs={env.observation_size:<4d} "
            f"goal={env.goal_size} action={env.action_size} control={env.dt:g}s"
        )
    return 0


def _cmd_variants(args) -> int:
    import piper_jax
    from piper_jax.config import VARIANT_NOTES

    for name in piper_jax.VARIANTS:
        kind = "two-level" if name in piper_jax.HIERARCHICAL else "single-level"
        print(f"{name:16s} {kind:13s} {VARIANT_NOTES[name]}")
    print(
        "NAME@KEY=VALUE,... is NAME with its own hyper-parameters (e.g. "
        "piper@value_reg_weight=1e-2), vmapped into NAME's program by a sweep"
    )
    return 0


def _cmd_train(args) -> int:
    from experiments import train_run

    if args.resume is None:
        _check_train_names(args)
    return train_run.run(_fill_defaults(args))


def _check_train_names(args) -> None:
    import envs_mjx

    _check_names("task", [args.task or "maze"], envs_mjx.TASKS)
    _check_variants([args.variant or "piper"])


def _fill_defaults(args):
    if args.resume is None:
        args.task = args.task or "maze"
        args.variant = args.variant or "piper"
        args.seeds = args.seeds or [0]
    else:
        args.seeds = args.seeds or []
    args.preset = args.preset or "quick"
    return args


def _cmd_resume(args) -> int:
    from experiments import train_run

    return train_run.resume(args.run, args)


def _cmd_sweep(args) -> int:
    import envs_mjx
    from experiments import sweep

    _check_names("task", args.tasks, envs_mjx.TASKS)
    _check_variants(args.variants)
    if len(set(args.seeds)) != len(args.seeds):
        raise UsageError(f"--seeds has duplicates: {args.seeds}")
    args.preset = args.preset or "quick"
    return sweep.run(args)


def _cmd_eval(args) -> int:
    from experiments import evaluate_run

    return evaluate_run.run(args.run, args.episodes, stochastic=args.stochastic)


def _labelled_run(arg: str) -> tuple[str | None, str]:
    """`plot`'s run argument: `DIR`, or `LABEL=DIR` to name that folder's curve (a path that
    exists is read as a path even if it holds `=`)."""
    if os.path.exists(arg) or "=" not in arg:
        return None, arg
    label, d = arg.split("=", 1)
    if not label:
        raise UsageError(f"{arg!r}: an empty label (write LABEL=DIR)")
    return label, d


def _cmd_plot(args) -> int:
    from experiments import plots

    dirs, labels = [], {}
    for arg in args.runs:
        label, d = _labelled_run(arg)
        found = [root for root, _, files in os.walk(d) if plots.holds_metrics(files)]
        if not found:
            raise UsageError(f"{d!r} holds no run directory (no metrics.jsonl)")
        dirs.extend(sorted(found))
        if label is not None:
            labels.update(dict.fromkeys(found, label))
    if plots.success_plot(dirs, args.out, title=args.title, labels=labels):
        print(f"wrote {args.out} from {len(dirs)} run director{'y' if len(dirs) == 1 else 'ies'}")
    return 0


def _cmd_report(args) -> int:
    from experiments import report

    return report.run(args.runs, args.out)


def _cmd_compare(args) -> int:
    from experiments import compare_runs

    return compare_runs.run(args.run_a, args.run_b, args.tolerance)


def _cmd_figures(args) -> int:
    from experiments import figures

    return figures.run(args.manifest, args.out, args.readme)


def _cmd_export(args) -> int:
    from experiments import evaluate_run

    return evaluate_run.export(args.run, args.out)


def _cmd_render(args) -> int:
    from experiments import render

    return render.run(args.run, args.out, member=args.member, seed=args.seed)


def _cmd_demo(args) -> int:
    import envs_mjx
    from experiments import demo_run

    _check_names("task", [args.task], envs_mjx.TASKS)
    return demo_run.run(args.task, args.episodes, args.out, args.seed)


def _cmd_bench(args) -> int:
    import importlib

    module = importlib.import_module(f"experiments.bench_{args.what}")
    return module.main(args.rest)


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=_seed, nargs="+", default=None)
    p.add_argument("--preset", choices=["quick", "paper"], default=None)
    p.add_argument(
        "--total-steps", type=_positive_int, default=None, help="environment steps per seed"
    )
    p.add_argument("--num-envs", type=_positive_int, default=None)
    p.add_argument(
        "--eval-every",
        type=_positive_int,
        default=None,
        help="environment steps per seed between evaluations",
    )
    p.add_argument("--eval-episodes", type=_positive_int, default=None)
    p.add_argument(
        "--checkpoint-every",
        type=_positive_int,
        default=None,
        help="environment steps per seed between checkpoints (default: 10 per run)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="a TrainConfig or HParams field, e.g. --set actor_lr=3e-4",
    )
    p.add_argument(
        "--devices",
        type=_positive_int,
        default=None,
        help="local devices to shard the seeds over (default: all visible)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument(
        "--deterministic",
        action="store_true",
        help="deterministic GPU ops (XLA's --xla_gpu_deterministic_ops): one key, one curve, "
        "at a speed cost (1.7-1.8x the training time on an H200, BENCHMARKS.md); the CPU is "
        "deterministic without it (a resume keeps it)",
    )
    p.add_argument(
        "--tensorboard",
        action="store_true",
        help="also write TensorBoard event files under DIR/tensorboard/",
    )


def build_parser() -> argparse.ArgumentParser:
    from experiments.figures import DEFAULT_MANIFEST  # numpy only, no jax

    parser = _Parser(prog="piper-jax", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("train", help="train all seeds of a task/variant in one process")
    p.add_argument("--task", default=None)
    p.add_argument(
        "--variant",
        default=None,
        help='a variant name (piper-jax variants), or "NAME@KEY=VALUE,..." with its own '
        "hyper-parameters (e.g. piper@value_reg_weight=1e-2)",
    )
    p.add_argument("--out", default=None)
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the run in DIR")
    _add_run_options(p)
    p.set_defaults(fn=_cmd_train)

    p = sub.add_parser("sweep", help="every task x variant x seed; shared programs run together")
    p.add_argument("--tasks", nargs="+", required=True)
    p.add_argument(
        "--variants",
        nargs="+",
        required=True,
        help='variant names; "NAME@KEY=VALUE,..." sets hyper-parameters for that variant alone '
        "(e.g. piper@value_reg_weight=1e-2), run in the same program as NAME",
    )
    p.add_argument("--out", required=True)
    _add_run_options(p)
    p.set_defaults(fn=_cmd_sweep, seeds=[0])

    p = sub.add_parser("resume", help="continue a run from its last checkpoint")
    p.add_argument("--run", required=True)
    p.add_argument("--devices", type=_positive_int, default=None, help="as for train")
    p.set_defaults(fn=_cmd_resume)

    p = sub.add_parser("eval", help="evaluate the last checkpoint of a run")
    p.add_argument("--run", required=True)
    p.add_argument("--episodes", type=_positive_int, default=100)
    p.add_argument(
        "--stochastic",
        action="store_true",
        help="sample actions as in training (writes eval_stochastic.json; default: the "
        "deterministic policies, as the training's evaluations, into eval.json)",
    )
    p.set_defaults(fn=_cmd_eval)

    p = sub.add_parser("plot", help="success curves of one or more runs or sweeps")
    p.add_argument(
        "runs",
        nargs="+",
        help="run or sweep folders; LABEL=DIR names DIR's curve (one per variant otherwise), "
        "so runs of one variant with different settings are drawn apart",
    )
    p.add_argument("--out", required=True)
    p.add_argument("--title", default=None)
    p.set_defaults(fn=_cmd_plot)

    p = sub.add_parser(
        "report", help="collect sweeps: metrics, a plot per task and a table of final success"
    )
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", required=True)
    p.set_defaults(fn=_cmd_report)

    p = sub.add_parser(
        "figures", help="a figure per task (one curve per method) and a table, from a manifest"
    )
    p.add_argument(
        "--manifest",
        default=DEFAULT_MANIFEST,
        help="which run stands for each method on each task (default: %(default)s)",
    )
    p.add_argument("--out", default=None, help="default: the manifest's folder")
    p.add_argument(
        "--readme",
        default=None,
        help="also rewrite this file's final-success matrix (between its two marker lines)",
    )
    p.set_defaults(fn=_cmd_figures)

    p = sub.add_parser(
        "compare", help="do two runs' metrics agree? the first row where they part (exit 1)"
    )
    p.add_argument("run_a", metavar="A")
    p.add_argument("run_b", metavar="B")
    p.add_argument(
        "--tolerance",
        type=_non_negative_float,
        default=0.0,
        help="largest difference that counts as equal",
    )
    p.set_defaults(fn=_cmd_compare)

    p = sub.add_parser("render", help="render one evaluation episode of a run (gif or mp4)")
    p.add_argument("--run", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--member", type=int, default=0, help="index of the (variant, seed) run")
    p.add_argument("--seed", type=_seed, default=0)
    p.set_defaults(fn=_cmd_render)

    p = sub.add_parser("export", help="write the policies of a run's last checkpoint (msgpack)")
    p.add_argument("--run", required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(fn=_cmd_export)

    p = sub.add_parser("demo", help="roll out the scripted controller; write metrics and a plot")
    p.add_argument("--task", default="maze")
    p.add_argument("--episodes", type=_positive_int, default=8)
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--out", default="runs/demo")
    p.set_defaults(fn=_cmd_demo)

    p = sub.add_parser("bench", help="benchmarks (see BENCHMARKS.md): `bench NAME [options]`")
    p.add_argument("what", choices=["envs", "train", "fusion", "memory", "seeds", "stages"])
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(fn=_cmd_bench)

    p = sub.add_parser("tasks", help="list the tasks and their numbers")
    p.set_defaults(fn=_cmd_tasks)
    p = sub.add_parser("variants", help="list the variants")
    p.set_defaults(fn=_cmd_variants)
    return parser


def _wants_determinism(args) -> bool:
    """`--deterministic`, or a resumed run that was started with it (read from its config.json
    before JAX starts, as the flag must be)."""
    if getattr(args, "deterministic", False):
        return True
    # `train --resume DIR` or `resume --run DIR`
    resumed = {"train": getattr(args, "resume", None), "resume": getattr(args, "run", None)}
    resumed = resumed.get(args.command)
    if not resumed:
        return False
    import glob

    # one host's run is DIR/config.json, several hosts' DIR/host<i>/config.json; a file that
    # cannot be read is left for `resume` to report in one line
    paths = [
        os.path.join(resumed, "config.json"),
        *sorted(glob.glob(os.path.join(glob.escape(resumed), "host*", "config.json"))),
    ]
    for path in paths:
        if os.path.isfile(path):
            try:
                with open(path) as f:
                    record = json.load(f)
            except (OSError, ValueError):
                return False
            return isinstance(record, dict) and bool(record.get("deterministic", False))
    return False


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "render":
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless; GLFW needs a display
    try:
        import mujoco  # noqa: F401  (fails at import when MUJOCO_GL names a missing GL)
    except Exception as err:
        gl = os.environ.get("MUJOCO_GL", "(unset)")
        print(
            f"piper-jax: error: cannot import mujoco with MUJOCO_GL={gl} "
            f"({type(err).__name__}: {err}); unset it or use MUJOCO_GL=egl",
            file=sys.stderr,
        )
        return 2
    from envs_mjx import _jax_setup

    _jax_setup.configure(deterministic=_wants_determinism(args))
    from experiments import distributed

    distributed.initialize_from_env()  # before anything touches a device
    try:
        return args.fn(args)
    except UsageError as err:
        print(f"piper-jax: error: {err}", file=sys.stderr)
        return 2
