"""Configuration: a frozen, shape-defining `TrainConfig` and a vmappable `HParams` pytree.

Static settings (network sizes, batch sizes, buffer capacity, number of envs, the variant) shape
the compiled program and live in `TrainConfig`. Values worth sweeping (learning rates, the entropy
coefficient, polyak, relabel probabilities, the value-regulariser weight) live in `HParams`, a
pytree of scalars: vmapping `train` over a batch of `HParams` runs a sweep as one compile.

Target networks follow the released code's convention: `polyak = 0.8` means
`target <- 0.8 * target + 0.2 * online` (the paper's "tau 0.8"), applied after every
`updates_per_episode` gradient steps (`polyak_every="episode"`, the default: the release's one
update per collected episode, whatever `num_envs`), once per training step after all its
gradient steps (`polyak_every="step"`, the quick preset's), after every gradient step
(`polyak_every="grad"`, the form of Algorithm 1), or after every N gradient steps
(`polyak_every=N`: "step" at 32 envs is 320, whatever `num_envs`). `high_polyak_every` paces
the high level's targets (its critic's and the reward model's) apart from the low level's:
"step" by default, so at 32 envs the low level's targets move every 10 gradient steps and the
high level's every 320.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

import jax.numpy as jnp
from flax import struct

# Variants implemented by the trainer; `piper_jax.VARIANTS` lists every known one.
HIERARCHICAL = ("hier", "piper", "piper_no_v", "piper_no_hr", "piper_no_target", "hac", "raps")
FLAT = ("flat", "rflat", "sac_dense", "dac", "pebble_dense")
PIPER_VARIANTS = ("piper", "piper_no_v", "piper_no_hr", "piper_no_target")
PREFERENCE_VARIANTS = (*PIPER_VARIANTS, "rflat")
# Every variant the trainer runs, in the order listings use, with a one-line description
# (`piper-jax variants` prints it).
VARIANT_NOTES: dict[str, str] = {
    "piper": "PIPER: PiL preferences + hindsight goals + value regulariser + target reward",
    "piper_no_v": "PIPER without the value regulariser (alpha = 0)",
    "piper_no_hr": "PIPER without hindsight goals in the preference labels",
    "piper_no_target": "PIPER relabelling with the online reward model (no target network)",
    "hier": "two-level SAC, high level rewarded by the summed sparse env reward",
    "flat": "single-level SAC with hindsight relabelling",
    "rflat": "single-level SAC on a PiL-preference reward model with target network",
    "sac_dense": "single-level SAC on the task's hand-designed dense reward",
    "hac": "HAC: two-level, hindsight actions and goals, subgoal-test penalties",
    "dac": "DAC: single-level SAC on a discriminator's reward (demo vs agent transitions)",
    "raps": "RAPS: the high level picks parameterised primitives, no low-level learner",
    "pebble_dense": "PEBBLE: ensemble reward model from a dense-reward scripted teacher",
}
IMPLEMENTED_VARIANTS = tuple(VARIANT_NOTES)
# The width, in 1/(1-gamma), of a flat level's critic clip for a learned reward when
# `learned_q_clip_scale` is None (see there).
FLAT_LEARNED_Q_CLIP_SCALE = 2.0

# Per-task numbers from the paper (Section 5.1) and the released code (facts file).
TASK_PRESETS: dict[str, dict[str, Any]] = {
    "maze": {"total_env_steps": 675_000, "value_reg_weight": 1e-5, "use_demo": False},
    "pick_place": {"total_env_steps": 150_000, "value_reg_weight": 1e-4, "bc_weight": 0.005},
    "push": {"total_env_steps": 650_000, "value_reg_weight": 1e-4, "bc_weight": 0.0078},
    "hollow": {
        "total_env_steps": 675_000,
        "value_reg_weight": 1e-4,
        "bc_weight": 0.0078,
        "high_batch_size": 100,
        "reward_batch_size": 100,
    },
    "kitchen": {"total_env_steps": 675_000, "value_reg_weight": 1e-6, "bc_weight": 0.001},
}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static, shape-defining settings of one training run (per seed)."""

    task: str = "maze"
    variant: str = "piper"
    env_overrides: tuple[tuple[str, Any], ...] = ()
    # data collection
    num_envs: int = 1  # parallel envs per seed; one episode each per training step
    total_env_steps: int = 675_000  # per seed
    steps_per_chunk: int = 10  # training steps per `run_chunk` (one compiled program)
    warmup_episodes: int = 0  # episodes of uniform random actions before the policies act
    # updates: the paper's ratio is 10 gradient steps per level per episode collected
    updates_per_episode: int = 10
    low_batch_size: int = 1024
    high_batch_size: int = 50  # the release samples the high level with the reward batch size
    buffer_episodes: int = 0  # ring capacity in episodes; 0 = every episode of the run
    # networks
    hidden: tuple[int, ...] = (512, 512, 512)
    activation: str = "relu"
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    log_std_bound: str = "clip"  # "clip" (the release) or "tanh" (smooth: a gradient everywhere)
    # A hinge pull on the low-level (or flat) actor's pre-tanh means: low_mean_l2 times the
    # batch mean (demo rows included) of the summed squares of the part of |mean| beyond
    # low_mean_l2_bound. Push and hollow at the
    # paper's size lost the low-level actor on 1-2 of 5 seeds without it: its pre-tanh means ran
    # to 1e5-1e6 with the log-std at its top, where the Q, BC and L2-action terms have no
    # gradient (tanh is flat) and only the 0.001-weighted entropy term pulls back. With 1e-3
    # beyond 5 (tanh(5) = 0.9999: healthy means of a few units feel nothing) no seed of PIPER or
    # HIER collapsed on push or hollow, and the healthy ones kept their finals (H100,
    # 2026-12-23; RESULTS.md); bound 0, the pull on all of |mean|, shrank the healthy actions
    # and hollow stopped learning. The default since 2026-12-23; low_mean_l2=0 turns it off
    # (runs written before then read back without it: experiments/config_history.py).
    low_mean_l2: float = 1e-3
    low_mean_l2_bound: float = 5.0
    # SAC
    gamma: float = 0.99
    auto_entropy: bool = False
    # The high level's own setting (None: auto_entropy's). A probe of HAC's drift (RESULTS.md):
    # with the weight fixed its high actor's entropy climbs to near uniform on push and hollow.
    high_auto_entropy: bool | None = None
    # Critic targets are clipped to the return range the level's reward implies; a learned reward
    # is only defined up to a shift (Bradley-Terry), so its range can be widened by this factor.
    # None: 2 for a flat level's learned reward (RFLAT, PEBBLE-Dense), 1 elsewhere (the high
    # level's learned reward, SAC-Dense's distances). A flat level whose reward model drifts to
    # the top of (-1, 1) has a soft value of (r + gamma * alpha * H) / (1 - gamma), about 110
    # on the maze, past 1/(1-gamma): at 1 its critic went flat at the clip and RFLAT's maze
    # success fell to 0.02; at 2 it ends at 0.57 (H200, 2026-12-25, RESULTS.md). A number
    # applies to every level it did before (runs written before 2026-12-25 store 1.0).
    learned_q_clip_scale: float | None = None
    # "episode" (the release's ratio), "step" or "grad" (Algorithm 1). "step" at 32 envs per seed
    # moved the targets once per 320 gradient steps and kept FLAT at 0.00 on the kitchen at the
    # paper's size; "episode" solves it (0.99, RESULTS.md, 2026-12-22).
    # An int N: one update per N gradient steps (N must divide a training step's gradient steps).
    polyak_every: str | int = "episode"
    # The high level's critic target and the reward model's target at their own pace (the same
    # values as polyak_every); None: polyak_every's. "step" (the default since 2026-12-22): at
    # 32 envs per seed, per-episode low-level targets under these slow ones gave PIPER the maze
    # (0.66), the kitchen (1.00) and hollow (0.53) at the paper's size, where "episode" for both
    # gave 0.16, 0.04 and 0.10 (RESULTS.md). At 1 env per seed it is the release's pace.
    high_polyak_every: str | int | None = "step"
    norm_eps: float = 0.01
    norm_clip: float = 5.0
    obs_clip: float = 200.0
    # imitation from one scripted demonstration (low level; off for maze)
    use_demo: bool = True
    demo_batch_size: int = 128  # of the low_batch_size samples, this many come from the demo
    demo_candidates: int = 8
    # The scripted demos command exactly +/-1 in some dimensions (the fingers always), where the
    # BC term's optimum is an infinite pre-tanh mean; below 1 the demo's actions are clipped to
    # +/- this when stored (BC targets, Q-filter and critic alike). 1.0: as recorded.
    demo_action_clip: float = 1.0
    # The release adds the demo's transitions to the low level's normaliser statistics when it
    # loads the demo; off, the normaliser sees only the agent's data, so demo states it never
    # visits (a lifted cube) sit at the normaliser's clip.
    demo_in_normalizer: bool = False
    # preferences (PIPER, its ablations and RFLAT)
    reward_batch_size: int = 50  # trajectory pairs per reward-model gradient step
    reward_updates_per_episode: int = 10
    reward_hidden: tuple[int, ...] = (512, 512, 512)
    reward_activation: str = "tanh"  # the paper's list; the release used relu
    segment_length: int = 0  # steps per trajectory segment; 0 = whole episodes
    value_estimate: str = "q1"  # V_L(s, g) as Q1 (release) or "min" of the twin Qs, one a ~ pi_L
    reward_at: str = "current"  # r_hat(s_t, g*, g_t) (paper) or "next": (s_{t+k}, pi_H(s_{t+k}))
    # HAC: the fraction of high-level steps that are subgoal tests
    subgoal_test_fraction: float = 0.3
    # PEBBLE-Dense: ensemble, segments, queries per session, candidate factor, label budget
    pebble_members: int = 3
    pebble_segment: int = 50  # low-level steps per segment (capped at the horizon)
    pebble_queries: int = 20  # labels per feedback session
    pebble_candidates: int = 10  # candidate pairs drawn per label (disagreement selection)
    pebble_feedback: int = 1000  # total label budget
    pebble_query_every: int = 1  # training steps between feedback sessions
    pebble_recent: int = 0  # query from the latest episodes only (PEBBLE's own: 100); 0 = all
    # a probe, not PEBBLE: both segments of a query from one episode (one goal, one maze)
    pebble_same_episode: bool = False
    pebble_unsup_steps: int = 0  # training steps of unsupervised (state-entropy) pre-training
    # numerics: the networks' compute type and XLA's matmul precision for float32 products
    compute_dtype: str = "float32"  # or "bfloat16" (parameters and optimiser stay float32)
    matmul_precision: str = "default"  # "default" (TF32 on Hopper), "high" or "highest"
    # evaluation
    eval_episodes: int = 10  # per seed, deterministic policies, fresh episodes
    # With a demo, each evaluation also runs the low level on the demo's waypoints from the demo's
    # start (one episode per seed; metrics eval_demo_*); off saves its share of the compile.
    eval_demo_follow: bool = True

    @property
    def hierarchical(self) -> bool:
        return self.variant in HIERARCHICAL

    @property
    def learns_reward(self) -> bool:
        return self.variant in PREFERENCE_VARIANTS

    @property
    def discriminator(self) -> bool:
        """DAC: the reward is a discriminator's (demonstration vs agent transitions)."""
        return self.variant == "dac"

    @property
    def primitives(self) -> bool:
        """RAPS: the high level picks hand-designed primitives; no low-level policy learns."""
        return self.variant == "raps"

    @property
    def dense_reward(self) -> bool:
        """SAC-Dense: the env's hand-designed dense reward, read from the buffer."""
        return self.variant == "sac_dense"

    @property
    def low_learns_from_demo(self) -> bool:
        """Whether the low (or flat) level's batches hold demo rows and its actor loss has the
        Q-filtered BC term: `use_demo`, except on the maze (whose demo only seeds DAC) and for
        RAPS (no low-level learner)."""
        return self.use_demo and self.task != "maze" and not self.primitives

    @property
    def pebble(self) -> bool:
        """PEBBLE-Dense: an ensemble reward model from scripted-teacher preferences."""
        return self.variant == "pebble_dense"

    @property
    def flat_learned_reward(self) -> bool:
        """RFLAT and PEBBLE-Dense: one level, rewarded by a learned model."""
        return (self.learns_reward and not self.hierarchical) or self.pebble

    @property
    def reads_q_clip_scale(self) -> bool:
        """Whether one of the method's critics reads a learned (or SAC-Dense's) reward, whose
        clip `q_clip_scale` sets."""
        return self.learns_reward or self.pebble or self.dense_reward

    @property
    def q_clip_scale(self) -> float:
        """How much wider than the reward's own return range the clip of the critic that reads
        a learned (or SAC-Dense's) reward is: `learned_q_clip_scale`, else
        `FLAT_LEARNED_Q_CLIP_SCALE` for a flat learned reward and 1 elsewhere."""
        if self.learned_q_clip_scale is not None:
            return float(self.learned_q_clip_scale)
        return FLAT_LEARNED_Q_CLIP_SCALE if self.flat_learned_reward else 1.0

    def _check_pace(self, name: str, pace: str | int | None) -> None:
        """A target pace names a mode or a whole number of gradient steps that divides each
        training step's gradient steps (the critics' and the reward model's)."""
        if pace is None and name == "high_polyak_every":
            return
        if isinstance(pace, str):
            if pace not in ("step", "episode", "grad"):
                raise ValueError(
                    f"{name}: expected 'step', 'episode', 'grad' or a number of gradient steps, "
                    f"got {pace!r}"
                )
            return
        if isinstance(pace, bool) or not isinstance(pace, int) or pace < 1:
            raise ValueError(f"{name}: expected a mode or a positive int, got {pace!r}")
        checks = [("gradient", self.updates_per_episode)]
        if self.learns_reward:
            checks.append(("reward-model", self.reward_updates_per_episode))
        for what, per_episode in checks:
            steps = per_episode * self.num_envs
            if steps and steps % pace:
                raise ValueError(
                    f"{name}={pace} does not divide the {steps} {what} steps of a training step "
                    f"({per_episode} per episode x {self.num_envs} envs)"
                )

    def validate(self) -> None:
        """Raises ValueError naming the offending field; called before anything compiles."""
        import envs_mjx

        if self.task not in envs_mjx.TASKS:
            raise ValueError(f"task: unknown {self.task!r}; valid: {', '.join(envs_mjx.TASKS)}")
        if self.variant not in IMPLEMENTED_VARIANTS:
            raise ValueError(
                f"variant: {self.variant!r} is not implemented; valid: "
                f"{', '.join(IMPLEMENTED_VARIANTS)}"
            )
        for name, hint in typing.get_type_hints(TrainConfig).items():
            # `--set flag=1` or a hand-edited config would otherwise pass any truthy value
            if hint in (bool, bool | None):
                value = getattr(self, name)
                if not isinstance(value, bool) and not (value is None and hint is not bool):
                    raise ValueError(f"{name}: expected true or false, got {value!r}")
        positive = (
            "num_envs total_env_steps steps_per_chunk updates_per_episode low_batch_size "
            "high_batch_size demo_candidates eval_episodes reward_batch_size "
            "reward_updates_per_episode pebble_members pebble_segment pebble_queries "
            "pebble_candidates pebble_feedback pebble_query_every"
        ).split()
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        for name in (
            "warmup_episodes",
            "buffer_episodes",
            "demo_batch_size",
            "pebble_unsup_steps",
            "pebble_recent",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                raise ValueError(f"{name}: expected a non-negative integer, got {value!r}")
        if self.pebble_queries > self.pebble_feedback:
            raise ValueError("pebble_queries: must not exceed the budget pebble_feedback")
        if self.use_demo and self.demo_batch_size >= self.low_batch_size:
            raise ValueError("demo_batch_size: must be smaller than low_batch_size")
        if not 0.0 < self.demo_action_clip <= 1.0:
            raise ValueError(f"demo_action_clip: expected (0, 1], got {self.demo_action_clip!r}")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError(f"hidden: expected positive layer widths, got {self.hidden!r}")
        if self.activation not in ("relu", "tanh", "elu"):
            raise ValueError(f"activation: expected relu, tanh or elu, got {self.activation!r}")
        if not self.reward_hidden or any(h <= 0 for h in self.reward_hidden):
            raise ValueError(f"reward_hidden: expected positive widths, got {self.reward_hidden!r}")
        if self.reward_activation not in ("relu", "tanh", "elu"):
            raise ValueError(
                f"reward_activation: expected relu, tanh or elu, got {self.reward_activation!r}"
            )
        if self.value_estimate not in ("q1", "min"):
            raise ValueError(f"value_estimate: expected 'q1' or 'min', got {self.value_estimate!r}")
        if self.reward_at not in ("current", "next"):
            raise ValueError(f"reward_at: expected 'current' or 'next', got {self.reward_at!r}")
        if self.segment_length < 0:
            raise ValueError(f"segment_length: expected >= 0, got {self.segment_length!r}")
        if self.compute_dtype not in ("float32", "bfloat16"):
            raise ValueError(
                f"compute_dtype: expected 'float32' or 'bfloat16', got {self.compute_dtype!r}"
            )
        if self.matmul_precision not in ("default", "high", "highest"):
            raise ValueError(
                "matmul_precision: expected 'default', 'high' or 'highest', got "
                f"{self.matmul_precision!r}"
            )
        if self.log_std_bound not in ("clip", "tanh"):
            raise ValueError(
                f"log_std_bound: expected 'clip' or 'tanh', got {self.log_std_bound!r}"
            )
        if not self.low_mean_l2 >= 0.0:
            raise ValueError(f"low_mean_l2: expected >= 0, got {self.low_mean_l2!r}")
        if not self.low_mean_l2_bound >= 0.0:
            raise ValueError(f"low_mean_l2_bound: expected >= 0, got {self.low_mean_l2_bound!r}")
        for name in ("polyak_every", "high_polyak_every"):
            self._check_pace(name, getattr(self, name))
        clip = self.learned_q_clip_scale
        if clip is not None and (
            not isinstance(clip, int | float) or isinstance(clip, bool) or clip <= 0
        ):
            raise ValueError(f"learned_q_clip_scale: expected > 0 or None, got {clip!r}")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma: expected a value in (0, 1), got {self.gamma!r}")
        if self.buffer_episodes and self.buffer_episodes < self.num_envs:
            raise ValueError("buffer_episodes: must hold at least one training step (num_envs)")
        envs_mjx.make(self.task, **dict(self.env_overrides))  # names a bad override

    def with_overrides(self, **changes) -> TrainConfig:
        """A copy with fields replaced; unknown field names raise ValueError."""
        valid = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - valid)
        if unknown:
            raise ValueError(
                f"unknown config field(s) {unknown}; valid: {', '.join(sorted(valid))}"
            )
        return dataclasses.replace(self, **changes)


@struct.dataclass
class HParams:
    """Vmappable hyper-parameters: every leaf is a scalar array."""

    actor_lr: jnp.ndarray
    critic_lr: jnp.ndarray
    reward_lr: jnp.ndarray
    entropy_coef: jnp.ndarray  # SAC's alpha (fixed unless auto_entropy); not PIPER's alpha
    polyak: jnp.ndarray  # target <- polyak * target + (1 - polyak) * online
    reward_polyak: jnp.ndarray  # the same for the reward model; 0 = no target (piper_no_target)
    relabel_prob: jnp.ndarray  # HER 'future' probability, both levels
    pref_relabel_prob: jnp.ndarray  # hindsight goal probability in preference labels
    value_reg_weight: jnp.ndarray  # PIPER's alpha (primitive-informed regularisation)
    high_action_l2: jnp.ndarray  # L2 penalty on the high level's (normalised) subgoals
    bc_weight: jnp.ndarray  # lambda of the Q-filtered behaviour-cloning term
    actor_loss_weight_with_demo: jnp.ndarray  # SAC actor-loss weight when a demo is used


# Variants that differ from PIPER only in hyper-parameters (one compiled program runs them all).
VARIANT_HPARAMS: dict[str, dict[str, float]] = {
    "piper_no_v": {"value_reg_weight": 0.0},
    "piper_no_hr": {"pref_relabel_prob": 0.0},
    "piper_no_target": {"reward_polyak": 0.0},
    "rflat": {"value_reg_weight": 0.0},
    "sac_dense": {"relabel_prob": 0.0},  # a dense reward needs no hindsight relabelling
    "pebble_dense": {"relabel_prob": 0.0},  # the teacher judged the goals as attempted
}


HPARAM_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(HParams))

# A variant name may carry hyper-parameter values after "@": "piper@value_reg_weight=0.01" is
# PIPER with alpha 0.01 (several comma-joined: "hier@high_action_l2=1,bc_weight=0"). They are
# HParams, so a sweep vmaps such variants into the program of their base variant, one curve each.
VARIANT_SPEC_SEP = "@"


def split_variant(name: str) -> tuple[str, dict[str, float]]:
    """`name`'s base variant and the hyper-parameter values it sets, e.g.
    "piper@value_reg_weight=1e-2" -> ("piper", {"value_reg_weight": 0.01}).

    Raises ValueError for a malformed setting, an unknown key or a value that is not a number.
    """
    base, sep, spec = name.partition(VARIANT_SPEC_SEP)
    if not sep:
        return name, {}
    values: dict[str, float] = {}
    for item in spec.split(","):
        key, eq, text = item.partition("=")
        if not eq or not key:
            raise ValueError(f"variant {name!r}: expected key=value after '@', got {item!r}")
        if key not in HPARAM_FIELDS:
            raise ValueError(
                f"variant {name!r}: {key!r} is not a hyper-parameter; valid: "
                f"{', '.join(sorted(HPARAM_FIELDS))} "
                "(TrainConfig fields change the program: use --set)"
            )
        try:
            values[key] = float(text)
        except ValueError:
            raise ValueError(f"variant {name!r}: {key}={text!r} is not a number") from None
    return base, values


# The reward model's learning rate by its width. The paper gives none and the release reuses the
# critics' 1e-3. Measured on maze (random layouts, CPU and H200, 2026-12-13): at 3 x 512 Adam at
# 1e-3 drives the tanh output into saturation within the first 36k env steps (every prediction
# +-1, loss ln 2 or far above, preference accuracy 0.50 for the whole run), while 1e-4 reaches
# 0.78-0.84 accuracy by 90k; at 2 x 64 1e-3 learns (0.71 at 90k, 0.91 at 675k) and 1e-4 is slow.
WIDE_REWARD_LR, NARROW_REWARD_LR, NARROW_REWARD_WIDTH = 1e-4, 1e-3, 128


def reward_lr_for(reward_hidden: tuple[int, ...]) -> float:
    """The default reward-model learning rate for hidden widths `reward_hidden`."""
    narrow = max(reward_hidden, default=0) <= NARROW_REWARD_WIDTH
    return NARROW_REWARD_LR if narrow else WIDE_REWARD_LR


def default_hparams(
    task: str = "maze",
    variant: str = "piper",
    config: TrainConfig | None = None,
    **overrides: float,
) -> HParams:
    """The paper's hyper-parameters for `task` and `variant`, with `overrides` applied.

    `config` sets what depends on network sizes (the reward model's learning rate); without it
    the paper's 3 x 512 networks are assumed.
    """
    preset = TASK_PRESETS.get(task, {})
    reward_hidden = tuple(config.reward_hidden) if config is not None else (512, 512, 512)
    values = {
        "actor_lr": 1e-3,
        "critic_lr": 1e-3,
        "reward_lr": reward_lr_for(reward_hidden),
        "entropy_coef": 0.05,
        "polyak": 0.8,
        "reward_polyak": 0.8,
        "relabel_prob": 0.8,
        # The paper (Sec. 4.2) scores every preference pair with a hindsight goal from the two
        # trajectories; the release does so with probability 0.8 (`--set pref_relabel_prob=0.8`).
        # With 0.8 a fifth of the pairs are scored on a desired goal neither reaches, tie, and
        # are decided by the value term alone (RESULTS.md, kitchen at the middle size).
        "pref_relabel_prob": 1.0,
        "value_reg_weight": preset.get("value_reg_weight", 1e-5),
        "high_action_l2": 0.0,
        "bc_weight": preset.get("bc_weight", 0.0),
        "actor_loss_weight_with_demo": 0.001,
    }
    unknown = sorted(set(overrides) - set(values))
    if unknown:
        raise ValueError(f"unknown hparam(s) {unknown}; valid: {', '.join(sorted(values))}")
    base, spec = split_variant(variant)
    values.update(VARIANT_HPARAMS.get(base, {}))
    values.update(overrides)
    values.update(spec)  # the variant's own values are the most specific: they win over --set
    return HParams(**{k: jnp.asarray(v, jnp.float32) for k, v in values.items()})


def task_config(task: str, variant: str = "piper", **changes: Any) -> TrainConfig:
    """The paper's settings for `task` (budget, batch sizes, demo use), then `changes`."""
    preset = {
        k: v
        for k, v in TASK_PRESETS.get(task, {}).items()
        if k in {f.name for f in dataclasses.fields(TrainConfig)}
    }
    base = split_variant(variant)[0]
    return TrainConfig(task=task, variant=base, **preset).with_overrides(**changes)


# Easy settings of the quick preset, where a short CPU run shows learning.
QUICK_ENV_OVERRIDES: dict[str, tuple[tuple[str, Any], ...]] = {
    "maze": (("layout", "open"), ("goal_radius_cells", 3)),
}


def quick_config(task: str = "maze", variant: str = "piper", **changes: Any) -> TrainConfig:
    """A CPU-friendly setting: small networks and batches, a short budget, an easy task."""
    base = task_config(task, variant)
    quick = {
        "env_overrides": QUICK_ENV_OVERRIDES.get(task, ()),
        "num_envs": 2,
        "hidden": (64, 64),
        "reward_hidden": (64, 64),
        "reward_batch_size": 16,
        "reward_updates_per_episode": 4,
        "low_batch_size": 128,
        "high_batch_size": 32,
        "demo_batch_size": 16,
        "updates_per_episode": 4,
        "total_env_steps": 150_000,
        "steps_per_chunk": 10,
        "eval_episodes": 16,
        # At 2 envs per seed "step" is one target update per 8 gradient steps, near the
        # release's 10; "episode" (one per 4) lowered the easy maze's success (RESULTS.md,
        # 2026-12-13: HIER 0.77 -> 0.35, PIPER 0.63 -> 0.53 over 100k-153k).
        "polyak_every": "step",
    }
    quick.update(changes)
    return base.with_overrides(**quick)
