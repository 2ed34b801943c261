"""Seeds sharded over devices (two forced CPU devices) and hosts (two local processes)."""

import json
import os
import socket
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_cli import TOY, rows

from experiments.distributed import Host
from piper_jax import sharding

TWO_DEVICES = "--xla_force_host_platform_device_count=2"


def _env(**extra) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1", **extra)
    env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {TWO_DEVICES}".strip()
    return env


def _cli(*args, env):
    return subprocess.run(
        [sys.executable, "-m", "experiments", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )


def _toy(seeds: list[str]) -> list[str]:
    args = list(TOY)
    i = args.index("--seeds")
    end = i + 1
    while end < len(args) and not args[end].startswith("--"):
        end += 1
    return args[: i + 1] + seeds + args[end:]


def test_pad_unpad_and_counts():
    tree = {"a": jnp.arange(3.0), "b": jnp.ones((3, 2))}
    padded = sharding.pad(tree, 4)
    np.testing.assert_array_equal(padded["a"], [0.0, 1.0, 2.0, 2.0])
    assert padded["b"].shape == (4, 2)
    assert jax.tree.map(lambda x: x.shape, sharding.unpad(padded, 3)) == {"a": (3,), "b": (3, 2)}
    assert [sharding.padded_count(n, 2) for n in (1, 2, 3)] == [2, 2, 4]
    with pytest.raises(ValueError):
        sharding.pad(tree, 2)


@pytest.mark.parametrize("mesh", [None, "one device"])
def test_member_chunk_donates_the_state(mesh, full_xla):
    """The chunk program writes its new state over the old one (no second copy of the
    buffers) and still computes per member."""

    def run_chunk(state):
        return {"buf": state["buf"] + state["n"], "n": state["n"] + 1}, {"m": state["n"].sum()}

    state = {"buf": jnp.zeros((3, 64)), "n": jnp.arange(3.0)}
    if mesh is not None:
        mesh = sharding.member_mesh(jax.devices()[:1])
        state = sharding.place(state, mesh)
    compiled = sharding.member_chunk(run_chunk, mesh).lower(state).compile()
    stats = compiled.memory_analysis()
    assert stats.alias_size_in_bytes >= 3 * 64 * 4  # the buffer is aliased in place
    old = state
    state, metrics = compiled(state)
    assert old["buf"].is_deleted()
    np.testing.assert_array_equal(state["buf"][:, 0], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(metrics["m"], [0.0, 1.0, 2.0])
    state, _ = compiled(state)
    np.testing.assert_array_equal(state["buf"][:, -1], [1.0, 3.0, 5.0])


def test_hosts_take_interleaved_members_and_their_own_directory():
    members = [("piper", s) for s in range(5)]
    mine, out = Host(1, 2).share(members, "runs/x")
    assert mine == [("piper", 1), ("piper", 3)] and out == os.path.join("runs/x", "host1")
    assert Host(0, 1).share(members, "runs/x") == (members, "runs/x")
    with pytest.raises(Exception, match="at least one seed per host"):
        Host(2, 3).share(members[:2], "runs/x")


@pytest.fixture(scope="module")
def sharded_and_single(tmp_path_factory):
    """The toy run with 3 seeds on 2 devices (padded to 4) and on 1 device."""
    root = tmp_path_factory.mktemp("shard")
    env = _env()
    two, one = str(root / "two"), str(root / "one")
    # two evaluations (a chunk on each side of the first checkpoint), not the toy's six: the two
    # cold compiles, not the steps, are what this fixture costs
    args = [*_toy(["0", "1", "2"]), "--total-steps", "1800"]
    r2 = _cli("train", *args, "--devices", "2", "--out", two, env=env)
    assert r2.returncode == 0, r2.stderr[-3000:]
    r1 = _cli("train", *args, "--devices", "1", "--out", one, env=env)
    assert r1.returncode == 0, r1.stderr[-3000:]
    return two, one, r2.stdout, env


def test_sharded_run_matches_single_device(sharded_and_single):
    two, one, stdout, _ = sharded_and_single
    assert "2 devices" in stdout and "padded to 4" in stdout
    a, b = rows(two), rows(one)
    assert len(a) == len(b) == 3 * 2  # 3 seeds x 2 evaluations, no padded member written
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for key in x:
            if isinstance(x[key], float):
                np.testing.assert_allclose(x[key], y[key], rtol=1e-3, atol=1e-4, err_msg=key)
            else:
                assert x[key] == y[key], key
    with open(os.path.join(two, "config.json")) as f:
        assert json.load(f)["devices"] == 2


def test_sharded_checkpoint_loads_on_one_device(sharded_and_single):
    two, _, _, env = sharded_and_single
    r = _cli("eval", "--run", two, "--episodes", "2", env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    with open(os.path.join(two, "eval.json")) as f:
        assert len(json.load(f)["runs"]) == 3
    r = _cli("resume", "--run", two, "--devices", "1", env=env)
    assert r.returncode == 0 and "is complete" in r.stdout, r.stderr[-3000:]


def test_too_many_devices_is_refused(tmp_path):
    r = _cli("train", *_toy(["0"]), "--devices", "3", "--out", str(tmp_path / "x"), env=_env())
    assert r.returncode == 2 and "only 2 local device(s)" in r.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_hosts_write_their_own_directories_and_plot_merges(tmp_path):
    out = str(tmp_path / "hosts")
    port = _free_port()
    procs = []
    for index in range(2):
        env = dict(
            os.environ,
            PYTHONUNBUFFERED="1",
            JAX_COORDINATOR_ADDRESS=f"localhost:{port}",
            JAX_NUM_PROCESSES="2",
            JAX_PROCESS_ID=str(index),
        )
        cmd = [sys.executable, "-m", "experiments", "train", *_toy(["0", "1", "2"]), "--out", out]
        procs.append(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE))
    for p in procs:
        _, err = p.communicate(timeout=900)
        assert p.returncode == 0, err.decode()[-3000:]
    seeds = [{r["seed"] for r in rows(os.path.join(out, f"host{i}"))} for i in range(2)]
    assert seeds == [{0, 2}, {1}]
    r = _cli("plot", out, "--out", str(tmp_path / "p.png"), env=dict(os.environ))
    assert r.returncode == 0 and "2 run directories" in r.stdout, r.stderr[-2000:]
    # Each host's checkpoints are its own and load in a later single-process command.
    r = _cli("eval", "--run", os.path.join(out, "host1"), "--episodes", "2", env=dict(os.environ))
    assert r.returncode == 0 and "seed 1" in r.stdout, r.stderr[-2000:]
