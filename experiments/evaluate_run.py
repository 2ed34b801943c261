"""`piper-jax eval --run DIR`: the last checkpoint's policies on fresh episodes."""

from __future__ import annotations

import argparse
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

import piper_jax as pj
from experiments import run_dir
from experiments.errors import UsageError
from piper_jax import hierarchy


def load_latest(out: str, **config_changes) -> tuple[pj.Trainer, pj.TrainState, dict, int]:
    """(trainer, restored vmapped state, config record, chunk) of a run directory."""
    record = run_dir.read_config(out)
    cfg = run_dir.config_from_json(record["config"]).with_overrides(**config_changes)
    trainer = pj.make_train(cfg)
    members = [tuple(m) for m in record["members"]]
    hp = pj.stack_hparams([pj.default_hparams(cfg.task, v, cfg) for v, _ in members])
    keys = jnp.stack([jax.random.PRNGKey(s) for _, s in members])
    like = jax.jit(jax.vmap(trainer.init))(keys, hp)
    ckpt = run_dir.Checkpoints(out)
    chunk = ckpt.latest()
    if chunk is None:
        ckpt.close()
        raise UsageError(f"{out!r} has no checkpoint")
    state = ckpt.restore(chunk, like)
    ckpt.close()
    return trainer, state, record, chunk


def sample_states(obs, goal, count: int, rng: np.random.Generator):
    """`count` rows (without replacement) of (obs, goal) arrays shaped `[..., dim]`, flattened
    over their leading axes: the probes' sample of buffer states."""
    obs, goal = np.asarray(obs), np.asarray(goal)
    obs, goal = obs.reshape(-1, obs.shape[-1]), goal.reshape(-1, goal.shape[-1])
    pick = rng.choice(obs.shape[0], min(count, obs.shape[0]), replace=False)
    return obs[pick], goal[pick]


def probe_parser(prog: str, description: str | None) -> argparse.ArgumentParser:
    """The command line shared by the checkpoint probes: --run DIR and --out FILE."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--run", required=True, help="a run directory with checkpoints")
    parser.add_argument("--out", default=None, help="JSON file for the rows")
    return parser


def write_rows(rows: list[dict], out: str | None) -> None:
    """Prints one JSON line per row and, with `out`, writes them all to that JSON file."""
    for r in rows:
        print(json.dumps(r))
    if out:
        with open(out, "w") as f:
            json.dump(rows, f, indent=1)


def run(out: str, episodes: int, seed: int = 12345, stochastic: bool = False) -> int:
    """Evaluates the last checkpoint of `out` and writes `eval.json` (`eval_stochastic.json`).

    Deterministic policies by default, as the training's evaluations; `stochastic` samples
    actions as in training, so the two files together say how much of a run's success its
    exploration noise carries.
    """
    trainer, state, record, chunk = load_latest(out, eval_episodes=episodes)
    members = [tuple(m) for m in record["members"]]
    keys = jax.random.split(jax.random.PRNGKey(seed), len(members))

    def outcome(s, k):
        ep = trainer.eval_rollout(s, k, not stochastic)
        # [episodes, steps + 1, goal]: whether the goal was reached after any step (the reset
        # itself not counted), and how far the achieved goal still travels in the last fifth of
        # the episode (a policy that stalls just outside the success radius moves it little)
        ag = ep.ag
        reached = trainer.env.is_success(ag[:, 1:], ep.desired_goal[:, None, :]).any(axis=-1)
        tail = max(1, (ag.shape[1] - 1) // 5)
        moved = jnp.linalg.norm(jnp.diff(ag[:, -tail - 1 :], axis=1), axis=-1).sum(axis=-1)
        return ep.success, hierarchy.final_distance(ep), reached, moved

    success, distance, reached, moved = jax.device_get(jax.jit(jax.vmap(outcome))(state, keys))
    result = {
        "chunk": chunk,
        "env_steps": chunk * trainer.env_steps_per_chunk,
        "episodes": episodes,
        "policy": "stochastic" if stochastic else "deterministic",
        "runs": [
            {
                "variant": v,
                "seed": s,
                "success": float(np.mean(success[j])),
                "final_distance": float(np.mean(distance[j])),
                "final_distance_median": float(np.median(distance[j])),
                "reached_during": float(np.mean(reached[j])),
                "last_fifth_moved": float(np.mean(moved[j])),
            }
            for j, (v, s) in enumerate(members)
        ],
    }
    name = "eval_stochastic.json" if stochastic else "eval.json"
    with open(os.path.join(out, name), "w") as f:
        json.dump(result, f, indent=1)
    for r in result["runs"]:
        print(
            f"{r['variant']:16s} seed {r['seed']:<4d} success {r['success']:.3f} "
            f"final distance {r['final_distance']:.3f} (median {r['final_distance_median']:.3f}) "
            f"reached during {r['reached_during']:.3f} last fifth moved "
            f"{r['last_fifth_moved']:.4f} ({episodes} {result['policy']} episodes, "
            f"env steps {result['env_steps']})"
        )
    return 0


def export(out: str, path: str) -> int:
    """Writes the actors and input normalisers of every run member (flax msgpack)."""
    from flax import serialization

    trainer, state, record, chunk = load_latest(out)
    policies = {
        "members": json.dumps(record["members"]),  # (variant, seed) per leading index
        "env_steps": chunk * trainer.env_steps_per_chunk,
        "low": {"actor": state.low.actor, "normalizer": state.low.normalizer},
    }
    if state.high is not None:
        policies["high"] = {"actor": state.high.actor, "normalizer": state.high.normalizer}
    data = serialization.msgpack_serialize(jax.device_get(serialization.to_state_dict(policies)))
    with open(path, "wb") as f:
        f.write(data)
    print(f"wrote {path} ({len(data) / 1e6:.1f} MB; config in {out}/config.json)")
    return 0
