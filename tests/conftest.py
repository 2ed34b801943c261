"""Test set-up: CPU only, a persistent compilation cache, and the XLA flag MJX needs on jax 0.10."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
if worker := os.environ.get("PYTEST_XDIST_WORKER"):
    # one compilation cache per pytest-xdist worker (and the CLI processes it starts): jax
    # writes cache entries without a lock, so two workers must not write one file at once
    base = os.environ.get(
        "PIPER_JAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "piper_jax", "xla")
    )
    os.environ["PIPER_JAX_CACHE"] = os.path.join(base, worker)

from envs_mjx import _jax_setup

_jax_setup.configure()
