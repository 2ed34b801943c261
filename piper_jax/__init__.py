"""PIPER in JAX: a fused, vmappable hierarchical SAC trainer with preference-learned rewards."""

from piper_jax.config import (
    FLAT,
    HIERARCHICAL,
    IMPLEMENTED_VARIANTS,
    HParams,
    TrainConfig,
    default_hparams,
    quick_config,
    task_config,
)
from piper_jax.train import Trainer, TrainState, make_train, stack_hparams

# Every variant the trainer runs, selectable by name in `TrainConfig.variant`.
VARIANTS: tuple[str, ...] = IMPLEMENTED_VARIANTS

__all__ = [
    "FLAT",
    "HIERARCHICAL",
    "VARIANTS",
    "HParams",
    "TrainConfig",
    "TrainState",
    "Trainer",
    "default_hparams",
    "make_train",
    "quick_config",
    "stack_hparams",
    "task_config",
]
