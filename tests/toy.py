"""Toy-size training configurations shared by the trainer and preference tests."""

import piper_jax as pj
from piper_jax import sac

TINY = dict(
    num_envs=2,
    hidden=(32, 32),
    reward_hidden=(32, 32),
    low_batch_size=32,
    high_batch_size=16,
    demo_batch_size=8,
    updates_per_episode=2,
    reward_updates_per_episode=2,
    reward_batch_size=8,
    steps_per_chunk=2,
    eval_episodes=2,
    demo_candidates=2,
    eval_demo_follow=False,  # one more rollout to compile; tests/test_probe_subgoals.py checks it
)
# A SAC level small enough for unit tests of the losses and the probes.
TINY_SAC_SPEC = sac.SACSpec(
    obs_size=3,
    goal_size=2,
    action_size=2,
    hidden=(16, 16),
    activation="relu",
    gamma=0.9,
    q_min=-100.0,
    q_max=0.0,
    norm_eps=0.01,
    norm_clip=5.0,
    obs_clip=200.0,
)
# An open maze with goals within 3 cells and 60-step episodes: cheap, and learnable.
MAZE_EASY = (("layout", "open"), ("goal_radius_cells", 3), ("horizon", 60))


def tiny(task: str, variant: str, chunks: int = 1, **changes) -> pj.TrainConfig:
    """A toy config of `task`/`variant` whose budget is `chunks` chunks of 60-step episodes."""
    cfg = pj.task_config(task, variant, **{**TINY, **changes})
    return cfg.with_overrides(total_env_steps=chunks * cfg.steps_per_chunk * cfg.num_envs * 60)


def toy_probe_run(variant: str, out: str, *sets: str) -> list[str]:
    """`piper-jax train` arguments for the probes' toy run: `variant` on the easy maze, seeds
    0 and 1, two chunks of one training step of 2 envs x 60 steps, a checkpoint after each,
    16-unit networks, and `--set` for each of `sets` on top."""
    steps = str(2 * 2 * 60)
    args = [
        "train", "--task", "maze", "--variant", variant, "--seeds", "0", "1",
        "--total-steps", steps, "--eval-every", steps, "--checkpoint-every", steps,
        "--eval-episodes", "1", "--num-envs", "2", "--set", "hidden=[16]",
        "--set", "reward_hidden=[16]", "--set", "low_batch_size=16",
        "--set", "updates_per_episode=1", "--set", "steps_per_chunk=1",
        "--set", "env_overrides=[['layout','open'],['goal_radius_cells',3],['horizon',60]]",
        "--out", out,
    ]  # fmt: skip
    for s in sets:
        args += ["--set", s]
    return args
