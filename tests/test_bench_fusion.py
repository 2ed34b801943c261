"""The host-loop driver of the fusion benchmark runs the same pieces as the fused step."""

import jax
import numpy as np
from toy import MAZE_EASY, tiny

import piper_jax as pj
from experiments import bench_fusion


def test_host_loop_step_fills_buffers_and_moves_parameters():
    trainer = pj.make_train(tiny("maze", "piper", env_overrides=MAZE_EASY))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze"))
    fns = bench_fusion._host_functions(trainer)
    new = bench_fusion.host_loop_step(trainer, fns, state, jax.random.PRNGKey(1))
    n = trainer.config.num_envs
    assert int(new.low_buffer.size) == int(new.high_buffer.size) == n
    ep_len = trainer.env.horizon
    assert new.low_buffer.data.action.shape[1] == ep_len
    changed = lambda a, b: not np.allclose(jax.tree.leaves(a)[0], jax.tree.leaves(b)[0])
    assert changed(new.low.critic, state.low.critic) and changed(new.high.critic, state.high.critic)
    assert changed(new.reward.params, state.reward.params)
