"""Peer: gymnasium-robotics' FetchPush / FetchPickAndPlace (CPU MuJoCo), the classic setting.

Env steps/s of one env from a Python loop (random actions, auto-reset) and of Gymnasium's
synchronous vector env of `--vector` copies. Runs in its own environment, because
gymnasium-robotics 1.4.2 fails on MuJoCo 4's joint types:

    python3 -m venv /tmp/fetch && /tmp/fetch/bin/pip install "mujoco<3.4" gymnasium-robotics
    /tmp/fetch/bin/python experiments/bench_fetch_peer.py --out experiments/results/fetch_cpu.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time


def _single(gym, name: str, steps: int) -> float:
    env = gym.make(name)
    env.reset(seed=0)
    env.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def _vector(gym, name: str, copies: int, steps: int) -> float:
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(name)] * copies)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        envs.step(envs.action_space.sample())  # autoreset is on by default
    return copies * steps / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym
    import gymnasium_robotics
    import mujoco

    gym.register_envs(gymnasium_robotics)
    parser = argparse.ArgumentParser(prog="bench_fetch_peer", description=__doc__)
    parser.add_argument("--envs", nargs="+", default=["FetchPush-v4", "FetchPickAndPlace-v4"])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--vector", type=int, default=16)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    meta = {
        "date": datetime.date.today().isoformat(),
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "mujoco": mujoco.__version__,
        "gymnasium_robotics": getattr(gymnasium_robotics, "__version__", "?"),
    }
    rows = []
    for name in args.envs:
        row = {
            "env": name,
            "single_env_steps_per_s": _single(gym, name, args.steps),
            f"sync_vector_{args.vector}_env_steps_per_s": _vector(
                gym, name, args.vector, args.steps // args.vector * 4
            ),
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
