"""The fused trainer end to end at toy size: scan vs loop, seeds, recompiles, learning."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy import MAZE_EASY, tiny

import envs_mjx
import piper_jax as pj
from piper_jax import hierarchy


@pytest.fixture(scope="module")
def hier_maze():
    trainer = pj.make_train(tiny("maze", "hier", chunks=2, env_overrides=MAZE_EASY))
    hp = pj.default_hparams("maze")
    return trainer, hp


def _leaves_close(a, b, **kw):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), **kw)


def test_run_chunk_matches_python_loop(hier_maze):
    trainer, hp = hier_maze
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    chunked, metrics = jax.jit(trainer.run_chunk)(state)
    step = jax.jit(trainer.train_step)
    looped = state
    for _ in range(trainer.config.steps_per_chunk):
        looped, _ = step(looped)
    _leaves_close(chunked.low.actor, looped.low.actor, rtol=1e-4, atol=1e-5)
    _leaves_close(chunked.high.critic, looped.high.critic, rtol=1e-4, atol=1e-5)
    assert int(chunked.env_steps) == int(looped.env_steps) == trainer.env_steps_per_chunk
    assert metrics["low/critic_loss"].shape == (trainer.config.steps_per_chunk,)
    assert np.isfinite(np.asarray(metrics["high/critic_loss"])).all()
    assert 0.0 <= float(metrics["eval_success"]) <= 1.0
    assert metrics["eval/final_distance"].shape == ()
    assert float(metrics["eval/final_distance"]) >= 0.0
    moved = np.asarray(metrics["train/goal_moved"])
    assert moved.shape == (trainer.config.steps_per_chunk,)
    assert ((moved >= 0.0) & (moved <= 1.0)).all()


def _two_episodes(ag, desired_goal) -> hierarchy.Episode:
    """Two 2-step episodes of a 2-d goal, achieved goals `ag [2, 3, 2]` (T + 1 = 3 each)."""
    return hierarchy.Episode(
        obs=jnp.zeros((2, 3, 1)),
        ag=jnp.asarray(ag),
        low_goal=jnp.zeros((2, 2, 2)),
        action=jnp.zeros((2, 2, 1)),
        desired_goal=jnp.asarray(desired_goal),
        subgoal_action=jnp.zeros((2, 1, 2)),
        env_reward=jnp.zeros((2, 2)),
        tested=jnp.zeros((2, 1), bool),
        success=jnp.zeros((2,), bool),
    )


def test_final_distance_reads_the_last_achieved_goal():
    """Two episodes of 2 steps: one ends on its goal, one 5 units off (a 3-4-5 triangle)."""
    ag = [[[9.0, 9.0], [7.0, 7.0], [1.0, 2.0]], [[0.0, 0.0], [1.0, 1.0], [3.0, 4.0]]]
    ep = _two_episodes(ag, [[1.0, 2.0], [0.0, 0.0]])
    np.testing.assert_allclose(np.asarray(hierarchy.final_distance(ep)), [0.0, 5.0])


def test_goal_moved_compares_the_end_with_the_start():
    """Episodes whose achieved goal ends 0.5 and 0.01 from where it began, threshold 0.05."""
    ag = [[[0.0, 0.0], [9.0, 9.0], [0.3, 0.4]], [[1.0, 1.0], [5.0, 5.0], [1.0, 1.01]]]
    ep = _two_episodes(ag, jnp.zeros((2, 2)))

    def sparse(achieved, goal):  # the envs' reward: -1 beyond the threshold, else 0
        return -(jnp.linalg.norm(achieved - goal, axis=-1) > 0.05).astype(jnp.float32)

    np.testing.assert_array_equal(np.asarray(hierarchy.goal_moved(ep, sparse)), [True, False])


def test_demo_waypoints_are_the_window_ends():
    ag = jnp.arange(10.0)[:, None]  # T = 9 steps, k = 3: windows end at steps 3, 6 and 9
    np.testing.assert_array_equal(np.asarray(hierarchy.demo_waypoints(ag, 3, 3))[:, 0], [3, 6, 9])


def test_follow_subgoals_reports_each_window(hier_maze):
    """A low level that never moves (zero actor: tanh(0) = 0) reaches the subgoals set where it
    stands and misses the one a metre away, window by window."""
    trainer, hp = hier_maze
    env = trainer.env
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    still = state.low.replace(actor=jax.tree.map(jnp.zeros_like, state.low.actor))
    start = env.reset(jax.random.PRNGKey(3))
    here = start.obs["achieved_goal"]
    subgoals = jnp.stack([here, here + 1.0, here])
    follow = jax.jit(
        lambda low, s, g: hierarchy.follow_subgoals(env, trainer.parts.low_spec, low, s, g)
    )
    reached, success = follow(still, start, subgoals)
    np.testing.assert_array_equal(np.asarray(reached), [True, False, True])
    assert not bool(success)  # the task goal is elsewhere
    assert trainer.follow_demo is None  # no demonstration on the maze


def test_demo_follow_exists_where_a_low_level_imitates_a_demo():
    assert pj.make_train(tiny("pick_place", "hier", eval_demo_follow=True)).follow_demo is not None
    assert pj.make_train(tiny("pick_place", "hier")).follow_demo is None  # off in toy configs
    assert pj.make_train(tiny("pick_place", "flat", eval_demo_follow=True)).follow_demo is None
    assert pj.make_train(tiny("pick_place", "raps", eval_demo_follow=True)).follow_demo is None


def test_seeds_differ_and_vmap_runs(hier_maze):
    trainer, hp = hier_maze
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    hps = pj.stack_hparams([hp, hp])
    states = jax.jit(jax.vmap(trainer.init))(keys, hps)
    flat = jnp.concatenate([x.reshape(2, -1) for x in jax.tree.leaves(states.low.actor)], 1)
    assert not np.allclose(flat[0], flat[1])
    states, metrics = jax.jit(jax.vmap(trainer.run_chunk))(states)
    assert metrics["eval_success"].shape == (2,)
    # the rollouts of the two seeds explored differently
    assert not np.allclose(states.low_buffer.data.action[0], states.low_buffer.data.action[1])


def test_first_chunk_does_not_depend_on_the_budget(hier_maze):
    """The budget sizes the ring buffer, nothing a chunk does: one seed's first chunk under a
    budget of one chunk (a ring it fills exactly) equals it under two, bit for bit on the CPU."""
    trainer, hp = hier_maze
    short = pj.make_train(tiny("maze", "hier", chunks=1, env_overrides=MAZE_EASY))
    key = jax.random.PRNGKey(3)
    long_state, long_metrics = jax.jit(trainer.run_chunk)(jax.jit(trainer.init)(key, hp))
    short_state, short_metrics = jax.jit(short.run_chunk)(jax.jit(short.init)(key, hp))
    capacity = short_state.low_buffer.data.action.shape[0]
    assert long_state.low_buffer.data.action.shape[0] == 2 * capacity
    for a, b in [(long_state.low, short_state.low), (long_state.high, short_state.high)]:
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    for name in ("eval_success", "low/critic_loss", "high/critic_loss"):
        np.testing.assert_array_equal(long_metrics[name], short_metrics[name])


def test_run_chunk_compiles_once(hier_maze):
    trainer, hp = hier_maze
    traces = []

    def counted(state):
        traces.append(1)
        return trainer.run_chunk(state)

    fn = jax.jit(counted)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(2), hp)
    for _ in range(3):
        state, _ = fn(state)
    # new hyper-parameter values live in the state: no retrace either
    state = state.replace(hparams=pj.default_hparams("maze", actor_lr=3e-4))
    state, _ = fn(state)
    assert len(traces) == 1


def test_buffer_fills_with_rollouts(hier_maze):
    trainer, hp = hier_maze
    state = jax.jit(trainer.init)(jax.random.PRNGKey(3), hp)
    state, metrics = jax.jit(trainer.run_chunk)(state)
    n = trainer.config.steps_per_chunk * trainer.config.num_envs
    assert int(state.low_buffer.size) == int(state.high_buffer.size) == n
    env = trainer.env
    # the subgoal-success metric is the share of high-level steps whose subgoal was reached
    lb, k = state.low_buffer.data, env.subgoal_period
    reached = env.compute_reward(lb.ag[:n, k::k], lb.goal[:n, ::k]) == 0
    got = float(np.mean(metrics["low/subgoal_success"]))
    np.testing.assert_allclose(got, float(reached.mean()), atol=1e-6)
    # and the subgoal distance is from the achieved goal where each subgoal was set
    gap = np.linalg.norm(lb.goal[:n, ::k] - lb.ag[:n, :-1:k], axis=-1).mean()
    got = float(np.mean(metrics["high/subgoal_distance"]))
    np.testing.assert_allclose(got, float(gap), rtol=1e-5)
    hb = state.high_buffer.data
    # the high level's subgoals lie in [-1, 1] and the stored summed rewards are in [-k, 0]
    assert float(jnp.abs(hb.subgoal_action[:n]).max()) <= 1.0
    assert float(hb.env_reward[:n].min()) >= -env.subgoal_period


@pytest.fixture(scope="module")
def push_flat():
    """FLAT on push at toy size and its first state: the demo tests share its programs."""
    trainer = pj.make_train(tiny("push", "flat"))
    hp = pj.default_hparams("push")
    return trainer, hp, jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)


def test_demo_options_reach_the_stored_demo_and_the_normaliser(push_flat):
    """`demo_action_clip` clips the stored demo's actions; `demo_in_normalizer` adds its states
    to the low level's normaliser once (both off by default). One init with both on, beside
    the default's."""
    with pytest.raises(ValueError, match="demo_action_clip"):
        tiny("push", "flat", demo_action_clip=0.0).validate()
    _, hp, full = push_flat
    options = tiny("push", "flat", demo_action_clip=0.9, demo_in_normalizer=True)
    both = jax.jit(pj.make_train(options).init)(jax.random.PRNGKey(0), hp)
    a = np.asarray(full.demo_buffer.data.action[0])
    b = np.asarray(both.demo_buffer.data.action[0])
    assert np.abs(a).max() == 1.0  # the scripted push saturates some commands
    np.testing.assert_allclose(b, np.clip(a, -0.9, 0.9))
    assert int(full.low.normalizer.count) == 0
    assert int(both.low.normalizer.count) == 2 * envs_mjx.make("push").horizon
    obs = both.demo_buffer.data.obs[0, :-1]  # the demo's mean state: no episode collected yet
    np.testing.assert_allclose(both.low.normalizer.mean[: obs.shape[-1]], obs.mean(0), rtol=1e-5)


def test_flat_on_manipulation_with_demo(push_flat):
    trainer, _, state = push_flat
    assert state.high is None and state.demo_buffer is not None
    assert int(state.demo_buffer.size) == 1
    state, metrics = jax.jit(trainer.run_chunk)(state)
    assert np.isfinite(np.asarray(metrics["low/bc_loss"])).all()
    assert 0.0 <= float(metrics["low/q_filter_kept"].mean()) <= 1.0
    for name in ("low/pre_tanh_abs", "low/pre_tanh_max", "low/demo_pre_tanh_max"):
        assert np.isfinite(np.asarray(metrics[name])).all() and (metrics[name] >= 0).all()
    assert 0.0 <= float(metrics["low/demo_input_clipped"].mean()) <= 1.0


def test_flat_learns_easy_maze():
    """FLAT on an open maze with near goals: success rises from ~0 within a short run."""
    cfg = pj.task_config(
        "maze",
        "flat",
        num_envs=2,
        hidden=(64, 64),
        low_batch_size=128,
        updates_per_episode=4,
        steps_per_chunk=5,
        eval_episodes=16,
        env_overrides=MAZE_EASY,
        total_env_steps=8 * 5 * 2 * 60,
    )
    trainer = pj.make_train(cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze"))
    first = float(jax.jit(trainer.evaluate)(state, jax.random.PRNGKey(9)).mean())
    _, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0), pj.default_hparams("maze"))
    curve = np.asarray(metrics["eval_success"])
    assert curve[-3:].mean() > first + 0.3, f"no learning: start {first}, curve {curve}"


@pytest.mark.slow
@pytest.mark.parametrize("task", ["maze", "pick_place", "push", "hollow", "kitchen"])
@pytest.mark.parametrize("variant", ["hier", "flat"])
def test_every_task_end_to_end(task, variant):
    trainer = pj.make_train(tiny(task, variant))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams(task))
    state, metrics = jax.jit(trainer.run_chunk)(state)
    assert np.isfinite(np.asarray(metrics["low/critic_loss"])).all()


def _sac_dense_on_push():
    """SAC-Dense's trainer and hyper-parameters on push, its wiring checked (no compile)."""
    trainer = pj.make_train(tiny("push", "sac_dense"))
    assert trainer.env.config.reward_type == "dense"
    hp = pj.default_hparams("push", "sac_dense")
    assert float(hp.relabel_prob) == 0.0
    return trainer, hp


def test_sac_dense_is_built_on_the_dense_reward():
    # the default suite keeps the wiring; the slow test below also runs a chunk
    _sac_dense_on_push()


@pytest.mark.slow  # a push compile; SAC-Dense also runs in test_every_variant_on_every_task
def test_sac_dense_reads_the_dense_reward():
    trainer, hp = _sac_dense_on_push()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    state, metrics = jax.jit(trainer.run_chunk)(state)
    stored = np.asarray(state.low_buffer.data.reward[: int(state.low_buffer.size)])
    assert not set(np.unique(stored)) <= {-1.0, 0.0}  # dense, not sparse
    assert stored.max() <= 0.0
    demo_rewards = np.asarray(state.demo_buffer.data.reward[0])
    assert demo_rewards[-1] > demo_rewards[0]  # the demo gets closer to its goal
    assert np.isfinite(np.asarray(metrics["low/critic_loss"])).all()
    assert 0.0 <= float(metrics["eval_success"]) <= 1.0  # success is still the sparse criterion


def test_hier_high_batch_is_the_summed_env_reward(hier_maze):
    trainer, hp = hier_maze
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    state, _ = jax.jit(trainer.run_chunk)(state)
    r = np.asarray(jax.jit(trainer.high_batch)(state, jax.random.PRNGKey(1)).reward)
    assert set(np.unique(r)) <= set(range(-trainer.env.subgoal_period, 1))


def test_hac_penalties_and_hindsight_actions():
    """Constructed high-level episodes: a tested, missed subgoal gives penalty transitions."""
    from piper_jax import buffers, her
    from piper_jax.hierarchy import HighEpisode

    env = pj.make_train(tiny("maze", "hac", env_overrides=MAZE_EASY)).env
    k, n = 3, 4
    centre = jnp.array([1.3, 0.75, 0.425])
    half = jnp.array([0.25, 0.275, 0.0])
    ag = jnp.broadcast_to(centre, (n * k + 1, 3))[None]  # the agent never moves
    proposed = jnp.full((1, n, 3), 0.9).at[..., 2].set(0.0)  # far from where it stays
    ep = HighEpisode(
        obs=jnp.zeros((1, n + 1, 2)),
        ag=ag,
        desired_goal=centre[None] + 1.0,
        subgoal_action=proposed,
        env_reward=jnp.zeros((1, n)),
        tested=jnp.array([[True, False, True, False]]),
    )
    buf = buffers.add(buffers.init(jax.tree.map(lambda x: x[0], ep), 2), ep)
    tr = her.sample_high_hac(
        jax.random.PRNGKey(0), buf, 512, jnp.float32(0.0), env.compute_reward, k, centre, half
    )
    penalty = np.asarray(tr.discount) == 0.0
    assert 0.1 < penalty.mean() < 0.4  # half of the tested half
    np.testing.assert_array_equal(np.asarray(tr.reward)[penalty], -k)
    pen_actions = np.asarray(tr.action)[penalty]
    np.testing.assert_allclose(pen_actions, np.broadcast_to([0.9, 0.9, 0.0], pen_actions.shape))
    # hindsight actions: the reached state (the centre) normalised, i.e. zero
    np.testing.assert_allclose(np.asarray(tr.action)[~penalty], 0.0, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(tr.reward)[~penalty], -1.0)  # goal is far


def test_hac_end_to_end():
    trainer = pj.make_train(tiny("maze", "hac", env_overrides=MAZE_EASY))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze", "hac"))
    state, metrics = jax.jit(trainer.run_chunk)(state)
    tested = np.asarray(state.high_buffer.data.tested[: int(state.high_buffer.size)])
    assert 0.0 < tested.mean() < 0.8  # about subgoal_test_fraction = 0.3 of 16 steps
    assert np.isfinite(np.asarray(metrics["high/critic_loss"])).all()


def test_discriminator_separates_expert_from_agent():
    from piper_jax import discriminator

    spec = discriminator.DiscSpec(hidden=(32, 32), in_size=3)
    state = discriminator.init(spec, jax.random.PRNGKey(0))

    def step(s, key):
        k1, k2, k3 = jax.random.split(key, 3)
        expert = jax.random.normal(k1, (64, 3)) + 1.0
        agent = jax.random.normal(k2, (64, 3)) - 1.0
        return discriminator.update(spec, s, expert, agent, k3, jnp.float32(3e-3))

    state, metrics = jax.jit(
        lambda s: jax.lax.scan(step, s, jax.random.split(jax.random.PRNGKey(1), 300))
    )(state)
    assert float(metrics["accuracy"][-20:].mean()) > 0.85
    r_expert = discriminator.reward(spec, state, jnp.ones((1, 3)))
    r_agent = discriminator.reward(spec, state, -jnp.ones((1, 3)))
    assert float(r_expert[0]) > 0.0 > float(r_agent[0])
    assert np.isfinite(np.asarray(metrics["gradient_penalty"])).all()


def test_dac_end_to_end_on_maze_with_the_planner_demo():
    trainer = pj.make_train(tiny("maze", "dac", env_overrides=MAZE_EASY))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze", "dac"))
    assert state.disc is not None and int(state.demo_buffer.size) == 1
    state, metrics = jax.jit(trainer.run_chunk)(state)
    assert np.isfinite(np.asarray(metrics["disc/bce"])).all()
    assert np.isfinite(np.asarray(metrics["low/critic_loss"])).all()
    assert "low/bc_loss" not in metrics  # maze: the demo feeds the discriminator only


def test_raps_end_to_end_only_the_high_level_learns():
    trainer = pj.make_train(tiny("maze", "raps", env_overrides=MAZE_EASY))
    state0 = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze", "raps"))
    assert state0.low_buffer is None and state0.demo_buffer is None
    assert state0.high_buffer.data.subgoal_action.shape[-1] == 2  # reach(x, y)
    state, metrics = jax.jit(trainer.run_chunk)(state0)
    assert np.isfinite(np.asarray(metrics["high/critic_loss"])).all()
    assert not any(name.startswith("low/") for name in metrics)
    _leaves_close(state.low, state0.low)  # the low level never moves
    assert not np.allclose(
        jax.tree.leaves(state.high.actor)[0], jax.tree.leaves(state0.high.actor)[0]
    )


def test_numerics_options_reach_the_products():
    cfg = tiny(
        "maze",
        "piper",
        env_overrides=MAZE_EASY,
        compute_dtype="bfloat16",
        matmul_precision="highest",
    )
    trainer = pj.make_train(cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze"))
    jaxpr = str(jax.make_jaxpr(trainer.parts.grad_step)(state, jax.random.PRNGKey(1)))
    assert "bf16" in jaxpr and "HIGHEST" in jaxpr
    leaf = jax.tree.leaves(state.low.actor)[0]
    assert leaf.dtype == jnp.float32  # parameters stay float32
    state, metrics = jax.jit(trainer.run_chunk)(state)
    assert np.isfinite(np.asarray(metrics["low/critic_loss"])).all()
    assert np.isfinite(np.asarray(metrics["reward/loss"])).all()
    with pytest.raises(ValueError, match="compute_dtype"):
        pj.make_train(tiny("maze", "hier", compute_dtype="float16"))


def test_paper_preset_paces_targets_per_level_and_quick_per_step():
    # The paper preset's low-level targets move once per episode collected, whatever num_envs
    # (the release's ratio), its high level's once per training step; the quick preset keeps
    # one update per training step for both (RESULTS.md).
    assert pj.task_config("kitchen", "flat", num_envs=32).polyak_every == "episode"
    assert pj.quick_config("maze", "piper").polyak_every == "step"
    # the high level's critic and reward-model targets once per training step by default
    assert pj.task_config("maze", "piper", num_envs=32).high_polyak_every == "step"
    assert pj.quick_config("maze", "piper").high_polyak_every == "step"
    with pytest.raises(ValueError, match="polyak_every"):
        pj.task_config("maze", "piper", polyak_every="often").validate()
    # a whole number of gradient steps that divides a training step's (10 per episode x 32 envs)
    pj.task_config("maze", "piper", num_envs=32, polyak_every=320).validate()
    with pytest.raises(ValueError, match="does not divide the 320 gradient steps"):
        pj.task_config("maze", "hier", num_envs=32, high_polyak_every=64 * 7).validate()
    with pytest.raises(ValueError, match="positive int"):
        pj.task_config("maze", "piper", polyak_every=0).validate()


# "episode" (the default) and a split pace run here; the other modes, a compile each, with -m slow
@pytest.mark.parametrize(
    "mode, high_mode",
    [
        ("episode", None),
        ("grad", "step"),  # each level (and the reward model, the high level's) at its own pace
        pytest.param("episode", "step", marks=pytest.mark.slow),  # the paper preset's default
        pytest.param("step", None, marks=pytest.mark.slow),
        pytest.param("grad", None, marks=pytest.mark.slow),
        pytest.param(4, None, marks=pytest.mark.slow),  # one update per 4 gradient steps
    ],
)
def test_polyak_every_moves_targets_a_known_amount(mode, high_mode):
    # With every learning rate at 0 the online networks stay put, so targets started at zero
    # end one training step (2 envs) at (1 - p^n) * online: n = 1 update per training step
    # ("step"), one per episode collected ("episode", n = num_envs), one per gradient step
    # ("grad", n = updates per episode x num_envs) or one per N of them (an int N).
    cfg = tiny(
        "maze",
        "piper",
        env_overrides=MAZE_EASY,
        polyak_every=mode,
        high_polyak_every=high_mode,
        steps_per_chunk=1,
    )
    hp = pj.default_hparams("maze", "piper", config=cfg, actor_lr=0.0, critic_lr=0.0, reward_lr=0.0)
    trainer = pj.make_train(cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    zeros = lambda tree: jax.tree.map(jnp.zeros_like, tree)
    state = state.replace(
        low=state.low.replace(target_critic=zeros(state.low.target_critic)),
        high=state.high.replace(target_critic=zeros(state.high.target_critic)),
        reward=state.reward.replace(target_params=zeros(state.reward.target_params)),
    )
    state = jax.jit(trainer.train_step)(state)[0]

    def updates(pace, per_episode):
        steps = per_episode * cfg.num_envs
        every = (
            pace
            if isinstance(pace, int)
            else {"step": steps, "episode": per_episode, "grad": 1}[pace]
        )
        return steps // every

    high = mode if high_mode is None else high_mode
    for online, target, p, n in [
        (
            state.low.critic,
            state.low.target_critic,
            hp.polyak,
            updates(mode, cfg.updates_per_episode),
        ),
        (
            state.high.critic,
            state.high.target_critic,
            hp.polyak,
            updates(high, cfg.updates_per_episode),
        ),
        (
            state.reward.params,
            state.reward.target_params,
            hp.reward_polyak,
            updates(high, cfg.reward_updates_per_episode),
        ),
    ]:
        p = float(p)
        assert n >= 1
        for o, t in zip(jax.tree.leaves(online), jax.tree.leaves(target), strict=True):
            np.testing.assert_allclose(
                np.asarray(t), (1 - p**n) * np.asarray(o), rtol=1e-5, atol=1e-7
            )
