"""`piper-jax train`: all seeds in one process (vmapped), one line of progress per chunk.

A run directory holds `config.json` (everything needed to re-run, plus versions and device),
`metrics.jsonl` (one object per evaluation and seed) and `success.png`.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import os
import platform
import shutil
import signal
import sys
import threading
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import piper_jax as pj
from envs_mjx import _jax_setup
from experiments import distributed, plots, run_dir
from experiments.errors import UsageError
from experiments.run_dir import Checkpoints
from piper_jax import sharding
from piper_jax.config import HPARAM_FIELDS

CONFIG_FIELDS = tuple(f.name for f in dataclasses.fields(pj.TrainConfig))


def parse_sets(items: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """`key=value` strings -> (config changes, hparam changes); unknown keys are refused."""
    config, hparams = {}, {}
    for item in items:
        if "=" not in item:
            raise UsageError(f"--set expects key=value, got {item!r}")
        key, text = item.split("=", 1)
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text
        if isinstance(value, str) and value.lower() in ("true", "false"):
            value = value.lower() == "true"  # the JSON spelling, as config.json writes it
        if key in HPARAM_FIELDS:
            hparams[key] = float(value)
        elif key in CONFIG_FIELDS:
            config[key] = tuple(value) if isinstance(value, list) else value
        else:
            raise UsageError(
                f"--set: unknown key {key!r}; config keys: {', '.join(CONFIG_FIELDS)}; "
                f"hparam keys: {', '.join(HPARAM_FIELDS)}"
            )
    return config, hparams


def build_config(args) -> tuple[pj.TrainConfig, dict[str, float]]:
    """The run's TrainConfig and hparam overrides from the command-line arguments."""
    changes, hp_changes = parse_sets(args.set or [])
    if args.preset == "quick":
        base = pj.quick_config(args.task, args.variant)
    else:
        base = pj.task_config(args.task, args.variant)
    if args.num_envs:
        changes["num_envs"] = args.num_envs
    if args.total_steps:
        changes["total_env_steps"] = args.total_steps
    if args.eval_episodes:
        changes["eval_episodes"] = args.eval_episodes
    try:
        cfg = base.with_overrides(**changes)
        if args.eval_every:
            per_step = cfg.num_envs * _horizon(cfg)
            cfg = cfg.with_overrides(steps_per_chunk=max(1, args.eval_every // per_step))
        cfg.validate()
        pj.default_hparams(args.task, config=cfg, **hp_changes)
    except (ValueError, TypeError) as err:
        raise UsageError(str(err)) from None
    return cfg, hp_changes


def _horizon(cfg: pj.TrainConfig) -> int:
    import envs_mjx

    return envs_mjx.make(cfg.task, **dict(cfg.env_overrides)).horizon


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "flax", "optax", "piper-jax"):
        with contextlib.suppress(md.PackageNotFoundError):
            out[name] = md.version(name)
    return out


def prepare_out_dir(out: str, overwrite: bool) -> None:
    """Refuses an existing non-empty directory unless `overwrite` (then empties it)."""
    if os.path.isdir(out) and os.listdir(out):
        if not overwrite:
            raise UsageError(f"--out {out!r} exists and is not empty (use --overwrite or --resume)")
        shutil.rmtree(out)
    os.makedirs(out, exist_ok=True)


@dataclasses.dataclass
class Run:
    """What the training loop needs: the trainer, seeds, hparams, directory and schedule."""

    out: str
    trainer: pj.Trainer
    members: list[tuple[str, int]]  # (variant, seed) of each vmapped member
    hparams: pj.HParams
    checkpoint_every: int  # chunks between checkpoints
    tensorboard: bool = False  # also write TensorBoard event files under out/tensorboard/
    devices: int = 1  # local devices the members are sharded over

    @property
    def seeds(self) -> list[int]:
        return [seed for _, seed in self.members]

    @property
    def mesh(self):
        """The member mesh over the first `devices` local devices (None for one device)."""
        if self.devices <= 1:
            return None
        return sharding.member_mesh(jax.local_devices()[: self.devices])

    @property
    def padded(self) -> int:
        """Members after padding to a multiple of the device count."""
        return sharding.padded_count(len(self.members), self.devices)

    def init_state(self) -> pj.TrainState:
        """The members' initial state on one device (the template checkpoints restore into)."""
        keys = jnp.stack([jax.random.PRNGKey(s) for s in self.seeds])
        return jax.jit(jax.vmap(self.trainer.init))(keys, self.hparams)

    def placed_init_state(self) -> pj.TrainState:
        """The initial state, padded and built in place on every device of the mesh (no device
        ever holds all members)."""
        if self.mesh is None:
            return self.init_state()
        keys = jnp.stack([jax.random.PRNGKey(s) for s in self.seeds])
        keys, hp = sharding.pad((keys, self.hparams), self.padded)
        return jax.jit(sharding.sharded(self.trainer.init, self.mesh))(keys, hp)

    def place(self, state: pj.TrainState) -> pj.TrainState:
        """`state` padded and split over the mesh (unchanged on one device)."""
        if self.mesh is None:
            return state
        return sharding.place(sharding.pad(state, self.padded), self.mesh)

    def for_checkpoint(self, state: pj.TrainState) -> pj.TrainState:
        """The real members of `state`, on the host when sharded (so that a run can resume on
        any number of devices) or when several processes run (orbax saves host-local arrays
        only as NumPy ones)."""
        if self.mesh is None and jax.process_count() == 1:
            return state
        return jax.device_get(sharding.unpad(state, len(self.members)))


def _hparams(cfg: pj.TrainConfig, changes: dict, members: list[tuple[str, int]]) -> pj.HParams:
    """Stacked hparams, one per member: each member's variant defaults, then `changes`."""
    return pj.stack_hparams(
        [pj.default_hparams(cfg.task, variant, cfg, **changes) for variant, _ in members]
    )


def variant_hparams(hparams: pj.HParams, members: list[tuple[str, int]]) -> dict[str, dict]:
    """variant -> its hparams as floats, read from the stacked per-member `hparams` (a
    variant's seeds share their values)."""
    stacked = dataclasses.asdict(hparams)
    index = {variant: i for i, (variant, _) in enumerate(members)}
    return {v: {k: float(x[i]) for k, x in stacked.items()} for v, i in index.items()}


def _checkpoint_chunks(trainer: pj.Trainer, every_env_steps: int | None) -> int:
    if not every_env_steps:
        return max(1, trainer.num_chunks // 10)
    return max(1, every_env_steps // trainer.env_steps_per_chunk)


def run(args) -> int:
    """`piper-jax train`: trains every seed side by side and writes the run directory."""
    if getattr(args, "resume", None):
        return resume(args.resume, args)
    if args.out is None:
        raise UsageError("train needs --out DIR (or --resume DIR)")
    if len(set(args.seeds)) != len(args.seeds):
        raise UsageError(f"--seeds has duplicates: {args.seeds}")
    variants = list(getattr(args, "variants", None) or [args.variant])
    cfg, hp_changes = build_config(args)
    seeds = list(args.seeds)
    members = [(v, s) for v in variants for s in seeds]
    host = distributed.host()
    members, out = host.share(members, args.out)
    devices = distributed.device_count(getattr(args, "devices", None), len(members))
    prepare_out_dir(out, args.overwrite)
    trainer = pj.make_train(cfg)
    hp = _hparams(cfg, hp_changes, members)
    per_variant = variant_hparams(hp, members)
    device = jax.devices()[0]
    record = {
        "config": run_dir.config_to_json(cfg),
        "hparam_changes": hp_changes,
        "hparams": per_variant[members[0][0]],  # the first member's
        # each variant's own values: plots compare the settings of every run folder that
        # holds a variant, and resume checks them (plots.recorded_hparams reads them)
        "variant_hparams": per_variant,
        "seeds": seeds,  # all hosts' (`members` holds this host's)
        "members": members,
        "devices": devices,
        "host": {"index": host.index, "count": host.count},
        "preset": args.preset,
        "checkpoint_every": getattr(args, "checkpoint_every", None),
        "tensorboard": bool(getattr(args, "tensorboard", False)),
        **_jax_setup.xla_record(),
        "num_chunks": trainer.num_chunks,
        "env_steps_per_chunk": trainer.env_steps_per_chunk,
        # the env's whole config, defaults included: a later change of a default (the maze's
        # solver iterations) must not pass unnoticed when the run is read or resumed
        "env": run_dir.env_config_to_json(trainer.env),
        "versions": _versions(),
        "device": getattr(device, "device_kind", device.platform),
        "backend": jax.default_backend(),
    }
    run_dir.write_config(out, record)
    if args.preset == "quick":
        print(
            f"quick preset: small networks {cfg.hidden}, batch {cfg.low_batch_size}, "
            f"{cfg.num_envs} envs/seed, {cfg.updates_per_episode} updates/episode, env settings "
            f"{dict(cfg.env_overrides) or 'as the paper'} (the paper: 3 x 512, batch 1024; "
            "use --preset paper)"
        )
    r = Run(
        out,
        trainer,
        members,
        hp,
        _checkpoint_chunks(trainer, record["checkpoint_every"]),
        record["tensorboard"],
        devices,
    )
    return loop(r, r.placed_init_state(), start_chunk=0)


def _refuse_changed_hparam_defaults(out: str, record: dict, hparams: pj.HParams) -> None:
    """A run is resumed with its hparams rebuilt from today's defaults plus its recorded
    changes; where a default has changed since it was written, it would go on with other
    settings, so it is refused instead. Checked for every variant the record wrote values for
    (the first member only, in records older than `variant_hparams`)."""
    members = [tuple(m) for m in record["members"]]
    in_force = variant_hparams(hparams, members)
    changed = {}  # (key, old, new) -> variants
    for variant, old in plots.recorded_hparams(record).items():
        now = in_force.get(variant, {})
        for k in sorted(now):
            if k in old and not np.isclose(old[k], now[k], rtol=1e-6):
                changed.setdefault((k, old[k], now[k]), set()).add(variant)
    if changed:
        several = len(in_force) > 1
        what = ", ".join(
            f"{k} {o:g} -> {n:g}" + (f" ({', '.join(sorted(vs))})" if several else "")
            for (k, o, n), vs in changed.items()
        )
        sets = " ".join(dict.fromkeys(f"--set {k}={o:g}" for k, o, _ in changed))
        raise UsageError(
            f"cannot resume {out!r}: hparam defaults changed since it was written ({what}); "
            f"a new run with {sets} repeats the old settings"
        )


def resume(out: str, args=None) -> int:
    """`piper-jax resume --run DIR`: continues from the last checkpoint, same config."""
    out = distributed.host().run_dir(out)
    record = run_dir.read_config(out)
    cfg = run_dir.config_from_json(record["config"])
    if args is not None and _gave_run_options(args):
        # `train --resume DIR` with other arguments: they must describe the same run
        given = argparse.Namespace(**vars(args))
        given.task = args.task or cfg.task
        given.variant = args.variant or cfg.variant
        given.preset = getattr(args, "preset_given", None) or record.get("preset", "quick")
        new_cfg, new_hp = build_config(given)
        # against the run as read back (fields its config.json predates at their old values)
        written = run_dir.config_to_json(cfg)
        fields = run_dir.config_differences(run_dir.config_to_json(new_cfg), written)
        if new_hp != record.get("hparam_changes", {}):
            fields.append("hparams")
        if args.seeds and sorted(args.seeds) != sorted(record["seeds"]):
            fields.append("seeds")
        if fields:
            raise UsageError(f"cannot resume {out!r} with a different config: {', '.join(fields)}")
    if getattr(args, "deterministic", False) and not record.get("deterministic", False):
        # the chunks after the resume would differ in kind from those before, unrecorded
        raise UsageError(f"cannot resume {out!r} with a different config: deterministic")
    trainer = pj.make_train(cfg)
    changed = run_dir.env_differences(trainer.env, record.get("env"))
    if changed:
        raise UsageError(
            f"cannot resume {out!r}: the env's defaults changed since it was written "
            f"({', '.join(changed)}); name the old values with --set env_overrides=... in a new run"
        )
    members = [tuple(m) for m in record["members"]]
    hparams = _hparams(cfg, record.get("hparam_changes", {}), members)
    _refuse_changed_hparam_defaults(out, record, hparams)
    r = Run(
        out,
        trainer,
        members,
        hparams,
        _checkpoint_chunks(trainer, record.get("checkpoint_every")),
        record.get("tensorboard", False),
        distributed.device_count(getattr(args, "devices", None), len(members)),
    )
    ckpt = Checkpoints(out)
    chunk = ckpt.latest()
    if chunk is None:
        ckpt.close()
        raise UsageError(f"{out!r} has no checkpoint to resume from")
    state = ckpt.restore(chunk, r.init_state())
    ckpt.close()
    if chunk >= trainer.num_chunks:
        print(f"{out} is complete ({chunk}/{trainer.num_chunks} chunks): nothing to resume")
        return 0
    run_dir.truncate_metrics(out, chunk * trainer.env_steps_per_chunk)
    print(f"resuming {out} from chunk {chunk}/{trainer.num_chunks}", flush=True)
    return loop(r, r.place(state), start_chunk=chunk)


def _tensorboard_writers(r: Run) -> list:
    from experiments.tensorboard import EventWriter

    root = os.path.join(r.out, "tensorboard")
    return [EventWriter(os.path.join(root, f"{v}-seed{s}")) for v, s in r.members]


def _gave_run_options(args) -> bool:
    """True if `train --resume` was given any option that shapes the run."""
    names = ("task", "variant", "num_envs", "total_steps", "eval_every", "eval_episodes", "set")
    return any(getattr(args, n, None) for n in names) or bool(getattr(args, "seeds", None))


@contextlib.contextmanager
def _stop_on_sigint():
    """While active, the first SIGINT only sets the returned event: the loop stops after the
    chunk in flight, saves and exits 0. A second SIGINT interrupts at once. (A KeyboardInterrupt
    raised wherever the signal lands, inside orbax or jax code, can be swallowed there, and the
    run would go on.)"""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop  # handlers can only be set from the main thread
        return

    def handler(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


def loop(r: Run, state: pj.TrainState, start_chunk: int) -> int:
    """Runs the chunks from `start_chunk` on, logging and checkpointing; SIGINT saves, exits 0."""
    trainer, cfg = r.trainer, r.trainer.config
    where = f"{r.devices} devices ({jax.local_devices()[0].device_kind})"
    if r.devices == 1:
        where = str(jax.local_devices()[0])
    padding = f", padded to {r.padded}" if r.padded != len(r.members) else ""
    print(
        f"train {cfg.task}: {len(r.members)} runs (variant, seed) {r.members}{padding}, "
        f"{trainer.num_chunks} chunks of "
        f"{trainer.env_steps_per_chunk} env steps per seed, on {where}",
        flush=True,
    )
    t0 = time.perf_counter()
    # the state is donated: `state` is rebound to each chunk's result before it is read again
    compiled = sharding.member_chunk(trainer.run_chunk, r.mesh).lower(state).compile()
    print(f"compiled in {time.perf_counter() - t0:.1f}s", flush=True)
    ckpt = Checkpoints(r.out)
    writers = _tensorboard_writers(r) if r.tensorboard else None
    start = time.perf_counter()
    chunk = start_chunk
    warned: set = set()
    with _stop_on_sigint() as stop:
        try:
            while chunk < trainer.num_chunks and not stop.is_set():
                t_chunk = time.perf_counter()
                new_state, metrics = compiled(state)
                metrics = jax.device_get(metrics)
                dt = time.perf_counter() - t_chunk
                elapsed = time.perf_counter() - start
                rows = _rows(metrics, r.members, elapsed, trainer.env_steps_per_chunk / dt)
                bad = _nonfinite_members(new_state, rows, r.members)
                if bad:
                    print(
                        f"piper-jax: non-finite losses or parameters for (variant, seed) {bad} "
                        f"at env step {rows[0]['env_steps']}; stopping, the last good checkpoint "
                        "is kept",
                        file=sys.stderr,
                    )
                    return 1
                state, chunk = new_state, chunk + 1
                run_dir.append_metrics(r.out, rows)
                _warn_saturated(rows, warned, trainer.env.action_size)
                if writers:
                    for writer, row in zip(writers, rows, strict=True):
                        scalars = {k: v for k, v in row.items() if isinstance(v, float)}
                        writer.scalars(scalars, row["env_steps"])
                if chunk % r.checkpoint_every == 0 or chunk == trainer.num_chunks:
                    ckpt.save(chunk, r.for_checkpoint(state))
                done = chunk - start_chunk
                eta = elapsed / done * (trainer.num_chunks - chunk)
                succ = " ".join(f"{row['success']:.2f}" for row in rows)
                print(
                    f"[{chunk}/{trainer.num_chunks}] env steps {rows[0]['env_steps']}  "
                    f"success {succ}  {rows[0]['env_steps_per_s']:.0f} env steps/s/seed  "
                    f"ETA {eta:.0f}s",
                    flush=True,
                )
            if stop.is_set() and chunk < trainer.num_chunks:
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            if ckpt.latest() != chunk:
                ckpt.save(chunk, r.for_checkpoint(state))
            ckpt.close()
            resume = f"piper-jax resume --run {r.out}"
            print(f"interrupted: saved chunk {chunk}; continue with: {resume}")
            return 0
    ckpt.close()
    plot = os.path.join(r.out, "success.png")
    plots.success_plot([r.out], plot, title=f"{cfg.task}")
    print(f"wrote {os.path.join(r.out, run_dir.METRICS)} and {plot}")
    return 0


SATURATION_WARNING = 0.9
# A tanh-Gaussian policy whose entropy is below this many nats per action dimension has
# |pre-tanh means| of about 16 (log-std at its floor) to 27 (at its cap) or more, where tanh
# rounds to +/-1 in float32: the BC and Q gradients through the squashing vanish. A healthy
# near-deterministic policy stays above about -28 per dimension (log-std at its floor of -20,
# |pre-tanh| <= 5).
ACTOR_SATURATION_NATS = -50.0


def _warn_saturated(rows: list[dict], warned: set, action_size: int = 0) -> None:
    """Warn once per member whose reward model, or whose low-level (or flat) actor, has
    collapsed into the tanh's flat tails, or whose critic's targets sit at their clip."""
    for row in rows:
        member = (row["variant"], row["seed"])
        if row.get("reward_saturated", 0.0) > SATURATION_WARNING and member not in warned:
            warned.add(member)
            print(
                f"piper-jax: warning: the reward model of (variant, seed) {member} predicts "
                f"|r_hat| > 0.99 for {row['reward_saturated']:.0%} of its inputs at env step "
                f"{row['env_steps']}: its gradient vanishes there; a smaller reward_lr "
                "(--set reward_lr=...) usually avoids this",
                file=sys.stderr,
                flush=True,
            )
        entropy = row.get("low_entropy", 0.0)
        actor = ("actor", *member)
        if action_size and entropy < ACTOR_SATURATION_NATS * action_size and actor not in warned:
            warned.add(actor)
            print(
                f"piper-jax: warning: the low-level actor of (variant, seed) {member} has "
                f"entropy {entropy:.0f} at env step {row['env_steps']} ({action_size} action "
                f"dims; largest pre-tanh mean {row.get('low_pre_tanh_max', float('nan')):.0f}): "
                "its tanh is saturated, so its BC and Q gradients vanish; no run in "
                "RESULTS.md (pick and place, hollow) recovered from this",
                file=sys.stderr,
                flush=True,
            )
        for level in ("low", "high"):
            clipped = row.get(f"{level}_target_above_max", 0.0)
            critic = (f"{level} critic", *member)
            if clipped > SATURATION_WARNING and critic not in warned:
                warned.add(critic)
                print(
                    f"piper-jax: warning: the {level}-level critic of (variant, seed) {member} "
                    f"had {clipped:.0%} of its targets above their clip at env step "
                    f"{row['env_steps']}: it is flat there, so its actor follows the entropy "
                    "term alone; for a learned reward --set learned_q_clip_scale=N sets the "
                    "clip to N/(1-gamma) (by default 2 for a flat level, 1 for a high one; "
                    "RFLAT on the maze, RESULTS.md)",
                    file=sys.stderr,
                    flush=True,
                )


def _nonfinite_members(state: pj.TrainState, rows: list[dict], members: list) -> list[tuple]:
    """(variant, seed) of the members whose losses or parameters hold NaN or infinity."""
    bad = {
        (row["variant"], row["seed"])
        for row in rows
        if not all(np.isfinite(v) for k, v in row.items() if k.endswith("_loss"))
    }
    params = (state.low.actor, state.low.critic, state.high.critic if state.high else None)

    def all_finite(tree):
        return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))

    finite = np.asarray(jax.vmap(all_finite)(params))[: len(members)]  # padding dropped
    bad |= {tuple(m) for m, ok in zip(members, finite, strict=True) if not ok}
    return sorted(bad)


def _rows(metrics: dict, members: list, wall: float, sps: float) -> list[dict]:
    """One JSON row per member from a chunk's metrics (`[members, steps]` leaves)."""
    rows = []
    for j, (variant, seed) in enumerate(members):
        row = {
            "env_steps": int(metrics["env_steps"][j][-1]),
            "seed": seed,
            "variant": variant,
            "success": float(metrics["eval_success"][j]),
            "train_success": float(np.mean(metrics["train_success"][j])),
            "train_return": float(np.mean(metrics["train_return"][j])),
            "wall_time_s": round(wall, 3),
            "env_steps_per_s": sps,
        }
        for name, value in metrics.items():
            if "/" in name:
                row[name.replace("/", "_")] = float(np.mean(value[j]))
        rows.append(row)
    return rows
