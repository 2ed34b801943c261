"""A run directory: `config.json`, `metrics.jsonl`, `checkpoints/` (orbax) and `success.png`.

Checkpoints hold the whole vmapped `TrainState` (parameters, optimiser states, targets,
normalisers, reward model, buffers, keys, counters) under the index of the last finished chunk.
Orbax writes each into a temporary directory and renames it when complete, so a run killed at any
moment leaves only whole checkpoints behind.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

import jax
import orbax.checkpoint as ocp
from flax import serialization

import piper_jax as pj
from experiments.config_history import config_as_run
from experiments.errors import UsageError

CONFIG = "config.json"
METRICS = "metrics.jsonl"
CHECKPOINTS = "checkpoints"


def config_to_json(cfg) -> dict:
    """A JSON-able dict of a config dataclass, TrainConfig or an env's (tuples become lists).
    A TrainConfig's `learned_q_clip_scale` is written as the number in force (None resolves by
    variant), so a run reads back, resumes and compares as it ran if that default moves again."""
    out = json.loads(json.dumps(dataclasses.asdict(cfg)))
    if isinstance(cfg, pj.TrainConfig):
        out["learned_q_clip_scale"] = cfg.q_clip_scale
    return out


def env_config_to_json(env) -> dict:
    """An env's whole config, defaults included (what `config.json` keeps under "env", and what
    benchmark rows report as the physics they timed)."""
    return config_to_json(env.config)


def env_differences(env, written: dict | None) -> list[str]:
    """The env config fields where `env` differs from a run's `written` "env" record (none
    without one), fields the env no longer has included. A field the record predates counts
    only if `env` moved it off its default: an option added later with a default that keeps the
    old behaviour changes nothing."""
    if written is None:
        return []
    now = env_config_to_json(env)
    defaults = config_to_json(type(env.config)())
    changed = {
        k for k, v in now.items() if (written[k] != v if k in written else v != defaults.get(k))
    }
    return sorted(changed | (set(written) - set(now)))


def config_from_json(data: dict) -> pj.TrainConfig:
    """The TrainConfig written by `config_to_json`; a field the file predates takes the value the
    run had then (`config_history`), any other missing one its default."""

    def tup(x):
        return tuple(tup(v) for v in x) if isinstance(x, list) else x

    fields = {f.name for f in dataclasses.fields(pj.TrainConfig)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise UsageError(f"config.json has unknown fields {unknown}")
    return pj.TrainConfig(**{k: tup(v) for k, v in config_as_run(data).items()})


def write_config(run: str, record: dict) -> None:
    tmp = os.path.join(run, CONFIG + ".tmp")
    with open(tmp, "w") as f:
        json.dump(record, f, indent=1)
    os.replace(tmp, os.path.join(run, CONFIG))


def read_config(run: str) -> dict:
    path = os.path.join(run, CONFIG)
    if not os.path.isfile(path):
        raise UsageError(f"{run!r} is not a run directory (no {CONFIG})")
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError) as err:
        raise UsageError(f"cannot read {path}: {err}") from None


def config_differences(a: dict, b: dict) -> list[str]:
    """Names of the fields whose values differ between two config dicts."""
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def append_metrics(run: str, rows: list[dict]) -> None:
    with open(os.path.join(run, METRICS), "a") as f:
        for row in rows:
            f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def truncate_metrics(run: str, max_env_steps: int) -> None:
    """Drops rows written after the checkpoint a resumed run starts from."""
    path = os.path.join(run, METRICS)
    if not os.path.isfile(path):
        return
    with open(path) as f:
        rows = [json.loads(line) for line in f if line.strip()]
    kept = [r for r in rows if r["env_steps"] <= max_env_steps]
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        for row in kept:
            f.write(json.dumps(row) + "\n")
    os.replace(tmp, path)


class Checkpoints:
    """Checkpoints of the vmapped training state, indexed by finished chunks.

    Orbax by default. In a multi-process run each host writes its own members as one msgpack
    file per checkpoint instead (orbax coordinates every save across processes and writes
    host-local arrays from process 0 only, which is wrong for per-host directories); a directory
    holding msgpack checkpoints is read as such by any later single-process command.
    """

    def __init__(self, run: str, max_to_keep: int = 2):
        self.path = os.path.abspath(os.path.join(run, CHECKPOINTS))
        self.max_to_keep = max_to_keep
        self.msgpack = jax.process_count() > 1 or bool(self._msgpack_chunks())
        self.manager = None
        if not self.msgpack:
            self.manager = ocp.CheckpointManager(
                self.path, options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep)
            )

    def _msgpack_chunks(self) -> list[int]:
        if not os.path.isdir(self.path):
            return []
        names = os.listdir(self.path)
        return sorted(int(n[: -len(".msgpack")]) for n in names if n.endswith(".msgpack"))

    def latest(self) -> int | None:
        if self.msgpack:
            chunks = self._msgpack_chunks()
            return chunks[-1] if chunks else None
        return self.manager.latest_step()

    def save(self, chunk: int, state: Any) -> None:
        if self.msgpack:
            os.makedirs(self.path, exist_ok=True)
            final = os.path.join(self.path, f"{chunk}.msgpack")
            with open(final + ".tmp", "wb") as f:
                f.write(serialization.to_bytes(jax.device_get(state)))
            os.replace(final + ".tmp", final)  # whole files only, as orbax's rename
            for old in self._msgpack_chunks()[: -self.max_to_keep]:
                os.remove(os.path.join(self.path, f"{old}.msgpack"))
            return
        self.manager.save(chunk, args=ocp.args.StandardSave(state), force=True)
        self.manager.wait_until_finished()

    def restore(self, chunk: int, like: Any) -> Any:
        """The state saved at `chunk`, with the structure and shapes of `like`."""
        try:
            if self.msgpack:
                with open(os.path.join(self.path, f"{chunk}.msgpack"), "rb") as f:
                    return serialization.from_bytes(like, f.read())
            abstract = jax.eval_shape(lambda: like)
            return self.manager.restore(chunk, args=ocp.args.StandardRestore(abstract))
        except Exception as err:  # orbax and msgpack raise many types for unreadable data
            raise UsageError(
                f"checkpoint {chunk} in {self.path} is unreadable or corrupt: "
                f"{type(err).__name__}: {str(err).splitlines()[0][:200] if str(err) else ''}"
            ) from None

    def close(self) -> None:
        if self.manager is not None:
            self.manager.close()
