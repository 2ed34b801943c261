"""`piper-jax sweep`: every task x variant x seed; variants that share a compiled program run
together in one vmapped program (the four PIPER variants differ only in hyper-parameters)."""

from __future__ import annotations

import argparse
import os

from experiments import train_run
from experiments.errors import UsageError
from piper_jax.config import split_variant

# Variants whose static configuration is identical: one program, vmapped over their hparams.
PROGRAM_GROUPS: tuple[tuple[str, ...], ...] = (
    ("piper", "piper_no_v", "piper_no_hr", "piper_no_target"),
)


def group_variants(variants: list[str]) -> list[list[str]]:
    """Splits `variants` into lists that share a compiled program, in the order given."""
    groups: list[list[str]] = []
    placed: dict[str, int] = {}
    for v in variants:
        base = split_variant(v)[0]  # "piper@value_reg_weight=0.01" runs in PIPER's program
        family = next((g for g in PROGRAM_GROUPS if base in g), (base,))
        key = family[0]
        if key in placed:
            groups[placed[key]].append(v)
        else:
            placed[key] = len(groups)
            groups.append([v])
    return groups


def run(args) -> int:
    if len(set(args.variants)) != len(args.variants):
        raise UsageError(f"--variants has duplicates: {args.variants}")
    if len(set(args.tasks)) != len(args.tasks):
        raise UsageError(f"--tasks has duplicates: {args.tasks}")
    failures = 0
    for task in args.tasks:
        for group in group_variants(list(args.variants)):
            sub = argparse.Namespace(**vars(args))
            sub.task, sub.variant, sub.variants = task, group[0], group
            sub.out = os.path.join(args.out, task, "+".join(group))
            sub.resume = None
            print(f"== sweep: {task} / {', '.join(group)} -> {sub.out}", flush=True)
            failures += train_run.run(sub) != 0
    return 1 if failures else 0
