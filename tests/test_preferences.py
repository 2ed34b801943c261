"""PIPER's preference learning: labels, Bradley-Terry, reward model, target network, variants."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy import MAZE_EASY, tiny

import envs_mjx
import piper_jax as pj
from piper_jax import preferences
from piper_jax.preferences import Trajectories


def _traj(ag_after, obs=None, subgoal=None):
    ag_after = jnp.asarray(ag_after, jnp.float32)
    p, length, g = ag_after.shape
    return Trajectories(
        obs=jnp.zeros((p, length, 2)) if obs is None else obs,
        action=jnp.zeros((p, length, g)),
        subgoal=jnp.zeros((p, length, g)) if subgoal is None else subgoal,
        ag_after=ag_after,
        desired_goal=jnp.zeros((p, g)),
    )


REWARD = envs_mjx.make("maze").compute_reward  # eps 0.05


def test_bradley_terry_loss_and_gradient_by_hand():
    r1, r2, y = jnp.array([1.0, -0.5, 0.2]), jnp.array([0.0, 0.5, 0.2]), jnp.array([1.0, 0.0, 0.5])
    loss = preferences.bradley_terry_loss(r1, r2, y)
    p1 = np.exp(r1) / (np.exp(r1) + np.exp(r2))
    expected = -np.mean(y * np.log(p1) + (1 - y) * np.log(1 - p1))
    np.testing.assert_allclose(loss, expected, rtol=1e-6)
    # d loss / d r1 = (p1 - y) / P
    grad = jax.grad(lambda a: preferences.bradley_terry_loss(a, r2, y))(r1)
    np.testing.assert_allclose(grad, (p1 - y) / 3, rtol=1e-5)


def test_labels_sparse_hindsight_ties_and_alpha():
    goal = jnp.array([[1.0, 1.0], [1.0, 1.0], [5.0, 5.0]])
    # pair 0: first reaches the goal at its last step; pair 1: second does; pair 2: neither (tie)
    first = _traj([[[0, 0], [1, 1]], [[0, 0], [0, 0]], [[0, 0], [0, 0]]])
    second = _traj([[[0, 0], [0, 0]], [[1, 1], [1, 1]], [[2, 2], [2, 2]]])
    label, sparse, alpha_term = preferences.label_pairs(first, second, goal, REWARD, None, 0.0)
    np.testing.assert_array_equal(label, [1.0, 0.0, 0.5])
    np.testing.assert_array_equal(sparse, label)
    np.testing.assert_array_equal(alpha_term, 0.0)
    # with a hindsight goal taken from the second trajectory, pair 2 is no longer a tie
    relabelled = goal.at[2].set(jnp.array([2.0, 2.0]))
    label, _, _ = preferences.label_pairs(first, second, relabelled, REWARD, None, 0.0)
    assert float(label[2]) == 0.0

    # the alpha * V_L term breaks the tie: V_L is higher for the first trajectory's subgoals
    def value_fn(obs, subgoal):
        return -jnp.abs(subgoal).sum(-1)  # V_L = -|g|: small subgoals are "feasible"

    sub1 = jnp.zeros((3, 2, 2))
    sub2 = jnp.ones((3, 2, 2))
    f = _traj(first.ag_after, subgoal=sub1)
    s = _traj(second.ag_after, subgoal=sub2)
    label, sparse, alpha_term = preferences.label_pairs(f, s, goal, REWARD, value_fn, 1e-3)
    assert float(sparse[2]) == 0.5 and float(label[2]) == 1.0
    np.testing.assert_array_equal(label[:2], [1.0, 0.0])  # a small alpha never flips a decision
    np.testing.assert_allclose(alpha_term, 0.5 * 1e-3 * 4.0)


def test_hindsight_goal_comes_from_the_pair_or_the_buffer():
    key = jax.random.PRNGKey(0)
    first = _traj(jnp.arange(2 * 3 * 2).reshape(2, 3, 2) * 1.0)
    second = _traj(100 + jnp.arange(2 * 3 * 2).reshape(2, 3, 2) * 1.0)
    buffer_goals = -jnp.ones((2, 2))
    goals = jax.vmap(
        lambda k: preferences.hindsight_goal(k, first, second, buffer_goals, jnp.float32(0.8))
    )(jax.random.split(key, 500))
    from_buffer = np.all(np.asarray(goals) == -1.0, axis=-1)
    assert 0.12 < from_buffer.mean() < 0.28
    pool = set(map(tuple, np.concatenate([first.ag_after[0], second.ag_after[0]]).tolist()))
    assert all(tuple(g) in pool for g in np.asarray(goals[:, 0])[~from_buffer[:, 0]].tolist())
    none = preferences.hindsight_goal(key, first, second, buffer_goals, jnp.float32(0.0))
    np.testing.assert_array_equal(none, buffer_goals)


def test_reward_target_update_formula():
    spec = preferences.RewardSpec(hidden=(8,), activation="tanh", in_size=3)
    state = preferences.init(spec, jax.random.PRNGKey(0))
    state = state.replace(params=jax.tree.map(lambda x: x + 1.0, state.params))
    new = preferences.polyak_update(state, jnp.float32(0.8))
    t, o = jax.tree.leaves(state.target_params)[0], jax.tree.leaves(state.params)[0]
    np.testing.assert_allclose(jax.tree.leaves(new.target_params)[0], 0.8 * t + 0.2 * o, rtol=1e-6)
    no_target = preferences.polyak_update(state, jnp.float32(0.0))
    np.testing.assert_array_equal(jax.tree.leaves(no_target.target_params)[0], o)


def test_reward_model_learns_a_known_preference():
    """Steps with a larger first input feature are better: labels from the true sum."""
    spec = preferences.RewardSpec(hidden=(32, 32), activation="tanh", in_size=2)
    state = preferences.init(spec, jax.random.PRNGKey(0))
    inputs = lambda obs, goal, action: obs

    def batch(key):
        k1, k2 = jax.random.split(key)
        o1 = jax.random.normal(k1, (64, 5, 2))
        o2 = jax.random.normal(k2, (64, 5, 2))
        t1, t2 = _traj(jnp.zeros((64, 5, 1)), obs=o1), _traj(jnp.zeros((64, 5, 1)), obs=o2)
        label = preferences.pil_label(o1[..., 0].sum(-1), o2[..., 0].sum(-1))
        return preferences.PreferenceBatch(
            first=t1,
            second=t2,
            goal=jnp.zeros((64, 1)),
            label=label,
            sparse_label=label,
            alpha_term=jnp.zeros(64),
        )

    def step(s, key):
        return preferences.update(spec, s, batch(key), inputs, jnp.float32(3e-3))

    state, metrics = jax.jit(
        lambda s: jax.lax.scan(step, s, jax.random.split(jax.random.PRNGKey(1), 400))
    )(state)
    assert float(metrics["accuracy"][-50:].mean()) > 0.9
    assert float(metrics["loss"][-50:].mean()) < float(metrics["loss"][:10].mean())
    assert float(metrics["saturated"][-50:].mean()) < 0.5


def test_saturated_counts_the_flat_tails():
    r = jnp.array([[0.999, -0.995, 0.5, 0.0]])
    assert float(preferences.saturated(r)) == 0.5


def test_reward_lr_follows_the_reward_model_width():
    """1e-4 for the paper's 3 x 512 (1e-3 collapsed there), 1e-3 for narrow quick models."""
    paper = pj.task_config("maze", "piper")
    quick = pj.quick_config("maze", "piper")
    assert float(pj.default_hparams("maze", "piper", paper).reward_lr) == pytest.approx(1e-4)
    assert float(pj.default_hparams("maze", "piper").reward_lr) == pytest.approx(1e-4)
    assert float(pj.default_hparams("maze", "piper", quick).reward_lr) == pytest.approx(1e-3)
    hp = pj.default_hparams("maze", "piper", quick, reward_lr=5e-4)
    assert float(hp.reward_lr) == pytest.approx(5e-4)


def test_every_pair_gets_a_hindsight_goal_by_default():
    """The paper scores every pair on a hindsight goal (the release: 0.8); No-HR never does."""
    assert float(pj.default_hparams("kitchen", "piper").pref_relabel_prob) == 1.0
    assert float(pj.default_hparams("kitchen", "piper_no_hr").pref_relabel_prob) == 0.0
    hp = pj.default_hparams("kitchen", "piper", pref_relabel_prob=0.8)
    assert float(hp.pref_relabel_prob) == pytest.approx(0.8)


def test_a_variant_name_can_carry_its_own_hparams():
    """ "piper@value_reg_weight=1e-2" is PIPER's program with alpha 1e-2, over --set's value."""
    from piper_jax.config import split_variant

    assert split_variant("piper") == ("piper", {})
    assert split_variant("hier@high_action_l2=1,bc_weight=0") == (
        "hier",
        {"high_action_l2": 1.0, "bc_weight": 0.0},
    )
    hp = pj.default_hparams("push", "piper@value_reg_weight=1e-2", value_reg_weight=5.0)
    assert float(hp.value_reg_weight) == pytest.approx(1e-2)
    # the base variant's own values still apply under a spec of another field
    assert float(pj.default_hparams("push", "piper_no_v@bc_weight=0").value_reg_weight) == 0.0
    assert pj.task_config("push", "piper@value_reg_weight=1e-2").variant == "piper"
    for bad, needle in [
        ("piper@", "key=value"),
        ("piper@nope=1", "not a hyper-parameter"),
        ("piper@hidden=1", "not a hyper-parameter"),
        ("piper@value_reg_weight=big", "not a number"),
    ]:
        with pytest.raises(ValueError, match=needle):
            split_variant(bad)


def test_hindsight_goal_at_probability_one_is_always_achieved():
    """With probability 1 every pair's goal is one of its two trajectories' achieved goals."""
    pairs, length = 64, 5
    first = _traj(jnp.zeros((pairs, length, 2)))
    second = _traj(jnp.ones((pairs, length, 2)))
    desired = jnp.full((pairs, 2), 7.0)
    goal = preferences.hindsight_goal(jax.random.PRNGKey(0), first, second, desired, 1.0)
    assert not bool(jnp.any(goal == 7.0))
    assert bool(jnp.all((goal == 0.0) | (goal == 1.0)))


@pytest.fixture(scope="module")
def piper_maze():
    return pj.make_train(tiny("maze", "piper", env_overrides=MAZE_EASY))


def test_high_level_rewards_come_from_the_target_network(piper_maze):
    """The trainer's own high-level SAC batch reads the TARGET reward network."""
    trainer = piper_maze
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze"))
    state, _ = jax.jit(trainer.run_chunk)(state)
    batch_fn = jax.jit(trainer.high_batch)
    key = jax.random.PRNGKey(1)
    r = batch_fn(state, key).reward
    # perturb the ONLINE parameters: the rewards must not change
    online = jax.tree.map(lambda x: x + 0.5, state.reward.params)
    r_online = batch_fn(state.replace(reward=state.reward.replace(params=online)), key).reward
    np.testing.assert_array_equal(r, r_online)
    # perturb the TARGET parameters: they must
    target = jax.tree.map(lambda x: x + 0.5, state.reward.target_params)
    r_target = batch_fn(state.replace(reward=state.reward.replace(target_params=target)), key)
    assert not np.allclose(r, r_target.reward)
    assert float(jnp.abs(r).max()) < 1.0  # tanh output, not the summed env reward in [-k, 0]
    assert not set(np.unique(np.asarray(r))) <= set(range(-15, 1))


def test_vmapped_variants_match_one_by_one(piper_maze):
    trainer = piper_maze
    variants = ["piper", "piper_no_v", "piper_no_hr", "piper_no_target"]
    hps = [pj.default_hparams("maze", v) for v in variants]
    keys = jnp.stack([jax.random.PRNGKey(3)] * len(variants))
    states, metrics = jax.jit(jax.vmap(lambda k, h: trainer.run_chunk(trainer.init(k, h))))(
        keys, pj.stack_hparams(hps)
    )
    # one by one through the same two programs as the test above (jit caches on the function),
    # so only the vmapped program is compiled here
    init, run_chunk = jax.jit(trainer.init), jax.jit(trainer.run_chunk)
    for i, hp in enumerate(hps):
        single, m = run_chunk(init(keys[i], hp))
        np.testing.assert_allclose(
            np.asarray(m["reward/loss"]),
            np.asarray(metrics["reward/loss"][i]),
            rtol=2e-4,
            atol=1e-5,
        )
        a = jax.tree.leaves(single.high.actor)[-1]
        np.testing.assert_allclose(
            a, jax.tree.leaves(states.high.actor)[-1][i], rtol=1e-3, atol=1e-4
        )
    # the variants really differ: no-V has no alpha term, no-HR has more ties
    assert float(metrics["reward/alpha_term"][1].max()) == 0.0
    assert float(metrics["reward/ties"][2].mean()) >= float(metrics["reward/ties"][0].mean())


def test_rflat_end_to_end():
    trainer = pj.make_train(tiny("maze", "rflat"))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams("maze", "rflat"))
    state, metrics = jax.jit(trainer.run_chunk)(state)
    assert state.high is None and state.reward is not None
    assert np.isfinite(np.asarray(metrics["reward/loss"])).all()
    assert np.isfinite(np.asarray(metrics["low/critic_loss"])).all()


# push stands for the three tabletop tasks (one env family; each env has its own tests in
# test_manipulation): its program compiles in 84 s cold on this 2-core machine, hollow's (40
# contacts) in 105 s. pick_place, hollow and kitchen (whose env, demo and primitives have their
# own tests) run with -m slow.
@pytest.mark.parametrize(
    "task",
    [
        pytest.param("pick_place", marks=pytest.mark.slow),
        "push",
        pytest.param("hollow", marks=pytest.mark.slow),
        pytest.param("kitchen", marks=pytest.mark.slow),
    ],
)
def test_piper_on_every_task(task):
    trainer = pj.make_train(tiny(task, "piper"))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams(task))
    state, metrics = jax.jit(trainer.run_chunk)(state)
    for name in ("reward/loss", "high/critic_loss", "low/critic_loss", "low/bc_loss"):
        assert np.isfinite(np.asarray(metrics[name])).all(), name
    assert 0.0 <= float(metrics["reward/accuracy"].mean()) <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize("task", envs_mjx.TASKS)
@pytest.mark.parametrize("variant", pj.VARIANTS)
def test_every_variant_on_every_task(task, variant):
    trainer = pj.make_train(tiny(task, variant))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), pj.default_hparams(task, variant))
    _, metrics = jax.jit(trainer.run_chunk)(state)
    losses = [v for name, v in metrics.items() if name.endswith("critic_loss")]  # RAPS: high only
    assert losses and all(np.isfinite(np.asarray(v)).all() for v in losses)
