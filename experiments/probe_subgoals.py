"""Subgoal feasibility probe: can a trained low level reach subgoals that are known to be reachable?

For each member of a run directory's last checkpoint, the low-level policy (deterministic) is
given, window by window, the achieved goals of the run's own scripted demonstration at the end
of each k-step window: subgoals that the demo reached in k steps from where it stood. It is
compared with the same low level under the run's trained high level. If the low level reaches
the demo's waypoints but not the high level's subgoals, the subgoals are the problem; if it
reaches neither, the low level is. The demo's waypoints are followed from the demo's own start
(the reset key it was recorded from), so any start distribution works; the high level's
subgoals are measured on `--episodes` fresh episodes. Every evaluation of training reports the
demo part too (`eval_demo_waypoints_reached`, `eval_demo_follow_success` in metrics.jsonl).

    python -m experiments.probe_subgoals --run runs/pick_place/hier --episodes 8
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import piper_jax as pj
from experiments.errors import UsageError
from experiments.evaluate_run import load_latest, probe_parser, write_rows
from piper_jax import hierarchy


def probe(out: str, episodes: int, seed: int = 7) -> list[dict]:
    """Per member: window reach rate and success, on demo waypoints and on its own subgoals."""
    trainer, state, record, chunk = load_latest(out)
    if trainer.follow_demo is None:
        raise UsageError("probe_subgoals needs a hierarchical run with a demonstration")
    env = trainer.env

    @jax.jit
    def member(one: pj.TrainState, keys: jax.Array) -> dict:
        reached, success = trainer.follow_demo(one)  # deterministic: one episode tells it all
        eps = jax.vmap(lambda kk: trainer.episode(one, kk, True))(keys)
        own, gap = hierarchy.subgoal_progress(eps, env.subgoal_period, env.compute_reward)
        return {
            "demo_waypoints_reached_per_window": reached.astype(jnp.float32),
            "success_following_demo_waypoints": success.astype(jnp.float32),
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
