"""High-level critic probe: does a trained high level's critic tell its subgoals apart?

For each member of a run directory's last checkpoint, `--states` high-level states (each with
its episode's task goal) are drawn from the high-level buffer. At each, the high critic (the
smaller of its twins) is read at the actor's deterministic subgoal and at `--actions` subgoals
drawn uniformly from the normalised subgoal box [-1, 1]^d:

- `q_actor` and `q_uniform`: the mean Q at the actor's subgoal and over the uniform ones;
- `q_spread_std` and `q_spread_range`: how much Q varies over the uniform subgoals within one
  state (the standard deviation, and the largest minus the smallest), averaged over states;
- `actor_beats_uniform`: the share of states where the actor's subgoal scores above the
  uniform subgoals' median;
- `q_local_range`: the largest minus the smallest Q over `--actions` subgoals within
  `--radius` (in the box's units, per dimension) of the actor's, averaged over states: how
  sharply the critic tells the actor's subgoal from its neighbours, which is what SAC's
  entropy term trades against;
- `actor_entropy`: the high actor's mean sampled -log pi on those states (near d log 2 = 2.08
  for three dimensions when it draws uniformly);
- `loss_term_gradients`: the SAC actor loss's entropy and Q terms' gradients on the actor's
  output-layer bias, per subgoal dimension (`probe_actor`'s split, on the high level; the
  high level's action L2 term, 0 by default, is left out).

With SAC's entropy weight fixed, a critic flatter around the actor's subgoal (a smaller
`q_local_range`) lets the entropy term hold a wider high policy: RESULTS.md reads HAC's high
level spreading out on push and hollow that way. Near the box's edge the local subgoals are
clipped onto it, which shrinks `q_local_range` for an actor whose subgoals sit there. For RAPS
the high action is a primitive's choice and parameters, not a subgoal; the numbers still read
its critic over that action box.

    python -m experiments.probe_high_critic --run runs/push/hac --states 1024 --radius 0.1
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import piper_jax as pj
from experiments.errors import UsageError
from experiments.evaluate_run import load_latest, probe_parser, sample_states, write_rows
from experiments.probe_actor import loss_term_gradients
from piper_jax import sac


def high_states(member: pj.TrainState, states: int, rng: np.random.Generator):
    """`states` (obs, task goal) rows drawn from the member's high-level buffer, where the high
    level set a subgoal (not the episodes' last observation)."""
    data, n = member.high_buffer.data, int(member.high_buffer.size)
    obs = np.asarray(data.obs[:n, :-1])  # [episodes, windows, obs]
    task_goal = np.asarray(data.desired_goal[:n])[:, None]
    goal = np.broadcast_to(task_goal, (*obs.shape[:2], task_goal.shape[-1]))
    return sample_states(obs, goal, states, rng)


def critic_reads(
    spec: sac.SACSpec,
    level: sac.SACState,
    obs,
    goal,
    actions: int,
    radius: float,
    key: jax.Array,
) -> dict:
    """Q at the actor's subgoal, at `actions` uniform subgoals and at `actions` subgoals within
    `radius` of the actor's, per state, and the actor's sampled entropy there."""
    k_uniform, k_local, k_sample = jax.random.split(key, 3)
    x = sac.preprocess(spec, level.normalizer, obs, goal)
    mean, _, _, logp, _ = sac.policy_sample(spec, level.actor, level.critic, x, k_sample)
    q_at = jax.vmap(lambda a: spec.critic_net.apply(level.critic, x, a).min(-1))
    q_actor = q_at(jnp.tanh(mean)[None])[0]
    uniform = jax.random.uniform(
        k_uniform, (actions, *mean.shape), minval=-1.0, maxval=1.0, dtype=mean.dtype
    )
    q_uniform = q_at(uniform)
    nudge = jax.random.uniform(k_local, uniform.shape, minval=-radius, maxval=radius)
    q_local = q_at(jnp.clip(jnp.tanh(mean) + nudge, -1.0, 1.0))
    return {
        "q_actor": np.asarray(q_actor),
        "q_uniform": np.asarray(q_uniform).T,  # [states, actions]
        "q_local": np.asarray(q_local).T,
        "entropy": float(-np.mean(np.asarray(logp))),
    }


def summarise(read: dict) -> dict:
    """The per-member numbers the module docstring names."""
    q_actor, q_uniform = read["q_actor"], read["q_uniform"]
    return {
        "states": int(q_actor.shape[0]),
        "q_actor": float(q_actor.mean()),
        "q_uniform": float(q_uniform.mean()),
        "q_spread_std": float(q_uniform.std(axis=1).mean()),
        "q_spread_range": float((q_uniform.max(axis=1) - q_uniform.min(axis=1)).mean()),
        "actor_beats_uniform": float(np.mean(q_actor > np.median(q_uniform, axis=1))),
        "q_local_range": float((read["q_local"].max(axis=1) - read["q_local"].min(axis=1)).mean()),
        "actor_entropy": read["entropy"],
    }


def probe(
    out: str, states: int = 1024, actions: int = 64, radius: float = 0.1, seed: int = 0
) -> list[dict]:
    """One row per member of the run's last checkpoint."""
    trainer, state, record, chunk = load_latest(out)
    spec = trainer.parts.high_spec
    if spec is None:
        raise UsageError("probe_high_critic needs a hierarchical run (a high-level critic)")
    rng, key = np.random.default_rng(seed), jax.random.PRNGKey(seed)
    rows = []
    for j, (variant, s) in enumerate(tuple(m) for m in record["members"]):
        member = jax.tree.map(lambda a, j=j: a[j], state)
        row = {"variant": variant, "seed": s, "chunk": chunk}
        if int(member.high_buffer.size) == 0:
            rows.append(row)
            continue
        obs, goal = high_states(member, states, rng)
        read = critic_reads(spec, member.high, obs, goal, actions, radius, key)
        row.update(summarise(read))
        row["loss_term_gradients"] = loss_term_gradients(spec, member.high, obs, goal)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = probe_parser("probe_high_critic", __doc__)
    parser.add_argument("--states", type=int, default=1024, help="high-level states to sample")
    parser.add_argument(
        "--actions", type=int, default=64, help="uniform and local subgoals per state"
    )
    parser.add_argument(
        "--radius", type=float, default=0.1, help="half-width of the actor's neighbourhood"
    )
    args = parser.parse_args(argv)
    write_rows(probe(args.run, args.states, args.actions, args.radius), args.out)
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
