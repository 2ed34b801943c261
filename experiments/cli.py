"""The `piper-jax` command line."""

from __future__ import annotations

import argparse
import sys

from experiments.errors import UsageError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _cmd_tasks(args: argparse.Namespace) -> int:
    import envs_mjx

    for name in envs_mjx.TASKS:
        env = envs_mjx.make(name)
        print(
            f"{name:11s} T={env.horizon:<4d} k={env.subgoal_period:<3d} "
            f"eps={env.distance_threshold:<5g} obs={env.observation_size:<4d} "
            f"goal={env.goal_size} action={env.action_size} dt={env.dt:g}s"
        )
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from experiments import train_run

    return train_run.run(args)


def _cmd_plot(args: argparse.Namespace) -> int:
    import os

    from experiments import plots

    for d in args.runs:
        if not os.path.isfile(os.path.join(d, "metrics.jsonl")):
            raise UsageError(f"{d!r} is not a run directory (no metrics.jsonl)")
    plots.success_plot(args.runs, args.out)
    print(f"wrote {args.out}")
    return 0


def _cmd_variants(args: argparse.Namespace) -> int:
    import piper_jax

    for name in piper_jax.VARIANTS:
        kind = "two-level" if name in piper_jax.HIERARCHICAL else "single-level"
        print(f"{name:16s} {kind}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from experiments import demo_run

    return demo_run.run(args.task, args.episodes, args.out, args.seed)


def _cmd_bench(args: argparse.Namespace) -> int:
    from experiments import bench_envs

    return bench_envs.main(args.rest)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="piper-jax", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("tasks", help="list the tasks and their numbers")
    p.set_defaults(fn=_cmd_tasks)
    p = sub.add_parser("train", help="train all seeds of a task/variant in one process")
    p.add_argument("--task", default="maze")
    p.add_argument("--variant", default="piper")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--out", required=True)
    p.add_argument("--preset", choices=["quick", "paper"], default="quick")
    p.add_argument("--total-steps", type=_positive_int, default=None)
    p.add_argument("--num-envs", type=_positive_int, default=None)
    p.add_argument("--eval-every", type=_positive_int, default=None)
    p.add_argument("--eval-episodes", type=_positive_int, default=None)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="config or hparam field")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(fn=_cmd_train)
    p = sub.add_parser("plot", help="success curves of one or more runs")
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", required=True)
    p.set_defaults(fn=_cmd_plot)
    p = sub.add_parser("variants", help="list the variants")
    p.set_defaults(fn=_cmd_variants)
    p = sub.add_parser("demo", help="roll out the scripted controller; write metrics and a plot")
    p.add_argument("--task", default="maze")
    p.add_argument("--episodes", type=_positive_int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/demo")
    p.set_defaults(fn=_cmd_demo)
    p = sub.add_parser("bench", help="environment throughput (experiments/bench_envs.py)")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(fn=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "task", None) is not None:
        import envs_mjx

        if args.task not in envs_mjx.TASKS:
            print(
                f"piper-jax: error: unknown task {args.task!r}; valid: {', '.join(envs_mjx.TASKS)}",
                file=sys.stderr,
            )
            return 2
    if getattr(args, "variant", None) is not None:
        import piper_jax

        if args.variant not in piper_jax.VARIANTS:
            print(
                f"piper-jax: error: unknown variant {args.variant!r}; valid: "
                f"{', '.join(piper_jax.VARIANTS)}",
                file=sys.stderr,
            )
            return 2
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    try:
        return args.fn(args)
    except UsageError as err:
        print(f"piper-jax: error: {err}", file=sys.stderr)
        return 2
