"""RFLAT reward probe: does the learned reward point at the goal on the policy's own episodes?

RFLAT's reward model is fitted to sparse-return preferences between low-level segments, with
hindsight goals. Training logs how well it fits those labels. It does not log whether its
per-step reward, which the flat SAC learns from, rises as the object nears the goal. For each
seed of a run directory's last checkpoint, this probe reads the target reward network (what the
critic's targets use; `--online` reads the trained one) on every step of the low buffer's
`--episodes` latest episodes, and the goal distance d_t = |ag_t - g| of each step's state:

- `learned_reward_mean`, `learned_reward_std`: the reward over every step, pooled, and
  `within_episode_std`: its spread inside one episode (the mean over episodes);
- `distance_corr`: the Pearson correlation of the reward of step t with -d_{t+1}, pooled;
- `moved_share`: the share of episodes whose achieved goal moves more than `--moved` metres
  from where it starts (an episode whose object stays put has a constant d_t, so it can say
  nothing of direction);
- over the moved episodes only, the mean within-episode correlation of the reward with
  -d_{t+1} (`moved_distance_corr`) and with the progress d_t - d_{t+1} (`moved_progress_corr`);
- `success_gap`: the mean reward on steps that end within the success threshold minus the mean
  on the others (nan where no step or every step does).

    python -m experiments.probe_reward --run runs/hollow/rflat --out probe.json
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from experiments.errors import UsageError
from experiments.evaluate_run import load_latest, probe_parser, write_rows
from experiments.probe_pebble import episode_slots, pearson, within_corr
from piper_jax import sac
from piper_jax.reward_learning import make_reward_learner


def moved(ag: np.ndarray, tolerance: float) -> np.ndarray:
    """Per episode (`ag`: [episodes, T + 1, goal]): does the achieved goal ever get farther than
    `tolerance` from where it starts?"""
    return np.linalg.norm(ag - ag[:, :1], axis=-1).max(axis=1) > tolerance


def success_gap(reward: np.ndarray, success: np.ndarray) -> float:
    """Mean `reward` where `success` minus the mean where not; nan without both kinds."""
    if success.all() or not success.any():
        return float("nan")
    return float(reward[success].mean() - reward[~success].mean())


def summarise(reward: np.ndarray, ag: np.ndarray, goal: np.ndarray, threshold: float, tol: float):
    """The probe's numbers for one seed from `reward` [E, T], `ag` [E, T + 1, goal] and `goal`
    [E, T, goal] (the module's docstring names them)."""
    dist = np.linalg.norm(ag - np.concatenate([goal[:, :1], goal], axis=1), axis=-1)  # [E, T+1]
    after, progress = -dist[:, 1:], dist[:, :-1] - dist[:, 1:]
    shifted = moved(ag, tol)
    return {
        "learned_reward_mean": float(reward.mean()),
        "learned_reward_std": float(reward.std()),
        "within_episode_std": float(reward.std(axis=1).mean()),
        "distance_corr": pearson(reward.ravel(), after.ravel()),
        "moved_share": float(shifted.mean()),
        "moved_distance_corr": within_corr(reward[shifted], after[shifted]),
        "moved_progress_corr": within_corr(reward[shifted], progress[shifted]),
        "success_gap": success_gap(reward, dist[:, 1:] <= threshold),
    }


def probe(out: str, episodes: int, tolerance: float = 0.01, online: bool = False) -> list[dict]:
    """Per seed of `out`'s last checkpoint: the learned reward against the goal distance on
    the low buffer's `episodes` latest episodes."""
    trainer, state, record, chunk = load_latest(out)
    low_spec = trainer.parts.low_spec
    if state.reward is None or trainer.parts.high_spec is not None:
        raise UsageError(f"{out!r} is not an RFLAT run (--variant rflat)")
    held = int(np.min(np.asarray(state.low_buffer.size)))
    if held == 0:
        raise UsageError(f"{out!r}: its last checkpoint holds no episodes yet")
    spec = make_reward_learner(trainer.config, trainer.env, low_spec, None).spec
    threshold = trainer.env.distance_threshold

    @jax.jit
    def member(one):
        slots = episode_slots(one.low_buffer, episodes)
        d = jax.tree.map(lambda x: x[jnp.maximum(slots, 0)], one.low_buffer.data)
        x = sac.preprocess_with_action(
            low_spec, one.low.normalizer, d.obs[:, :-1], d.goal, d.action
        )
        params = one.reward.params if online else one.reward.target_params
        return spec.net.apply(params, x), d.ag, d.goal, jnp.sum(slots >= 0)

    rows = []
    for j, (variant, member_seed) in enumerate(record["members"]):
        one = jax.tree.map(lambda x, j=j: x[j], state)
        reward, ag, goal, n = jax.device_get(member(one))
        n = int(n)
        row = summarise(
            np.asarray(reward)[:n], np.asarray(ag)[:n], np.asarray(goal)[:n], threshold, tolerance
        )
        rows.append(
            {
                "variant": variant,
                "seed": member_seed,
                "env_steps": chunk * trainer.env_steps_per_chunk,
                "episodes": n,
                "network": "online" if online else "target",
                **row,
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = probe_parser("probe_reward", __doc__)
    parser.add_argument("--episodes", type=int, default=200, help="latest episodes to read")
    parser.add_argument(
        "--moved", type=float, default=0.01, help="metres an object must move to count as moved"
    )
    parser.add_argument(
        "--online", action="store_true", help="read the trained network, not its target copy"
    )
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.moved <= 0:
        parser.error("--episodes and --moved must be positive")
    write_rows(probe(args.run, args.episodes, args.moved, args.online), args.out)
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
