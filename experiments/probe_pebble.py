"""PEBBLE reward probe: does the learned reward rank what the policy now does as the teacher would?

Training logs the ensemble's agreement with the scripted teacher on its own labelled pairs,
the pairs it was fitted to (chosen by the members' disagreement). For each seed of a run
directory's last checkpoint this probe scores the ensemble's mean reward on `--episodes` of the
low buffer's episodes: the latest (what the policy does now; the ensemble stops learning once
its label budget is spent), or those from the `--first-episode`-th oldest the ring holds on (0:
the run's first, if the ring never wrapped):

- `training_pairs_agreement`: on every labelled pair (training logs each member's accuracy on
  its own batch of them, averaged over members);
- `fresh_pairs_agreement`: on `--pairs` segment pairs drawn at random from the chosen episodes
  and labelled by the teacher (larger dense return wins; ties left out);
- `labels_by_start`: the share of those pairs whose teacher label names the segment whose first
  step is nearer its goal (the larger dense reward there), and `start_variance_share`: how much
  of the variance of the pairs' return differences that first step explains (segment length x
  its reward's difference): how much of a label is where the segments start, not what they do;
- `step_reward_corr` and `within_episode_corr`: the Pearson correlation of the ensemble's
  per-step reward with the env's dense reward over every step of the chosen episodes, pooled,
  and within each episode (the mean over episodes), which is what a policy learns from: which
  of this episode's actions bring the goal closer.

The ensemble reads its inputs through the low level's running normaliser, which moves on after
the ensemble stops learning; `--normalizer-run DIR` scores it through another run's normaliser
instead (the same command stopped when its labels were spent, say), to tell that drift apart.

    python -m experiments.probe_pebble --run runs/maze/pebble_dense --out probe.json
    python -m experiments.probe_pebble --run runs/maze/pebble_dense --first-episode 0 --episodes 100
    python -m experiments.probe_pebble --run runs/maze/pebble_dense --normalizer-run runs/early
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

import piper_jax as pj
from experiments.errors import UsageError
from experiments.evaluate_run import load_latest, probe_parser, write_rows
from piper_jax import pebble, sac
from piper_jax.buffers import BufferState
from piper_jax.preferences import accuracy


def pearson(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson's r of two flat arrays; nan where either is constant."""
    x, y = x - x.mean(), y - y.mean()
    scale = np.sqrt((x * x).sum() * (y * y).sum())
    return float((x * y).sum() / scale) if scale > 0 else float("nan")


def within_corr(x: np.ndarray, y: np.ndarray) -> float:
    """The mean over rows of the Pearson correlation of `x[i]` with `y[i]`; rows where either
    is constant are left out (nan if every row is)."""
    r = np.array([pearson(a, b) for a, b in zip(x, y, strict=True)])
    return float(np.nanmean(r)) if np.isfinite(r).any() else float("nan")


def start_terms(
    first: pebble.Segments, second: pebble.Segments, label: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """How much of the teacher's `label`s is where the segments start: the share of decided
    pairs whose preferred segment has the larger first-step reward, and the share of the
    return differences' variance that the first step's reward, held for the whole segment,
    explains."""
    r1, r2 = first.reward[:, 0], second.reward[:, 0]
    held = first.reward.shape[1] * (r1 - r2)
    total = first.dense_return - second.dense_return
    return accuracy(r1, r2, label), held.var() / jnp.maximum(total.var(), 1e-12)


def episode_slots(buf: BufferState, count: int, first: int | None = None) -> jax.Array:
    """The ring's slot indices of `count` of its episodes in the order they were written: from
    the `first`-th oldest it holds, or the latest `count` (None); -1 past the newest."""
    oldest = (buf.insert_pos - buf.size) % buf.capacity
    start = jnp.maximum(buf.size - count, 0) if first is None else first
    order = start + jnp.arange(min(count, buf.capacity))
    return jnp.where(order < buf.size, (oldest + order) % buf.capacity, -1)


def probe(
    out: str,
    pairs: int,
    episodes: int,
    first: int | None = None,
    normalizer_run: str | None = None,
    seed: int = 11,
) -> list[dict]:
    """Per seed: the ensemble's agreement with the teacher and its reward's correlation with
    the dense reward, on `episodes` episodes from the `first`-th oldest (None: the latest),
    through the normaliser of `normalizer_run`'s last checkpoint if given (else its own)."""
    trainer, state, record, chunk = load_latest(out)
    spec, low_spec = trainer.parts.pebble_spec, trainer.parts.low_spec
    if spec is None:
        raise UsageError(f"{out!r} is not a PEBBLE run (--variant pebble_dense)")
    held = int(np.min(np.asarray(state.low_buffer.size)))
    if held == 0:
        raise UsageError(f"{out!r}: its last checkpoint holds no episodes yet")
    if first is not None and first >= held:
        raise UsageError(f"--first-episode {first}: the ring holds {held} episodes")
    normalizer = state.low.normalizer
    if normalizer_run is not None:
        _, other, other_record, _ = load_latest(normalizer_run)
        if other_record["members"] != record["members"]:
            raise UsageError(f"{normalizer_run!r} has other seeds than {out!r}")
        normalizer = other.low.normalizer

    @jax.jit
    def member(one: pj.TrainState, norm, key: jax.Array) -> dict:
        inputs = functools.partial(sac.preprocess_with_action, low_spec, norm)  # as training's
        ens = lambda o, g, a: pebble.reward(spec, one.pebble.params, inputs(o, g, a))

        def ret(o, g, a):
            """The ensemble-mean return of a segment batch."""
            return pebble.member_returns(spec, one.pebble.params, inputs, o, g, a).mean(0)

        lab = one.pebble.labels
        r1 = ret(lab.data.obs1, lab.data.goal1, lab.data.action1)
        r2 = ret(lab.data.obs2, lab.data.goal2, lab.data.action2)
        filled = jnp.arange(lab.capacity) < lab.size
        label = jnp.where(filled, lab.data.label, 0.5)  # empty slots count as ties: left out
        trained = accuracy(r1, r2, label)
        # fresh pairs from the chosen episodes, labelled by the teacher
        slots = episode_slots(one.low_buffer, episodes, first)
        n = jnp.sum(slots >= 0)  # the held ones come first
        k1, k2, k3, k4 = jax.random.split(key, 4)
        pick = lambda k: slots[jax.random.randint(k, (pairs,), 0, n)]
        seg1 = pebble.segments_of(k1, one.low_buffer, pick(k2), spec.segment)
        seg2 = pebble.segments_of(k3, one.low_buffer, pick(k4), spec.segment)
        f1, f2 = ret(seg1.obs, seg1.goal, seg1.action), ret(seg2.obs, seg2.goal, seg2.action)
        label = pebble.teacher_label(seg1, seg2)
        fresh = accuracy(f1, f2, label)
        by_start, start_share = start_terms(seg1, seg2, label)
        # every step of the chosen episodes: the learned reward and the dense one the teacher
        # reads (the env runs with reward_type="dense" for PEBBLE)
        d = jax.tree.map(lambda x: x[jnp.maximum(slots, 0)], one.low_buffer.data)
        learned = ens(d.obs[:, :-1], d.goal, d.action)
        return {
            "trained": trained,
            "fresh": fresh,
            "by_start": by_start,
            "start_share": start_share,
            "learned": learned,
            "dense": d.reward,
            "n": n,
        }

    keys = jax.random.split(jax.random.PRNGKey(seed), len(record["members"]))
    rows = []
    for j, (variant, member_seed) in enumerate(record["members"]):
        mine = lambda tree, j=j: jax.tree.map(lambda x: x[j], tree)
        got = jax.device_get(member(mine(state), mine(normalizer), keys[j]))
        n = int(got["n"])
        learned, dense = np.asarray(got["learned"])[:n], np.asarray(got["dense"])[:n]
        rows.append(
            {
                "variant": variant,
                "seed": member_seed,
                "env_steps": chunk * trainer.env_steps_per_chunk,
                "first_episode": first,
                "normalizer_run": normalizer_run,
                "episodes": n,
                "labels": int(state.pebble.labels.size[j]),
                "training_pairs_agreement": float(got["trained"]),
                "fresh_pairs_agreement": float(got["fresh"]),
                "labels_by_start": float(got["by_start"]),
                "start_variance_share": float(got["start_share"]),
                "step_reward_corr": pearson(learned.ravel(), dense.ravel()),
                "within_episode_corr": within_corr(learned, dense),
                "learned_reward_mean": float(learned.mean()),
                "learned_reward_std": float(learned.std()),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = probe_parser("probe_pebble", __doc__)
    parser.add_argument("--pairs", type=int, default=2000, help="fresh segment pairs")
    parser.add_argument("--episodes", type=int, default=200, help="episodes to read")
    parser.add_argument(
        "--first-episode",
        type=int,
        default=None,
        help="read from the first-episode-th oldest held episode on (default: the latest)",
    )
    parser.add_argument(
        "--normalizer-run",
        default=None,
        help="score through this run's last normaliser (same seeds), e.g. the run stopped early",
    )
    args = parser.parse_args(argv)
    if args.episodes < 1 or (args.first_episode is not None and args.first_episode < 0):
        parser.error("--episodes must be positive and --first-episode not negative")
    rows = probe(args.run, args.pairs, args.episodes, args.first_episode, args.normalizer_run)
    write_rows(rows, args.out)
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
