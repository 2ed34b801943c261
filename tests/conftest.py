"""Test set-up: CPU only, a persistent compilation cache, and the XLA flag MJX needs on jax 0.10."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")

from envs_mjx import _jax_setup

_jax_setup.configure()
