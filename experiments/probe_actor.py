"""Actor saturation probe: where does a trained low-level actor sit in its tanh's flat tails?

For each member of a run directory's last checkpoint, the low-level actor's pre-tanh means and
unclipped log-stds are read on agent states (a sample of the low-level buffer, with the goals
stored there) and on every step of the run's demonstration (with its goal), together with how
many of each state's normalised inputs sit at the normaliser's clip. A healthy actor keeps
|pre-tanh mean| within a few units; one whose entropy has collapsed (RESULTS.md, pick and
place) shows means in the hundreds, and this says on which states. It also splits the SAC
actor loss's gradient on the output layer's bias into its entropy and Q terms, per action
dimension, for the mean and the log-std halves: a negative log-std entry means that term
pushes the std up.

    python -m experiments.probe_actor --run runs/pick_place/hier --states 4096
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import piper_jax as pj
from experiments.evaluate_run import load_latest, probe_parser, sample_states, write_rows
from piper_jax import sac
from piper_jax.networks import Actor

PERCENTILES = (1, 25, 50, 75, 99)


def _read(spec: sac.SACSpec, member: pj.TrainState, obs, goal) -> dict:
    """Pre-tanh means, unclipped log-stds and clipped-input counts of the actor on (obs, goal)."""
    raw = Actor(spec.hidden, spec.action_size, spec.activation, -np.inf, np.inf)
    x = sac.preprocess(spec, member.low.normalizer, obs, goal)
    mean, log_std = raw.apply(member.low.actor, x)
    mean, log_std, x = np.asarray(mean), np.asarray(log_std), np.asarray(x)
    return {
        "mean": mean,
        "log_std": log_std,
        "clipped": (np.abs(x) >= spec.norm_clip).sum(-1),
        "clipped_dims": sorted(set(np.nonzero(np.abs(x) >= spec.norm_clip)[1].tolist())),
    }


def _summary(read: dict) -> dict:
    mean = read["mean"]
    return {
        "states": int(mean.shape[0]),
        "pre_tanh_percentiles": np.percentile(mean, PERCENTILES, axis=0).T.round(2).tolist(),
        "log_std_percentiles": np.percentile(read["log_std"], PERCENTILES, axis=0)
        .T.round(2)
        .tolist(),
        "share_abs_mean_above_5": float(np.mean(np.abs(mean) > 5)),
        "share_states_with_clipped_input": float(np.mean(read["clipped"] > 0)),
        "clipped_input_dims": read["clipped_dims"],
    }


def loss_term_gradients(
    spec: sac.SACSpec, level: sac.SACState, obs, goal, weight=1.0, samples: int = 8
) -> dict:
    """Gradient of the SAC actor loss's two terms (`alpha logp`, `-min Q`, each times `weight`,
    the SAC part's weight in the level's loss) on the actor's output-layer bias, averaged over
    action samples."""
    x = sac.preprocess(spec, level.normalizer, obs, goal)
    alpha = jnp.exp(level.log_alpha)

    def terms(params, key):
        *_, logp, q = sac.policy_sample(spec, params, level.critic, x, key)
        return {"entropy": weight * jnp.mean(alpha * logp), "q": weight * jnp.mean(-q)}

    def output_bias(tree):
        paths = jax.tree_util.tree_leaves_with_path(tree)
        biases = [v for _, v in paths if v.ndim == 1 and v.shape[0] == 2 * spec.action_size]
        return biases[-1]

    keys = jax.random.split(jax.random.PRNGKey(0), samples)
    out = {}
    for name in ("entropy", "q"):

        def term(params, key, name=name):
            return terms(params, key)[name]

        grads = [output_bias(jax.grad(term)(level.actor, k)) for k in keys]
        g = np.mean(np.asarray(grads), axis=0)
        out[name] = {
            "mean_bias": g[: spec.action_size].tolist(),
            "log_std_bias": g[spec.action_size :].tolist(),
        }
    return out


def probe(out: str, states: int = 4096, seed: int = 0) -> list[dict]:
    """One row per member: percentiles per action dimension on agent and demo states, and per
    demo step its largest |pre-tanh mean| and number of clipped inputs."""
    trainer, state, record, chunk = load_latest(out)
    spec = trainer.parts.low_spec
    rng = np.random.default_rng(seed)
    rows = []
    for j, (variant, s) in enumerate(tuple(m) for m in record["members"]):
        member = jax.tree.map(lambda a, j=j: a[j], state)
        row = {"variant": variant, "seed": s, "chunk": chunk}
        if member.low_buffer is not None and int(member.low_buffer.size) > 0:
            data, n = member.low_buffer.data, int(member.low_buffer.size)
            obs, goal = sample_states(data.obs[:n, :-1], data.goal[:n], states, rng)
            row["agent"] = _summary(_read(spec, member, obs, goal))
            # the SAC terms are weighted in the low level's loss only where it has the BC term
            has_bc = trainer.config.low_learns_from_demo
            weight = member.hparams.actor_loss_weight_with_demo if has_bc else 1.0
            row["agent_loss_term_gradients"] = loss_term_gradients(
                spec, member.low, obs, goal, weight
            )
        if member.demo_buffer is not None:
            demo = member.demo_buffer.data
            read = _read(spec, member, demo.obs[0, :-1], demo.goal[0])
            row["demo"] = _summary(read)
            row["demo_per_step"] = [
                {"max_abs_pre_tanh": round(float(m), 1), "clipped_inputs": int(c)}
                for m, c in zip(np.abs(read["mean"]).max(-1), read["clipped"], strict=True)
            ]
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = probe_parser("probe_actor", __doc__)
    parser.add_argument("--states", type=int, default=4096, help="agent states to sample")
    args = parser.parse_args(argv)
    write_rows(probe(args.run, args.states), args.out)
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
