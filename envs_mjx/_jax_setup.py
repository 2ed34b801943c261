"""Process-wide JAX settings that must be made before JAX initialises its backends."""

from __future__ import annotations

import importlib.metadata
import os

_FUSION_FLAG = "--xla_cpu_use_fusion_emitters=false"
# XLA:GPU's atomics-based scatters and reductions (and its autotuner's kernel choice) make two
# runs of one key differ in the last bits, which an RL run amplifies into different curves;
# this flag makes the GPU's ops deterministic at some speed cost. The CPU is deterministic.
DETERMINISTIC_FLAG = "--xla_gpu_deterministic_ops=true"


def _jax_version() -> tuple[int, ...]:
    try:
        text = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        return (0,)
    return tuple(int(p) for p in text.split(".")[:3] if p.isdigit())


def default_cache_dir() -> str:
    """The persistent compilation cache's folder: `PIPER_JAX_CACHE`, else ~/.cache/piper_jax/xla."""
    return os.environ.get(
        "PIPER_JAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "piper_jax", "xla")
    )


def _add_xla_flag(flag: str) -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if flag not in flags.split():
        os.environ["XLA_FLAGS"] = f"{flags} {flag}".strip()


def xla_record() -> dict:
    """What XLA runs with, for a run's config.json: whether the GPU's ops are deterministic (a
    resume asks for them again) and the process's XLA_FLAGS."""
    flags = os.environ.get("XLA_FLAGS", "")
    return {"deterministic": DETERMINISTIC_FLAG in flags.split(), "xla_flags": flags}


def configure(cache_dir: str | None = None, deterministic: bool = False) -> None:
    """Sets the CPU XLA flag MJX needs on jax < 0.11, the GPU's deterministic ops if asked, and
    turns on the compilation cache.

    On jax 0.10's CPU backend, MJX on a deep body tree (the kitchen arm) compiles to code that is
    exponentially slow unless the fusion emitters are off; jax 0.11+ aborts on that flag as
    unknown, so it is set by version. Call before the first JAX computation: XLA reads its
    flags when the backend starts.
    """
    if _jax_version() < (0, 11):
        _add_xla_flag(_FUSION_FLAG)
    if deterministic:
        _add_xla_flag(DETERMINISTIC_FLAG)
    import jax

    cache = cache_dir or default_cache_dir()
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
