"""Test set-up: CPU only, a persistent compilation cache, and the XLA flag MJX needs on jax 0.10."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")

from envs_mjx import _jax_setup

if worker := os.environ.get("PYTEST_XDIST_WORKER"):
    # one compilation cache per pytest-xdist worker (and the CLI processes it starts, which
    # inherit the variable): jax writes cache entries without a lock, so two workers must not
    # write one file at once
    os.environ["PIPER_JAX_CACHE"] = os.path.join(_jax_setup.default_cache_dir(), worker)

_jax_setup.configure()
