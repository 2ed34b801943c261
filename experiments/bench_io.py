"""What every benchmark script shares: the run's metadata and saving raw rows as they come."""

from __future__ import annotations

import datetime
import json
import os

import jax


def run_meta() -> dict:
    """Date, device kind and jax version of this run."""
    dev = jax.devices()[0]
    return {
        "date": datetime.date.today().isoformat(),
        "device": getattr(dev, "device_kind", dev.platform),
        "jax": jax.__version__,
    }


def save(out: str | None, meta: dict, rows: list) -> None:
    """Writes the raw numbers after every row, so a run cut short keeps what it measured."""
    if out:
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        with open(out, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1)
