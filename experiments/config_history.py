"""How to read a config.json written before some of TrainConfig's fields existed.

A field added after runs had been written, whose default has since changed, must read back at
the value the run had then, not today's default: else `resume` would continue an old run with
a new setting, and `plot` would see two runs of one setting as different. No imports, so the
plotting path stays free of jax.
"""

from __future__ import annotations

from typing import Any

# field -> the value a run written before the field existed behaved as
FIELDS_BEFORE_THEY_EXISTED: dict[str, Any] = {
    # the high level's own target pace: added in session 40 as None ("polyak_every's"), "step"
    # by default since 2026-12-22
    "high_polyak_every": None,
    # the pull on the pre-tanh means: added off in session 43, on by default since 2026-12-23
    "low_mean_l2": 0.0,
    "low_mean_l2_bound": 0.0,
    # the critic clip's width for a learned reward: 1 (as None reads today for all but a flat
    # learned reward, 2 since 2026-12-25) before the field existed
    "learned_q_clip_scale": 1.0,
}


def config_as_run(config: dict) -> dict:
    """A config.json's "config" with the fields it predates at the values the run had then."""
    return {**FIELDS_BEFORE_THEY_EXISTED, **config}
