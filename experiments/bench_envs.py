"""Environment throughput: env steps/s per task and batch size, compile time apart, with peers.

What is timed: a jitted, vmapped `lax.scan` of `--steps` env steps (default: one episode, T) with
the task's scripted controller in the loop (full env logic: action clipping, substeps,
observations, reward, success), after a warm-up call from reset whose final success is reported
as `demo_success` (the settings must still let the demos succeed); compile time is apart.
Peers in the same run: the same MJCF stepped by MuJoCo's C engine from a Python loop (one
thread, random controls, physics only: a lower bound on what a CPU loop costs) and, where
available, `mujoco.rollout` over a batch with threads.

    python -m experiments.bench_envs --tasks maze push --batches 1 1024 4096 --out results.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import envs_mjx
from experiments import bench_io


def bench_mjx(env: envs_mjx.Env, batch: int, steps: int, seed: int = 0) -> dict:
    """Env steps/s of `batch` envs for `steps` steps under the scripted controller."""

    def rollout(state):
        def body(s, _):
            s = env.step(s, env.demo_action(s))
            return s, None

        return jax.lax.scan(body, state, None, length=steps)[0]

    reset = jax.jit(jax.vmap(env.reset))
    keys = jax.random.split(jax.random.PRNGKey(seed), batch)
    state = jax.block_until_ready(reset(keys))
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(rollout)).lower(state).compile()
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(state))  # warm-up: a whole episode from reset
    demo_success = float(jnp.mean(out.success)) if steps >= env.horizon else None
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(out))
    run_s = time.perf_counter() - t0
    finite = bool(jnp.all(jnp.isfinite(out.obs["observation"])))
    return {
        "batch": batch,
        "steps": steps,
        "compile_s": round(compile_s, 2),
        "run_s": run_s,
        "env_steps_per_s": batch * steps / run_s,
        "finite": finite,
        "demo_success": demo_success,
    }


def _mj_data_from_reset(env: envs_mjx.Env, seed: int) -> mujoco.MjData:
    """A CPU MjData holding the state of one `env.reset` (maze walls, block positions, ...)."""
    state = jax.jit(env.reset)(jax.random.PRNGKey(seed))
    data = mujoco.MjData(env.mj_model)
    data.qpos[:] = np.asarray(state.data.qpos)
    data.qvel[:] = np.asarray(state.data.qvel)
    if env.mj_model.nmocap:
        data.mocap_pos[:] = np.asarray(state.data.mocap_pos)
        data.mocap_quat[:] = np.asarray(state.data.mocap_quat)
    mujoco.mj_forward(env.mj_model, data)
    return data


def bench_mujoco_c(env: envs_mjx.Env, steps: int, seed: int = 0) -> dict:
    """Env steps/s of one env stepped by MuJoCo's C engine from a Python loop (one thread)."""
    model = env.mj_model
    data = _mj_data_from_reset(env, seed)
    rng = np.random.default_rng(seed)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    ctrls = rng.uniform(lo, hi, size=(steps, model.nu)) if model.nu else np.zeros((steps, 0))
    n_sub = env.config.n_substeps
    t0 = time.perf_counter()
    for t in range(steps):
        data.ctrl[:] = ctrls[t]
        for _ in range(n_sub):
            mujoco.mj_step(model, data)
    run_s = time.perf_counter() - t0
    return {"peer": "mujoco C, python loop, 1 thread", "env_steps_per_s": steps / run_s}


def bench_mujoco_rollout(env: envs_mjx.Env, batch: int, steps: int, threads: int) -> dict | None:
    """Env steps/s of `mujoco.rollout` over `batch` envs with `threads` threads, if available."""
    try:
        from mujoco import rollout
    except ImportError:
        return None
    model = env.mj_model
    n_sub = env.config.n_substeps
    datas = [_mj_data_from_reset(env, 0) for _ in range(threads)]
    state0 = np.zeros((batch, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    for i in range(batch):
        mujoco.mj_getState(model, datas[0], state0[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    rng = np.random.default_rng(0)
    ctrl = np.repeat(rng.uniform(lo, hi, size=(batch, steps, model.nu)), n_sub, axis=1)
    try:
        t0 = time.perf_counter()
        rollout.rollout([model] * batch, datas, state0, ctrl)
        run_s = time.perf_counter() - t0
    except Exception as err:  # the rollout API differs between MuJoCo versions
        return {"peer": f"mujoco.rollout unavailable: {type(err).__name__}: {err}"}
    return {
        "peer": f"mujoco.rollout, {threads} threads, batch {batch}",
        "env_steps_per_s": batch * steps / run_s,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="piper-jax bench", description=__doc__)
    parser.add_argument("--tasks", nargs="+", default=list(envs_mjx.TASKS))
    parser.add_argument("--batches", nargs="+", type=int, default=None)
    parser.add_argument("--steps", type=int, default=0, help="steps per scan; 0 = the horizon T")
    parser.add_argument("--peer-steps", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", default=None, help="JSON file for the raw numbers")
    parser.add_argument(
        "--env-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env config override for every task, e.g. solver_iterations=1 (repeatable)",
    )
    parser.add_argument("--no-peers", action="store_true", help="skip the CPU MuJoCo peers")
    args = parser.parse_args(argv)
    overrides = dict(bench_io.parse_override(item) for item in args.env_set)
    backend = jax.default_backend()
    batches = args.batches or ([1, 1024, 4096, 16384] if backend == "gpu" else [1, 4, 16, 64])
    meta = {
        **bench_io.run_meta(),
        "backend": backend,
        "mujoco": mujoco.__version__,
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
    }
    results = bench_io.Results(args.out, meta)

    for task in args.tasks:
        env = envs_mjx.make(task, **overrides)
        peer, peer_rollout = None, None
        if not args.no_peers:
            peer = bench_mujoco_c(env, args.peer_steps)
            peer_rollout = bench_mujoco_rollout(env, 64, 200, args.threads)
            print(f"{task}: {peer['peer']}: {peer['env_steps_per_s']:.0f} env steps/s", flush=True)
            if peer_rollout:
                print(f"{task}: {json.dumps(peer_rollout)}", flush=True)
        for batch in batches:
            r = bench_mjx(env, batch, args.steps or env.horizon)
            r.update(task=task, env_overrides=overrides)
            ratio = ""
            if peer:
                r["peer_c"] = peer["env_steps_per_s"]
                r["ratio_vs_c"] = r["env_steps_per_s"] / peer["env_steps_per_s"]
                ratio = f" (x{r['ratio_vs_c']:.1f} vs C loop)"
            if peer_rollout and "env_steps_per_s" in peer_rollout:
                r["peer_rollout"] = peer_rollout["env_steps_per_s"]
            results.add(r, echo=False)
            print(
                f"{task:10s} batch {batch:6d}: {r['env_steps_per_s']:12.0f} env steps/s{ratio}, "
                f"compile {r['compile_s']}s, finite={r['finite']}, "
                f"demo success {r['demo_success']} {overrides or ''}",
                flush=True,
            )
    if args.out:
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    from envs_mjx import _jax_setup

    _jax_setup.configure()
    raise SystemExit(main())
