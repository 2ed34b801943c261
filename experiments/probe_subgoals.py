"""Subgoal feasibility probe: can a trained low level reach subgoals that are known to be reachable?

For each member of a run directory's last checkpoint, the low-level policy (deterministic) is
given, window by window, the achieved goals of the run's own scripted demonstration at the end
of each k-step window: subgoals that the demo reached in k steps from where it stood. It is
compared with the same low level under the run's trained high level. If the low level reaches
the demo's waypoints but not the high level's subgoals, the subgoals are the problem; if it
reaches neither, the low level is. Meant for tasks with a demonstration and the release's fixed
start (`fixed_positions=True`), where every reset starts where the demo started.

    python -m experiments.probe_subgoals --run runs/pick_place/hier --episodes 8
"""

from __future__ import annotations

import jax
import numpy as np

import piper_jax as pj
from experiments.errors import UsageError
from experiments.evaluate_run import load_latest, probe_parser, write_rows
from piper_jax import hierarchy, sac


def follow(
    trainer: pj.Trainer, state: pj.TrainState, subgoals: jax.Array, key: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """One episode of the low level pursuing `subgoals [n, goal]`, one per k-step window:
    (reached [n] bool at each window's end, task success at the end)."""
    env, spec = trainer.env, trainer.parts.low_spec
    k = env.subgoal_period

    def window(s, subgoal):
        def step(s, _):
            action = sac.act(spec, state.low, s.obs["observation"], subgoal, key, True)
            return env.step(s, action), None

        s, _ = jax.lax.scan(step, s, None, length=k)
        return s, env.compute_reward(s.obs["achieved_goal"], subgoal) == 0

    final, reached = jax.lax.scan(window, env.reset(key), subgoals)
    return reached, final.success


def probe(out: str, episodes: int, seed: int = 7) -> list[dict]:
    """Per member: window reach rate and success, on demo waypoints and on its own subgoals."""
    trainer, state, record, chunk = load_latest(out)
    if state.demo_buffer is None or state.high is None:
        raise UsageError("probe_subgoals needs a hierarchical run with a demonstration")
    env = trainer.env
    k, n = env.subgoal_period, env.num_subgoals

    @jax.jit
    def member(one: pj.TrainState, keys: jax.Array) -> dict:
        waypoints = one.demo_buffer.data.ag[0, k : n * k + 1 : k]  # [n, goal]
        reached, success = jax.vmap(lambda kk: follow(trainer, one, waypoints, kk))(keys)
        eps = jax.vmap(lambda kk: trainer.episode(one, kk, True))(keys)
        own, gap = hierarchy.subgoal_progress(eps, k, env.compute_reward)
        return {
            "demo_waypoints_reached_per_window": reached.mean(0),
            "success_following_demo_waypoints": success.mean(),
            "own_subgoals_reached": own.mean(),
            "own_subgoal_distance_m": gap.mean(),
            "success_own_high_level": eps.success.mean(),
        }

    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    rows = []
    for j, (variant, member_seed) in enumerate(record["members"]):
        got = jax.device_get(member(jax.tree.map(lambda x, j=j: x[j], state), keys))
        per_window = np.asarray(got.pop("demo_waypoints_reached_per_window"))
        rows.append(
            {
                "variant": variant,
                "seed": member_seed,
                "env_steps": chunk * trainer.env_steps_per_chunk,
                "demo_waypoints_reached": float(per_window.mean()),
                "demo_waypoints_reached_per_window": per_window.round(3).tolist(),
                **{name: float(v) for name, v in got.items()},
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = probe_parser("probe_subgoals", __doc__)
    parser.add_argument("--episodes", type=int, default=8)
    args = parser.parse_args(argv)
    write_rows(probe(args.run, args.episodes), args.out)
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
