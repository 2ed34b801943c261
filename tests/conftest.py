"""Test set-up: CPU only, a persistent compilation cache, and the XLA flag MJX needs on jax 0.10."""

import os

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
# Tests run tiny programs a few times each, so XLA's optimisation passes cost more than they
# save: without them a cold push PIPER program took 60 s instead of 84 s here (tracing, which
# this does not touch, is most of the rest). CLI processes the tests start inherit it;
# JAX_DISABLE_MOST_OPTIMIZATIONS=0 restores the full pipeline.
os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")

from envs_mjx import _jax_setup

if worker := os.environ.get("PYTEST_XDIST_WORKER"):
    # one compilation cache per pytest-xdist worker (and the CLI processes it starts, which
    # inherit the variable): jax writes cache entries without a lock, so two workers must not
    # write one file at once
    os.environ["PIPER_JAX_CACHE"] = os.path.join(_jax_setup.default_cache_dir(), worker)

_jax_setup.configure()


@pytest.fixture
def full_xla():
    """XLA's whole pipeline for one test: memory plans and donation are checked as the GPU
    benchmarks compile them, not as the suite's unoptimised programs."""
    import jax

    before = jax.config.values["jax_disable_most_optimizations"]  # as jax parsed the variable
    jax.config.update("jax_disable_most_optimizations", False)
    yield
    jax.config.update("jax_disable_most_optimizations", before)
