"""The `piper-jax` command line."""

from __future__ import annotations

import argparse
import sys


class UsageError(Exception):
    """Bad input: printed as one line, exit code 2, no traceback."""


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
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    try:
        return args.fn(args)
    except UsageError as err:
        print(f"piper-jax: error: {err}", file=sys.stderr)
        return 2
