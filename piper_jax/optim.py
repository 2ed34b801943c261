"""The one optimiser every network here uses: Adam (beta 0.9, 0.999) with the learning rate
applied outside, so that it can be a traced, vmapped hyper-parameter."""

from __future__ import annotations

from typing import Any

import jax
import optax

ADAM = optax.scale_by_adam(b1=0.9, b2=0.999)


def init(params: Any) -> Any:
    """Adam's moments for `params`."""
    return ADAM.init(params)


def step(params: Any, grads: Any, opt_state: Any, lr: jax.Array) -> tuple[Any, Any]:
    """One Adam step of size `lr` (a traced scalar): (new params, new optimiser state)."""
    updates, opt_state = ADAM.update(grads, opt_state, params)
    return jax.tree.map(lambda p, u: p - lr * u, params, updates), opt_state
