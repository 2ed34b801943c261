"""PEBBLE (Lee et al., 2021) on the flat agent, with a scripted teacher on the dense reward.

Pieces, each a pure function:

- **Segments**: `segment` consecutive low-level steps of one buffered episode, (s, g, a) per step
  and the env's dense reward (the env runs with `reward_type="dense"`; only the teacher reads it).
- **Teacher**: prefers the segment with the larger dense return (0.5 on an exact tie), the
  "perfect" scripted teacher of PEBBLE's benchmarks.
- **Reward model**: an ensemble of r_hat(s, g, a) networks (tanh output), each trained with the
  Bradley-Terry cross-entropy on its own uniformly drawn batch of labelled pairs.
- **Query selection by disagreement**: draw `candidates x queries` random pairs, score each by
  the standard deviation over members of P[first preferred], label the `queries` most disputed.
  The pairs come from the `recent` latest episodes (PEBBLE keeps its 100 latest for queries,
  so its labels follow what the policy does now), or from every buffered episode (0).
- **Feedback budget**: at most `budget` labels over the run, `queries` per session; a session
  every `query_every` training steps while budget remains.
- **Relabelling**: the SAC batch's rewards are the ensemble mean at sampling time, which is what
  PEBBLE's relabelling of the whole buffer after each reward update achieves, without the pass.
- **Unsupervised pre-training** (optional): for the first training steps the SAC reward is the
  particle estimate of state entropy, log(1 + distance to the k-th nearest next state in the
  batch) (PEBBLE draws the neighbours from a larger buffer sample; the batch is our sample).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from piper_jax import buffers, optim
from piper_jax.buffers import BufferState
from piper_jax.networks import RewardModel
from piper_jax.preferences import accuracy, bradley_terry_loss, pil_label


@struct.dataclass
class Segments:
    """A batch of low-level segments: `[B, L, ...]`, with the env's dense reward per step and
    the buffer slot each came from."""

    obs: jax.Array
    goal: jax.Array
    action: jax.Array
    reward: jax.Array  # [B, L], what only the teacher reads
    episode: jax.Array  # [B] int32, the low buffer's slot of each segment's episode

    @property
    def dense_return(self) -> jax.Array:
        """Each segment's dense return, `[B]`."""
        return self.reward.sum(-1)


@struct.dataclass
class LabelledPair:
    """One labelled query as the preference buffer stores it (`[L, ...]` per segment)."""

    obs1: jax.Array
    goal1: jax.Array
    action1: jax.Array
    obs2: jax.Array
    goal2: jax.Array
    action2: jax.Array
    label: jax.Array  # 1 = first preferred, 0 = second, 0.5 = tie


@struct.dataclass
class PebbleState:
    """The ensemble, its optimiser states, the labelled pairs and the feedback spent."""

    params: object  # ensemble parameters, leading axis = member
    opt: object
    labels: BufferState  # a ring of LabelledPair of capacity `budget`
    feedback: jax.Array  # int32, labels used so far


@dataclasses.dataclass(frozen=True)
class PebbleSpec:
    """Static settings of PEBBLE's reward learning."""

    hidden: tuple[int, ...]
    activation: str
    in_size: int  # preprocessed [obs, goal] + action
    members: int = 3
    segment: int = 50
    queries: int = 20
    candidates: int = 10  # candidate pairs per query, for disagreement selection
    budget: int = 1000
    recent: int = 0  # query from the latest episodes only (PEBBLE's own: 100); 0 = all
    same_episode: bool = False  # a probe, not PEBBLE: both segments of a pair from one episode
    dtype: str = "float32"

    @property
    def net(self) -> RewardModel:
        return RewardModel(self.hidden, self.activation, jnp.dtype(self.dtype))


def init(spec: PebbleSpec, key: jax.Array, example: LabelledPair) -> PebbleState:
    """A fresh ensemble and an empty preference buffer shaped like `example`."""
    keys = jax.random.split(key, spec.members)
    params = jax.vmap(lambda k: spec.net.init(k, jnp.zeros((1, spec.in_size))))(keys)
    return PebbleState(
        params=params,
        opt=jax.vmap(optim.init)(params),
        labels=buffers.init(example, spec.budget),
        feedback=jnp.int32(0),
    )


def sample_segments(
    key: jax.Array,
    buf: BufferState,
    count: int,
    length: int,
    recent: int = 0,
    episodes: jax.Array | None = None,
) -> Segments:
    """`count` segments of `length` steps from episodes of the low buffer drawn uniformly from
    its `recent` latest (every held one: 0), or from the given `episodes` (`[count]` slots; the
    starts are still drawn from `key`)."""
    k_ep, k_start = jax.random.split(key)
    if episodes is None:
        episodes = buffers.sample_recent_indices(buf, k_ep, count, recent)
    return segments_of(k_start, buf, episodes, length)


def segments_of(key: jax.Array, buf: BufferState, episodes: jax.Array, length: int) -> Segments:
    """One segment of `length` steps from each of the low buffer's `episodes` (`[B]` slot
    indices), each starting at a uniformly drawn step."""
    d = buf.data
    horizon = d.action.shape[1]
    ep = episodes[:, None]
    start = jax.random.randint(key, episodes.shape, 0, horizon - length + 1)
    steps = start[:, None] + jnp.arange(length)[None, :]
    return Segments(
        obs=d.obs[ep, steps],
        goal=d.goal[ep, steps],
        action=d.action[ep, steps],
        reward=d.reward[ep, steps],
        episode=episodes,
    )


def teacher_label(first: Segments, second: Segments) -> jax.Array:
    """The scripted teacher: the larger dense return wins; 0.5 on a tie."""
    return pil_label(first.dense_return, second.dense_return)


def member_returns(spec: PebbleSpec, params, inputs_fn, obs, goal, action) -> jax.Array:
    """Each member's predicted return of each segment, `[members, B]`."""
    x = inputs_fn(obs, goal, action)
    return jax.vmap(lambda p: spec.net.apply(p, x).sum(-1))(params)


def disagreement(spec: PebbleSpec, params, inputs_fn, first: Segments, second: Segments):
    """Std over members of P[first preferred] per pair, `[B]`."""
    r1 = member_returns(spec, params, inputs_fn, first.obs, first.goal, first.action)
    r2 = member_returns(spec, params, inputs_fn, second.obs, second.goal, second.action)
    return jax.nn.sigmoid(r1 - r2).std(axis=0)


def select_queries(scores: jax.Array, queries: int) -> jax.Array:
    """Indices of the `queries` highest disagreement scores."""
    return jax.lax.top_k(scores, queries)[1]


def query(
    spec: PebbleSpec, state: PebbleState, key: jax.Array, buf: BufferState, inputs_fn
) -> tuple[PebbleState, dict]:
    """One feedback session: candidates, disagreement selection, teacher labels, insertion."""
    k1, k2 = jax.random.split(key)
    n = spec.queries * spec.candidates
    first = sample_segments(k1, buf, n, spec.segment, spec.recent)
    # with `same_episode` the second side reuses the first's episodes (same goal and maze), at
    # other windows of them
    same = first.episode if spec.same_episode else None
    second = sample_segments(k2, buf, n, spec.segment, spec.recent, episodes=same)
    scores = disagreement(spec, state.params, inputs_fn, first, second)
    chosen = select_queries(scores, spec.queries)
    pick = lambda seg: jax.tree.map(lambda x: x[chosen], seg)
    first, second = pick(first), pick(second)
    label = teacher_label(first, second)
    pairs = LabelledPair(
        obs1=first.obs,
        goal1=first.goal,
        action1=first.action,
        obs2=second.obs,
        goal2=second.goal,
        action2=second.action,
        label=label,
    )
    state = state.replace(
        labels=buffers.add(state.labels, pairs), feedback=state.feedback + spec.queries
    )
    return state, {"disagreement": scores[chosen].mean(), "ties": (label == 0.5).mean()}


def update(
    spec: PebbleSpec, state: PebbleState, key: jax.Array, batch: int, inputs_fn, lr: jax.Array
) -> tuple[PebbleState, dict]:
    """One Bradley-Terry step per member, each on its own batch of labelled pairs."""

    def member_step(params, opt, k):
        idx = buffers.sample_episode_indices(state.labels, k, batch)
        p = jax.tree.map(lambda x: x[idx], state.labels.data)

        def loss_fn(prm):
            r1 = spec.net.apply(prm, inputs_fn(p.obs1, p.goal1, p.action1)).sum(-1)
            r2 = spec.net.apply(prm, inputs_fn(p.obs2, p.goal2, p.action2)).sum(-1)
            return bradley_terry_loss(r1, r2, p.label), (r1, r2, p.label)

        (loss, (r1, r2, label)), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
        params, opt = optim.step(params, grads, opt, lr)
        return params, opt, loss, accuracy(r1, r2, label)

    keys = jax.random.split(key, spec.members)
    params, opt, loss, acc = jax.vmap(member_step)(state.params, state.opt, keys)
    return state.replace(params=params, opt=opt), {"loss": loss.mean(), "accuracy": acc.mean()}


def reward(spec: PebbleSpec, params, x: jax.Array) -> jax.Array:
    """The ensemble's mean r_hat of preprocessed inputs `x` (`[B, in_size]`)."""
    return jax.vmap(lambda p: spec.net.apply(p, x))(params).mean(axis=0)


def entropy_reward(next_x: jax.Array, k: int = 5) -> jax.Array:
    """PEBBLE's unsupervised reward: log(1 + distance to the k-th nearest neighbour), `[B]`."""
    sq = jnp.sum(next_x**2, axis=-1)
    dist2 = jnp.maximum(sq[:, None] + sq[None, :] - 2.0 * next_x @ next_x.T, 0.0)
    kth = -jax.lax.top_k(-dist2, k + 1)[0][:, -1]  # the k+1-th smallest includes the point
    return jnp.log1p(jnp.sqrt(kth))
