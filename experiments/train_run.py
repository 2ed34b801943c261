"""`piper-jax train`: all seeds in one process (vmapped), one line of progress per chunk.

A run directory holds `config.json` (everything needed to re-run, plus versions and device),
`metrics.jsonl` (one object per evaluation and seed) and `success.png`.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import json
import os
import platform
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import piper_jax as pj
from experiments import plots
from experiments.errors import UsageError

HPARAM_FIELDS = tuple(f.name for f in dataclasses.fields(pj.HParams))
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
        pj.default_hparams(args.task, **hp_changes)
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
    """Refuses an existing non-empty directory unless `overwrite`."""
    if os.path.isdir(out) and os.listdir(out) and not overwrite:
        raise UsageError(f"--out {out!r} exists and is not empty (use --overwrite or --resume)")
    os.makedirs(out, exist_ok=True)


def run(args) -> int:
    """Trains every seed of `args.seeds` side by side and writes the run directory."""
    if len(set(args.seeds)) != len(args.seeds):
        raise UsageError(f"--seeds has duplicates: {args.seeds}")
    cfg, hp_changes = build_config(args)
    prepare_out_dir(args.out, args.overwrite)
    trainer = pj.make_train(cfg)
    seeds = list(args.seeds)
    hp = pj.stack_hparams([pj.default_hparams(cfg.task, cfg.variant, **hp_changes) for _ in seeds])
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    device = jax.devices()[0]
    record = {
        "config": _jsonable(dataclasses.asdict(cfg)),
        "hparams": {k: float(v[0]) for k, v in dataclasses.asdict(hp).items()},
        "seeds": seeds,
        "preset": args.preset,
        "num_chunks": trainer.num_chunks,
        "env_steps_per_chunk": trainer.env_steps_per_chunk,
        "versions": _versions(),
        "device": getattr(device, "device_kind", device.platform),
        "backend": jax.default_backend(),
    }
    with open(os.path.join(args.out, "config.json"), "w") as f:
        json.dump(record, f, indent=1)
    if args.preset == "quick":
        print(
            f"quick preset: small networks {cfg.hidden}, batch {cfg.low_batch_size}, "
            f"{cfg.num_envs} envs/seed, {cfg.updates_per_episode} updates/episode "
            "(the paper: 3 x 512, batch 1024, 10 updates/episode; use --preset paper)"
        )
    print(
        f"train {cfg.task}/{cfg.variant}: seeds {seeds}, {trainer.num_chunks} chunks of "
        f"{trainer.env_steps_per_chunk} env steps per seed, on {record['device']}",
        flush=True,
    )
    init = jax.jit(jax.vmap(trainer.init))
    chunk = jax.jit(jax.vmap(trainer.run_chunk))
    t0 = time.perf_counter()
    state = init(keys, hp)
    compiled = chunk.lower(state).compile()
    print(f"compiled in {time.perf_counter() - t0:.1f}s", flush=True)
    metrics_path = os.path.join(args.out, "metrics.jsonl")
    start = time.perf_counter()
    for i in range(trainer.num_chunks):
        t_chunk = time.perf_counter()
        state, metrics = compiled(state)
        metrics = jax.device_get(metrics)
        dt = time.perf_counter() - t_chunk
        elapsed = time.perf_counter() - start
        rows = _rows(metrics, seeds, cfg.variant, elapsed, trainer.env_steps_per_chunk / dt)
        with open(metrics_path, "a") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
        eta = elapsed / (i + 1) * (trainer.num_chunks - i - 1)
        succ = " ".join(f"{r['success']:.2f}" for r in rows)
        print(
            f"[{i + 1}/{trainer.num_chunks}] env steps {rows[0]['env_steps']}  success {succ}  "
            f"{rows[0]['env_steps_per_s']:.0f} env steps/s/seed  ETA {eta:.0f}s",
            flush=True,
        )
        if not all(np.isfinite(r["low_critic_loss"]) for r in rows):
            bad = [r["seed"] for r in rows if not np.isfinite(r["low_critic_loss"])]
            print(
                f"piper-jax: non-finite loss for seed(s) {bad} at env step {rows[0]['env_steps']}"
            )
            return 1
    plots.success_plot([args.out], os.path.join(args.out, "success.png"))
    print(f"wrote {metrics_path} and {os.path.join(args.out, 'success.png')}")
    return 0


def _rows(metrics: dict, seeds: list[int], variant: str, wall: float, sps: float) -> list[dict]:
    """One JSON row per seed from a chunk's metrics (`[seeds, steps]` leaves)."""
    rows = []
    for j, seed in enumerate(seeds):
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


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj
