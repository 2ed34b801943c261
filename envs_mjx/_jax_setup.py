"""Process-wide JAX settings that must be made before JAX initialises its backends."""

from __future__ import annotations

import importlib.metadata
import os

_FUSION_FLAG = "--xla_cpu_use_fusion_emitters=false"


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


def configure(cache_dir: str | None = None) -> None:
    """Sets the CPU XLA flag MJX needs on jax < 0.11 and turns on the compilation cache.

    On jax 0.10's CPU backend, MJX on a deep body tree (the kitchen arm) compiles to code that is
    exponentially slow unless the fusion emitters are off; jax 0.11+ aborts on that flag as
    unknown, so it is set by version. Call before the first JAX computation.
    """
    if _jax_version() < (0, 11):
        flags = os.environ.get("XLA_FLAGS", "")
        if _FUSION_FLAG not in flags:
            os.environ["XLA_FLAGS"] = f"{flags} {_FUSION_FLAG}".strip()
    import jax

    cache = cache_dir or default_cache_dir()
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
