"""Devices and hosts of a run: how many local devices shard the members, and which members
(and which run subdirectory) belong to this process when several hosts share a sweep.

Multi-host runs use JAX's own runtime: with `JAX_COORDINATOR_ADDRESS` set (required), plus
`JAX_NUM_PROCESSES` and `JAX_PROCESS_ID` or a cluster from which JAX reads them (SLURM, Open MPI),
`jax.distributed.initialize` connects the processes. Without `JAX_COORDINATOR_ADDRESS` every
process runs alone. Members are independent, so process p takes
the members p, p + P, p + 2P, ... and shards them over its own devices; its run directory is
`OUT/host{p}` (metrics, config and checkpoints), and `piper-jax plot OUT` merges the hosts.
"""

from __future__ import annotations

import dataclasses
import os

import jax

from experiments.errors import UsageError

_initialized = False


@dataclasses.dataclass(frozen=True)
class Host:
    """This process's index among `count` processes."""

    index: int
    count: int

    def share(self, members: list, out: str) -> tuple[list, str]:
        """This host's members and run directory."""
        if self.count == 1:
            return members, out
        mine = members[self.index :: self.count]
        if not mine:
            raise UsageError(
                f"{len(members)} runs cannot be shared by {self.count} hosts: host {self.index} "
                "would have none (give at least one seed per host)"
            )
        return mine, self.run_dir(out)

    def run_dir(self, out: str) -> str:
        """This host's subdirectory of a run directory (the directory itself on one host)."""
        return out if self.count == 1 else os.path.join(out, f"host{self.index}")


def initialize_from_env() -> None:
    """`jax.distributed.initialize` once, if the environment names a coordinator."""
    global _initialized
    if _initialized or "JAX_COORDINATOR_ADDRESS" not in os.environ:
        return
    kwargs = {}
    if "JAX_NUM_PROCESSES" in os.environ:
        kwargs["num_processes"] = int(os.environ["JAX_NUM_PROCESSES"])
    if "JAX_PROCESS_ID" in os.environ:
        kwargs["process_id"] = int(os.environ["JAX_PROCESS_ID"])
    jax.distributed.initialize(**kwargs)
    # Arrays made outside jit (env constants, the initial state) must live on this process's
    # devices, not on the global device 0 that only process 0 can address.
    jax.config.update("jax_default_device", jax.local_devices()[0])
    _initialized = True


def host() -> Host:
    """This process's place among the run's processes (initialising JAX's runtime if asked)."""
    initialize_from_env()
    return Host(jax.process_index(), jax.process_count())


def device_count(requested: int | None, members: int) -> int:
    """Local devices to shard `members` runs over: `requested` (default all local devices),
    never more than there are runs."""
    available = jax.local_device_count()
    if requested is not None:
        if requested < 1:
            raise UsageError(f"--devices must be positive, got {requested}")
        if requested > available:
            raise UsageError(
                f"--devices {requested}: only {available} local device(s) visible "
                f"({jax.local_devices()[0].platform})"
            )
    return min(requested or available, members)
