"""Unit tests of the learner's pieces: tanh-Gaussian, losses, polyak, normaliser, buffers, HER."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy import TINY_SAC_SPEC

import envs_mjx
from piper_jax import buffers, her, sac
from piper_jax.config import TrainConfig, default_hparams, task_config
from piper_jax.hierarchy import LowEpisode
from piper_jax.networks import sample_tanh_gaussian
from piper_jax.normalizer import Normalizer

SPEC = TINY_SAC_SPEC


def test_tanh_gaussian_logp_matches_change_of_variables():
    key = jax.random.PRNGKey(0)
    mean = jnp.array([[0.3, -1.2]])
    log_std = jnp.array([[-0.5, 0.2]])
    action, logp = sample_tanh_gaussian(key, mean, log_std)
    pre = jnp.arctanh(action)
    std = jnp.exp(log_std)
    normal = -0.5 * ((pre - mean) / std) ** 2 - jnp.log(std) - 0.5 * jnp.log(2 * jnp.pi)
    expected = jnp.sum(normal - jnp.log(1 - action**2), axis=-1)
    np.testing.assert_allclose(logp, expected, rtol=1e-4)


def _batch(key, n=8):
    k = jax.random.split(key, 4)
    return sac.Transition(
        obs=jax.random.normal(k[0], (n, 3)),
        goal=jax.random.normal(k[1], (n, 2)),
        action=jax.random.uniform(k[2], (n, 2), minval=-1, maxval=1),
        reward=-jnp.ones((n,)),
        next_obs=jax.random.normal(k[3], (n, 3)),
    )


def test_saturation_metrics_known_answer():
    mean = jnp.array([[0.0, -3.0], [100.0, 2.0]])
    log_std = jnp.array([[SPEC.log_std_min, 0.0], [-1.0, SPEC.log_std_min + 0.5]])
    m = sac._saturation(SPEC, mean, log_std)
    np.testing.assert_allclose(float(m["pre_tanh_abs"]), 26.25)
    np.testing.assert_allclose(float(m["pre_tanh_max"]), 100.0)
    np.testing.assert_allclose(float(m["log_std_at_min"]), 0.25)
    np.testing.assert_allclose(float(m["log_std_at_max"]), 0.0)


def test_tanh_log_std_bound_is_smooth_and_within_bounds():
    from piper_jax.networks import bound_log_std

    raw = jnp.array([-40.0, -6.0, 0.0, 3.0, 40.0])
    for kind in ("clip", "tanh"):
        out = bound_log_std(raw, -5.0, 2.0, kind)
        assert float(out.min()) >= -5.0 and float(out.max()) <= 2.0
    np.testing.assert_allclose(bound_log_std(raw, -5.0, 2.0), [-5.0, -5.0, 0.0, 2.0, 2.0])
    np.testing.assert_allclose(bound_log_std(jnp.zeros(1), -5.0, 2.0, "tanh"), [-1.5])

    def slope(kind):
        return jax.vmap(jax.grad(lambda r: bound_log_std(r, -5.0, 2.0, kind)))(raw)

    # past a clip no gradient comes back (-6, 3); the tanh bound still passes one there
    np.testing.assert_allclose(slope("clip"), [0.0, 0.0, 1.0, 0.0, 0.0])
    assert (slope("tanh")[1:4] > 0).all()


def test_critic_loss_against_hand_computation():
    state = sac.init(SPEC, jax.random.PRNGKey(1), jnp.float32(0.05))
    batch = _batch(jax.random.PRNGKey(2))
    key = jax.random.PRNGKey(3)
    loss, _ = sac.critic_loss(SPEC, state.critic, state, batch, jnp.float32(0.05), key)
    # the same quantities, computed step by step
    x = sac.preprocess(SPEC, state.normalizer, batch.obs, batch.goal)
    xn = sac.preprocess(SPEC, state.normalizer, batch.next_obs, batch.goal)
    mean, log_std = SPEC.actor_net.apply(state.actor, xn)
    a2, logp2 = sample_tanh_gaussian(key, mean, log_std)
    qn = SPEC.critic_net.apply(state.critic, xn, a2)  # target = online at init
    y = np.clip(-1.0 + 0.9 * (np.min(qn, axis=-1) - 0.05 * logp2), -100.0, 0.0)
    q = np.asarray(SPEC.critic_net.apply(state.critic, x, batch.action))
    expected = np.mean((q[:, 0] - y) ** 2 + (q[:, 1] - y) ** 2)
    np.testing.assert_allclose(loss, expected, rtol=1e-5)


def _output_layer(actor_tree: dict) -> dict:
    """The actor's output layer (kernel, bias) in a parameter or gradient tree."""
    layers = actor_tree["params"]["MLP_0"]
    return layers[max(layers, key=lambda n: int(n.split("_")[-1]))]


def _saturated_actor(
    state: sac.SACState, bias: float, log_std_bias: float | None = None
) -> sac.SACState:
    """`state` with every pre-tanh mean pushed to about `bias` (the output layer's mean bias),
    and its log-stds to about `log_std_bias` where given."""
    params = jax.tree_util.tree_map(lambda x: x, state.actor)  # a copy to edit
    out = _output_layer(params)
    out["bias"] = out["bias"].at[: SPEC.action_size].set(bias)
    if log_std_bias is not None:
        out["bias"] = out["bias"].at[SPEC.action_size :].set(log_std_bias)
    return state.replace(actor=params)


def test_mean_l2_adds_its_known_penalty_and_pulls_saturated_means_back():
    state = _saturated_actor(sac.init(SPEC, jax.random.PRNGKey(1), jnp.float32(0.05)), 40.0)
    batch, demo = _batch(jax.random.PRNGKey(2)), _batch(jax.random.PRNGKey(4), n=4)
    args = (state, batch, jnp.float32(0.05), jax.random.PRNGKey(3), jnp.float32(0.0), demo)
    weights = (jnp.float32(0.0078), jnp.float32(0.001))
    spec_l2 = sac.SACSpec(**{**SPEC.__dict__, "mean_l2": 1e-3})

    def loss(spec, actor):
        return sac.actor_loss(spec, actor, *args, *weights)[0]

    x = jnp.concatenate(
        [sac.preprocess(SPEC, state.normalizer, b.obs, b.goal) for b in (batch, demo)], axis=0
    )
    mean, _ = SPEC.actor_net.apply(state.actor, x)
    expected = 1e-3 * np.mean(np.sum(np.asarray(mean) ** 2, axis=-1))
    np.testing.assert_allclose(
        loss(spec_l2, state.actor) - loss(SPEC, state.actor), expected, rtol=1e-4
    )
    # without a demo the penalty covers the replay rows alone
    no_demo = (state, batch, jnp.float32(0.05), jax.random.PRNGKey(3), jnp.float32(0.0), None)
    diff = (
        sac.actor_loss(spec_l2, state.actor, *no_demo, *weights)[0]
        - sac.actor_loss(SPEC, state.actor, *no_demo, *weights)[0]
    )
    mean_b = np.asarray(mean[: batch.obs.shape[0]])
    np.testing.assert_allclose(diff, 1e-3 * np.mean(np.sum(mean_b**2, axis=-1)), rtol=1e-4)
    # Deep in the tanh's tails only the 0.001-weighted entropy term reaches the means without
    # the penalty; with it the pull back is orders of magnitude stronger and points inwards.
    bias_grad = {}
    for name, spec in (("off", SPEC), ("on", spec_l2)):
        grads = jax.grad(lambda p, s=spec: loss(s, p))(state.actor)
        bias_grad[name] = np.asarray(_output_layer(grads)["bias"][: SPEC.action_size])
    assert np.all(bias_grad["on"] > 0)  # descent lowers the means
    assert np.all(np.abs(bias_grad["on"]) > 100 * np.abs(bias_grad["off"]))


def test_action_l2_adds_its_known_penalty_on_the_sampled_action():
    """`action_l2` (the release's high-level penalty) adds w * mean(sum(a^2)) over the batch's
    reparameterised actions, inside the SAC term (so scaled by its weight beside a demo), and
    its gradient pulls the actions towards the box's centre (0)."""
    state = sac.init(SPEC, jax.random.PRNGKey(1), jnp.float32(0.05))
    batch, demo = _batch(jax.random.PRNGKey(2)), _batch(jax.random.PRNGKey(4), n=4)
    key, alpha = jax.random.PRNGKey(3), jnp.float32(0.05)
    sac_weight = jnp.float32(0.25)

    def loss(w, demo_batch, actor=state.actor):
        args = (state, batch, alpha, key, jnp.float32(w), demo_batch)
        return sac.actor_loss(SPEC, actor, *args, jnp.float32(0.5), sac_weight)[0]

    x = sac.preprocess(SPEC, state.normalizer, batch.obs, batch.goal)
    action = sac.policy_sample(SPEC, state.actor, state.critic, x, key)[2]
    squared = np.mean(np.sum(np.asarray(action) ** 2, axis=-1))
    np.testing.assert_allclose(loss(2.0, None) - loss(0.0, None), 2.0 * squared, rtol=1e-4)
    np.testing.assert_allclose(
        loss(2.0, demo) - loss(0.0, demo), float(sac_weight) * 2.0 * squared, rtol=1e-4
    )
    # With the means pushed to one side (about 3, each row's spread by the tiny net's weights)
    # and the noise made small, every action is positive, and the penalty's gradient lowers
    # every mean.
    pushed = _saturated_actor(state, 3.0, log_std_bias=-5.0)
    grads = {
        w: np.asarray(
            _output_layer(jax.grad(lambda p, w=w: loss(w, None, p))(pushed.actor))["bias"]
        )[: SPEC.action_size]
        for w in (0.0, 100.0)
    }
    assert np.all(grads[100.0] - grads[0.0] > 0)


def test_mean_l2_bound_pulls_only_beyond_the_bound():
    spec = sac.SACSpec(**{**SPEC.__dict__, "mean_l2": 1e-2, "mean_l2_bound": 5.0})
    means = jnp.array([[0.5, -4.9, 3.0, 0.0], [7.0, -9.0, 1.0, 2.0]])
    # row 0 is inside the bound; row 1 exceeds it by 2 and 4: (4 + 16) / 2 rows
    np.testing.assert_allclose(sac._mean_l2(spec, means), 1e-2 * 20.0 / 2, rtol=1e-6)
    inside = jax.grad(lambda m: sac._mean_l2(spec, m))(means[:1])
    assert np.all(np.asarray(inside) == 0.0)
    outside = np.asarray(jax.grad(lambda m: sac._mean_l2(spec, m))(means[1:]))
    assert outside[0, 0] > 0 and outside[0, 1] < 0  # descent pulls both back towards 0
    assert outside[0, 2] == 0 and outside[0, 3] == 0


def test_target_is_clipped_to_the_reward_range():
    spec = sac.SACSpec(**{**SPEC.__dict__, "q_min": -0.5})
    state = sac.init(spec, jax.random.PRNGKey(1), jnp.float32(0.05))
    batch = _batch(jax.random.PRNGKey(2)).replace(reward=-5 * jnp.ones(8))
    _, m = sac.critic_loss(
        spec, state.critic, state, batch, jnp.float32(0.05), jax.random.PRNGKey(0)
    )
    assert float(m["target_mean"]) == pytest.approx(-0.5)
    assert float(m["reward_mean"]) == pytest.approx(-5.0)  # the batch's, before the clip
    assert float(m["target_below_min"]) == 1.0 and float(m["target_above_max"]) == 0.0
    high = batch.replace(reward=5 * jnp.ones(8))  # above q_max = 0 whatever the bootstrap
    _, m = sac.critic_loss(
        spec, state.critic, state, high, jnp.float32(0.05), jax.random.PRNGKey(0)
    )
    assert float(m["target_above_max"]) == 1.0 and float(m["target_below_min"]) == 0.0


def test_polyak_formula():
    state = sac.init(SPEC, jax.random.PRNGKey(0), jnp.float32(0.05))
    online = jax.tree.map(lambda x: x + 1.0, state.critic)
    state = state.replace(critic=online)
    new = sac.polyak_update(state, jnp.float32(0.8))
    t0 = jax.tree.leaves(state.target_critic)[0]
    np.testing.assert_allclose(jax.tree.leaves(new.target_critic)[0], t0 + 0.2, rtol=1e-6)


def test_probe_constant_reward_learns_known_q():
    """Reward -1 forever with gamma 0.9 and a negligible entropy bonus: Q* = -10."""
    hp = default_hparams(entropy_coef=1e-6, critic_lr=3e-3)
    state = sac.init(SPEC, jax.random.PRNGKey(0), hp.entropy_coef)

    def step(carry, key):
        st, i = carry
        batch = _batch(jax.random.fold_in(key, 0), 64)
        st, m = sac.update(SPEC, st, batch, key, hp, jnp.float32(0.0))
        st = sac.polyak_update(st, jnp.float32(0.8))
        return (st, i + 1), m["q_mean"]

    (state, _), q = jax.jit(
        lambda s: jax.lax.scan(step, (s, 0), jax.random.split(jax.random.PRNGKey(1), 1500))
    )(state)
    assert float(q[-100:].mean()) == pytest.approx(-10.0, abs=0.6)


def test_normalizer_matches_numpy():
    x = np.random.default_rng(0).normal(3.0, 2.0, size=(100, 4)).astype(np.float32)
    norm = Normalizer.create(4).update(jnp.asarray(x[:30])).update(jnp.asarray(x[30:]))
    np.testing.assert_allclose(norm.mean, x.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.std(0.01), x.std(0), rtol=1e-4)
    out = norm.normalize(jnp.asarray(x), 0.01, 5.0)
    np.testing.assert_allclose(out, np.clip((x - x.mean(0)) / x.std(0), -5, 5), atol=1e-4)


def test_buffer_wraps_around_and_samples_filled_part():
    example = {"x": jnp.zeros((3,)), "t": jnp.zeros((), jnp.int32)}
    buf = buffers.init(example, capacity=5)
    batch = lambda start: {
        "x": jnp.ones((3, 3)) * jnp.arange(start, start + 3)[:, None],
        "t": jnp.arange(start, start + 3, dtype=jnp.int32),
    }
    buf = buffers.add(buf, batch(0))
    assert int(buf.size) == 3 and int(buf.insert_pos) == 3
    idx = buffers.sample_episode_indices(buf, jax.random.PRNGKey(0), 1000)
    assert int(idx.max()) == 2 and int(idx.min()) == 0
    buf = buffers.add(buf, batch(3))  # writes slots 3, 4, 0
    assert int(buf.size) == 5 and int(buf.insert_pos) == 1
    np.testing.assert_array_equal(buf.data["t"], [5, 1, 2, 3, 4])
    buf = buffers.add(buf, batch(6))  # slots 1, 2, 3
    np.testing.assert_array_equal(buf.data["t"], [5, 6, 7, 8, 4])
    with pytest.raises(ValueError):
        buffers.add(buf, {"x": jnp.zeros((6, 3)), "t": jnp.zeros((6,), jnp.int32)})
    # the latest two written are slots 3 and 2 (t 8 and 7), across the wrap; 0 means all
    key = jax.random.PRNGKey(1)
    recent = buffers.sample_recent_indices(buf, key, 1000, 2)
    assert set(np.asarray(buf.data["t"])[np.asarray(recent)].tolist()) == {7, 8}
    wide = buffers.sample_recent_indices(buf, key, 1000, 99)  # more than the ring holds: all
    assert set(np.asarray(wide).tolist()) == {0, 1, 2, 3, 4}
    np.testing.assert_array_equal(
        buffers.sample_recent_indices(buf, key, 8, 0), buffers.sample_episode_indices(buf, key, 8)
    )


def test_her_low_rewards_and_goals():
    env = envs_mjx.make("maze")
    T, n_ep = 12, 4
    rng = np.random.default_rng(0)
    ag = jnp.asarray(rng.uniform(1.0, 1.5, (n_ep, T + 1, 3)), jnp.float32)
    goal = jnp.asarray(rng.uniform(1.0, 1.5, (n_ep, T, 3)), jnp.float32)
    obs = jnp.concatenate([ag, jnp.zeros((n_ep, T + 1, 1))], -1)
    ep = LowEpisode(
        obs=obs, ag=ag, goal=goal, action=jnp.zeros((n_ep, T, 4)), reward=jnp.zeros((n_ep, T))
    )
    buf = buffers.add(buffers.init(jax.tree.map(lambda x: x[0], ep), 8), ep)
    tr = her.sample_low(jax.random.PRNGKey(0), buf, 512, jnp.float32(0.5), env.compute_reward)
    np.testing.assert_array_equal(tr.reward, env.compute_reward(tr.next_obs[:, :3], tr.goal))
    # every goal is either the stored goal of that step or a later achieved goal of that episode
    for o, g in zip(np.asarray(tr.obs), np.asarray(tr.goal), strict=True):
        e, t = next((e, t) for e in range(n_ep) for t in range(T) if np.array_equal(obs[e, t], o))
        later = np.asarray(ag[e, t + 1 :])
        assert np.array_equal(g, goal[e, t]) or any(np.array_equal(g, a) for a in later)
    relabelled = ~np.all(np.isin(np.asarray(tr.goal), np.asarray(goal)), axis=-1)
    assert 0.3 < relabelled.mean() < 0.7
    assert set(np.unique(tr.reward)) <= {-1.0, 0.0} and (tr.reward == 0).any()


def test_her_high_sums_k_rewards():
    env = envs_mjx.make("maze")
    k, n = 3, 4
    T = n * k
    ag = jnp.broadcast_to(jnp.linspace(0, 1, T + 1)[:, None], (T + 1, 3))[None]
    from piper_jax.hierarchy import HighEpisode

    ep = HighEpisode(
        obs=jnp.arange(n + 1, dtype=jnp.float32)[None, :, None],
        ag=ag,
        desired_goal=jnp.full((1, 3), 1.0),
        subgoal_action=jnp.zeros((1, n, 3)),
        env_reward=jnp.zeros((1, n)),
        tested=jnp.zeros((1, n), bool),
    )
    buf = buffers.add(buffers.init(jax.tree.map(lambda x: x[0], ep), 2), ep)
    tr, _, i = her.sample_high(
        jax.random.PRNGKey(0), buf, 64, jnp.float32(0.0), env.compute_reward, k
    )
    steps = np.asarray(i)[:, None] * k + 1 + np.arange(k)
    expected = np.asarray(env.compute_reward(np.asarray(ag[0])[steps], np.ones((1, 1, 3)))).sum(-1)
    np.testing.assert_array_equal(tr.reward, expected)
    np.testing.assert_array_equal(tr.next_obs[:, 0], tr.obs[:, 0] + 1)


def test_the_hinge_reaches_the_low_level_alone_by_default():
    """The default config gives the low level (or the flat policy) the hinge pull of 1e-3
    beyond 5 and the high level none; `low_mean_l2=0` turns it off."""
    from piper_jax import train

    env = envs_mjx.make("maze")
    low, high = train._level_specs(TrainConfig(variant="hier"), env)
    assert (low.mean_l2, low.mean_l2_bound) == (1e-3, 5.0)
    assert (high.mean_l2, high.mean_l2_bound) == (0.0, 0.0)
    flat, none = train._level_specs(TrainConfig(variant="flat", low_mean_l2=0.0), env)
    assert flat.mean_l2 == 0.0 and none is None


def test_the_learned_reward_clip_is_twice_as_wide_for_a_flat_level_by_default():
    """None widens the clip of a flat learned reward (RFLAT, PEBBLE-Dense) to 2/(1-gamma) and
    leaves PIPER's high level and SAC-Dense at 1/(1-gamma); a number applies to each."""
    from piper_jax import train

    env = envs_mjx.make("maze")

    def clip(variant, level, **changes):
        specs = train._level_specs(TrainConfig(variant=variant, **changes), env)
        spec = specs[0 if level == "low" else 1]
        return round(spec.q_min, 6), round(spec.q_max, 6)

    assert clip("rflat", "low") == clip("pebble_dense", "low") == (-200.0, 200.0)
    assert clip("piper", "high") == (-100.0, 100.0) and clip("piper", "low") == (-100.0, 0.0)
    assert clip("sac_dense", "low") == (-100.0, 0.0)
    assert clip("rflat", "low", learned_q_clip_scale=1.0) == (-100.0, 100.0)
    assert clip("piper", "high", learned_q_clip_scale=3) == (-300.0, 300.0)
    for bad in (0.0, "none"):
        with pytest.raises(ValueError, match="learned_q_clip_scale"):
            TrainConfig(variant="rflat", learned_q_clip_scale=bad).validate()
    # every other variant's critics are where the old default (1.0) had them
    from piper_jax.config import IMPLEMENTED_VARIANTS

    for variant in set(IMPLEMENTED_VARIANTS) - {"rflat", "pebble_dense"}:
        for level in ("low", "high") if TrainConfig(variant=variant).hierarchical else ("low",):
            assert clip(variant, level) == clip(variant, level, learned_q_clip_scale=1.0), variant


def test_a_config_is_written_with_the_clip_in_force():
    """config.json records the number None resolved to, so a run reads back as it ran."""
    from experiments import run_dir

    def written(variant, **changes):
        return run_dir.config_to_json(TrainConfig(variant=variant, **changes))

    assert written("rflat")["learned_q_clip_scale"] == 2.0
    assert written("piper")["learned_q_clip_scale"] == 1.0
    assert written("rflat", learned_q_clip_scale=1.0)["learned_q_clip_scale"] == 1.0
    assert run_dir.config_from_json(written("rflat")).q_clip_scale == 2.0


def test_high_auto_entropy_sets_the_high_level_alone():
    """`high_auto_entropy` overrides `auto_entropy` for the high level only; None follows it."""
    from piper_jax import train

    env = envs_mjx.make("maze")
    low, high = train._level_specs(TrainConfig(variant="hac", high_auto_entropy=True), env)
    assert high.auto_entropy and not low.auto_entropy
    low, high = train._level_specs(TrainConfig(variant="hac", auto_entropy=True), env)
    assert high.auto_entropy and low.auto_entropy
    low, high = train._level_specs(
        TrainConfig(variant="hac", auto_entropy=True, high_auto_entropy=False), env
    )
    assert low.auto_entropy and not high.auto_entropy


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="num_envs"):
        TrainConfig(num_envs=0).validate()
    with pytest.raises(ValueError, match="variant"):
        TrainConfig(variant="nope").validate()
    with pytest.raises(ValueError, match="low_mean_l2"):
        TrainConfig(low_mean_l2=-1e-3).validate()
    with pytest.raises(ValueError, match="low_mean_l2_bound"):
        TrainConfig(low_mean_l2_bound=-1.0).validate()
    with pytest.raises(ValueError, match="unknown config field"):
        task_config("maze", not_a_field=3)
    with pytest.raises(ValueError, match="unknown hparam"):
        default_hparams(lr=3)
    with pytest.raises(ValueError, match="valid"):
        TrainConfig(env_overrides=(("bogus", 1),)).validate()
    with pytest.raises(ValueError, match="auto_entropy: expected true or false"):
        TrainConfig(auto_entropy="false").validate()
    with pytest.raises(ValueError, match="high_auto_entropy: expected true or false"):
        TrainConfig(high_auto_entropy=1).validate()
    TrainConfig(high_auto_entropy=None).validate()


def test_set_reads_true_and_false_in_either_spelling():
    from experiments.train_run import parse_sets

    config, _ = parse_sets(["high_auto_entropy=true", "auto_entropy=False", "use_demo=TRUE"])
    assert config == {"high_auto_entropy": True, "auto_entropy": False, "use_demo": True}
