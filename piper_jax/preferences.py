"""PIPER's reward learning: trajectory pairs, hindsight goals, primitive-in-the-loop labels with
the low-level value regulariser, the Bradley-Terry loss and the reward model with its target.

A preference batch is built from two trajectories per pair and one goal that scores both:

    r_total(step i) = r_sparse(achieved goal after step i, goal) + alpha * V_L(s_i, g_i)
    y = 1 if sum r_total(sigma1) > sum r_total(sigma2), 0 if smaller, 0.5 on a tie   (Eq. 11)
    P[sigma1 > sigma2] = softmax(sum_i r_hat(s_i, goal, g_i))                      (Eq. 1)
    loss = -(y log P1 + (1 - y) log P2)                                            (Eq. 2)

The hierarchical agent's trajectories are high-level episodes (s_t, g_t every k steps); the flat
RFLAT agent's are low-level episodes (s_t, a_t every step) with no value term.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from piper_jax import buffers, optim
from piper_jax.buffers import BufferState
from piper_jax.networks import RewardModel


@struct.dataclass
class RewardState:
    """Reward-model parameters, their target copy and the optimiser state."""

    params: Any
    target_params: Any
    opt: Any


@struct.dataclass
class Trajectories:
    """A batch of trajectory segments in the form the labeller and the loss read."""

    obs: jax.Array  # [B, L, obs]
    action: jax.Array  # [B, L, a]: normalised subgoals (hierarchical) or env actions (flat)
    subgoal: jax.Array  # [B, L, goal]: the low level's goal at each step (for V_L)
    ag_after: jax.Array  # [B, L, goal]: achieved goal at the end of each step
    desired_goal: jax.Array  # [B, goal]


@struct.dataclass
class PreferenceBatch:
    """Pairs of segments, the goal scoring both, and the labels."""

    first: Trajectories  # [P, L, ...]
    second: Trajectories
    goal: jax.Array  # [P, goal]
    label: jax.Array  # [P]: 1 = first preferred, 0 = second, 0.5 = tie
    sparse_label: jax.Array  # [P]: the label of the sparse return alone (alpha = 0)
    alpha_term: jax.Array  # [P]: mean |alpha * sum V_L| over the two trajectories


@dataclasses.dataclass(frozen=True)
class RewardSpec:
    """Static description of the reward model and its inputs."""

    hidden: tuple[int, ...]
    activation: str
    in_size: int  # preprocessed [obs, goal] + action
    dtype: str = "float32"

    @property
    def net(self) -> RewardModel:
        return RewardModel(self.hidden, self.activation, jnp.dtype(self.dtype))


def init(spec: RewardSpec, key: jax.Array) -> RewardState:
    params = spec.net.init(key, jnp.zeros((1, spec.in_size)))
    return RewardState(params=params, target_params=params, opt=optim.init(params))


def high_level_trajectories(
    buf: BufferState,
    ep: jax.Array,
    start: jax.Array,
    length: int,
    k: int,
    centre: jax.Array,
    half: jax.Array,
) -> Trajectories:
    """Segments of `length` high-level steps of episodes `ep` from step `start`."""
    d = buf.data
    steps = start[:, None] + jnp.arange(length)[None, :]  # [B, L]
    e = ep[:, None]
    action = d.subgoal_action[e, steps]
    return Trajectories(
        obs=d.obs[e, steps],
        action=action,
        subgoal=centre + half * action,
        ag_after=d.ag[e, (steps + 1) * k],  # the state after the k low steps of step i
        desired_goal=d.desired_goal[ep],
    )


def flat_trajectories(
    buf: BufferState, ep: jax.Array, start: jax.Array, length: int
) -> Trajectories:
    """Segments of `length` low-level steps (RFLAT)."""
    d = buf.data
    steps = start[:, None] + jnp.arange(length)[None, :]
    e = ep[:, None]
    return Trajectories(
        obs=d.obs[e, steps],
        action=d.action[e, steps],
        subgoal=d.goal[e, steps],
        ag_after=d.ag[e, steps + 1],
        desired_goal=d.goal[ep, 0],
    )


def hindsight_goal(
    key: jax.Array,
    first: Trajectories,
    second: Trajectories,
    buffer_goals: jax.Array,
    relabel_prob: jax.Array,
) -> jax.Array:
    """One goal per pair: an achieved goal of either trajectory (probability `relabel_prob`),
    else a desired goal drawn from the buffer."""
    k_pick, k_step, k_relabel = jax.random.split(key, 3)
    pairs, length = first.ag_after.shape[:2]
    which = jax.random.bernoulli(k_pick, 0.5, (pairs,))
    step = jax.random.randint(k_step, (pairs,), 0, length)
    rows = jnp.arange(pairs)
    achieved = jnp.where(which[:, None], second.ag_after[rows, step], first.ag_after[rows, step])
    relabel = jax.random.uniform(k_relabel, (pairs,)) < relabel_prob
    return jnp.where(relabel[:, None], achieved, buffer_goals)


def pil_label(total_first: jax.Array, total_second: jax.Array) -> jax.Array:
    """1 where the first return is larger, 0 where smaller, 0.5 on a tie."""
    return jnp.where(
        total_first > total_second, 1.0, jnp.where(total_first < total_second, 0.0, 0.5)
    )


def label_pairs(
    first: Trajectories,
    second: Trajectories,
    goal: jax.Array,
    reward_fn: Callable[[jax.Array, jax.Array], jax.Array],
    value_fn: Callable[[jax.Array, jax.Array], jax.Array] | None,
    alpha: jax.Array,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(label, sparse-only label, |alpha term|) of each pair under `goal` (Eq. 11)."""

    def totals(traj: Trajectories) -> tuple[jax.Array, jax.Array]:
        sparse = reward_fn(traj.ag_after, goal[:, None, :]).sum(-1)  # [P]
        if value_fn is None:
            return sparse, jnp.zeros_like(sparse)
        value = value_fn(traj.obs, traj.subgoal).sum(-1)  # V_L(s_i, g_i) summed over steps
        return sparse, alpha * value

    s1, v1 = totals(first)
    s2, v2 = totals(second)
    label = pil_label(s1 + v1, s2 + v2)
    return label, pil_label(s1, s2), 0.5 * (jnp.abs(v1) + jnp.abs(v2))


def step_rewards(
    spec: RewardSpec, params: Any, inputs_fn: Callable, traj: Trajectories, goal: jax.Array
) -> jax.Array:
    """r_hat(s_i, goal, a_i) at every step of each segment, `[P, L]`."""
    g = jnp.broadcast_to(goal[:, None, :], (*traj.obs.shape[:2], goal.shape[-1]))
    x = inputs_fn(traj.obs, g, traj.action)
    return spec.net.apply(params, x)


def bradley_terry_loss(
    return_first: jax.Array, return_second: jax.Array, label: jax.Array
) -> jax.Array:
    """Mean cross-entropy of the softmax over the two predicted returns (Eqs. 1-2)."""
    logits = jnp.stack([return_first, return_second], axis=-1)
    logp = jax.nn.log_softmax(logits, axis=-1)
    return -jnp.mean(label * logp[:, 0] + (1.0 - label) * logp[:, 1])


def update(
    spec: RewardSpec,
    state: RewardState,
    batch: PreferenceBatch,
    inputs_fn: Callable,
    lr: jax.Array,
) -> tuple[RewardState, dict]:
    """One gradient step of the reward model on a labelled batch."""

    def loss_fn(params):
        steps1 = step_rewards(spec, params, inputs_fn, batch.first, batch.goal)
        steps2 = step_rewards(spec, params, inputs_fn, batch.second, batch.goal)
        r1, r2 = steps1.sum(-1), steps2.sum(-1)
        return bradley_terry_loss(r1, r2, batch.label), (r1, r2, steps1, steps2)

    (loss, (r1, r2, steps1, steps2)), grads = jax.value_and_grad(loss_fn, has_aux=True)(
        state.params
    )
    params, opt = optim.step(state.params, grads, state.opt, lr)
    metrics = {
        "loss": loss,
        "accuracy": accuracy(r1, r2, batch.label),
        "ties": (batch.label == 0.5).mean(),
        "label_agreement_sparse": (batch.label == batch.sparse_label).mean(),
        "alpha_term": batch.alpha_term.mean(),
        "pred_step_reward": 0.5 * (r1 + r2).mean() / batch.first.obs.shape[1],
        # share of predictions in the tanh's flat tails, where the gradient vanishes: near 1
        # means the model has collapsed (a learning rate too large for its width)
        "saturated": 0.5 * (saturated(steps1) + saturated(steps2)),
    }
    return state.replace(params=params, opt=opt), metrics


def saturated(rewards: jax.Array, level: float = 0.99) -> jax.Array:
    """Share of predicted step rewards with |r_hat| > `level` (tanh output in (-1, 1))."""
    return (jnp.abs(rewards) > level).mean()


def accuracy(return_first: jax.Array, return_second: jax.Array, label: jax.Array) -> jax.Array:
    """Share of the decided pairs (label 0 or 1) whose larger predicted return is the preferred
    one; ties (0.5) are left out."""
    decided = label != 0.5
    correct = ((return_first > return_second) == (label == 1.0)) & decided
    return correct.sum() / jnp.maximum(decided.sum(), 1)


def polyak_update(state: RewardState, polyak: jax.Array) -> RewardState:
    """`target <- polyak * target + (1 - polyak) * online`; polyak 0 gives no target network."""
    target = jax.tree.map(
        lambda t, o: polyak * t + (1.0 - polyak) * o, state.target_params, state.params
    )
    return state.replace(target_params=target)


def sample_pairs(
    key: jax.Array,
    buf: BufferState,
    pairs: int,
    segment: int,
    horizon: int,
    to_trajectories: Callable[[jax.Array, jax.Array], Trajectories],
) -> tuple[Trajectories, Trajectories, jax.Array]:
    """Two segments per pair from uniformly drawn episodes, plus a buffer goal per pair."""
    k1, k2, k3, k4, k5 = jax.random.split(key, 5)
    ep1 = buffers.sample_episode_indices(buf, k1, pairs)
    ep2 = buffers.sample_episode_indices(buf, k2, pairs)
    start1 = jax.random.randint(k3, (pairs,), 0, horizon - segment + 1)
    start2 = jax.random.randint(k4, (pairs,), 0, horizon - segment + 1)
    goal_ep = buffers.sample_episode_indices(buf, k5, pairs)
    return to_trajectories(ep1, start1), to_trajectories(ep2, start2), goal_ep
