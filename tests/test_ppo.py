"""PPO: learning on a small problem, the vmapped grid, determinism, sharding over devices."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from jaxsel.agents.config import Hyperparams, TrainConfig
from jaxsel.cli.parsers import parse_grid
from jaxsel.errors import JaxselError
from jaxsel.reward import RewardConfig, RewardWeights
from jaxsel.run import RunSpec, train_run
from jaxsel.run.training import compiled_rescore, compiled_train, train_programs
from jaxsel.search import select as S
from jaxsel.search.config import SelectionConfig

from .conftest import xor_table
from .test_reward import table

# One worker: its runs and test_cli's share the compiled programs of one config and table shape.
pytestmark = pytest.mark.xdist_group("tiny_xor")

TINY = TrainConfig(
    num_envs=16,
    num_steps=8,
    total_steps=16 * 8 * 2 * 4,
    update_epochs=2,
    num_minibatches=2,
    hidden=(32,),
    updates_per_chunk=2,
    calibrate_every=2,
    calibration_subsets=3,
)


def xor_dataset(extra_noise=4, n=800):
    X, y = xor_table(n)
    rng = np.random.default_rng(1)
    X = np.concatenate([X, rng.standard_normal((n, extra_noise)).astype(np.float32)], axis=1)
    return table(X, y)


def spec(config=TINY, grid=None, seeds=(0,), devices=1):
    return RunSpec(
        config=config,
        base=Hyperparams(),
        grid=parse_grid(grid),
        seeds=list(seeds),
        weights=RewardWeights.default(),
        reward_config=RewardConfig(teacher="rf"),  # the trial has tests of its own
        selection=SelectionConfig(polish_fits=8),
        devices=devices,
    )


@pytest.fixture(scope="module")
def xor():
    return xor_dataset()


def test_learns_the_xor_pair(xor, tmp_path, capsys):
    cfg = TrainConfig(**{**TINY.__dict__, "total_steps": 16 * 8 * 2 * 15, "calibrate_every": 0})
    doc = train_run(xor, spec(cfg), out=tmp_path, progress=2)
    err = capsys.readouterr().err  # progress bars through training and through selection
    assert "chunks: 100%" in err and "selection: 100%" in err and "RF polish" in err
    # Both XOR features, at most two of the six noise columns: at this tiny budget a noise
    # column's RF/proxy jitter is of the order of its 0.004 count penalty.
    assert {"f0", "f1"} <= set(doc["selected"]) and len(doc["selected"]) <= 4
    assert doc["metrics"]["rf_test"]["f1"] > 0.9
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    returns = [x["episode_return"] for x in lines]
    assert np.mean(returns[-3:]) > returns[0] + 0.05  # learning is visible (first chunk: untrained)
    scores = doc["feature_scores"]
    assert min(scores["f0"], scores["f1"]) > max(
        v for k, v in scores.items() if k not in ("f0", "f1") and v is not None
    )


def test_grid_expands_seeds_times_hyperparameters():
    from jaxsel.agents.config import expand_grid

    hps, seeds, rows = expand_grid(Hyperparams(), parse_grid(["lr=1e-3,3e-3", "clip=0.1"]), [0, 1])
    assert seeds == [0, 0, 1, 1]
    assert rows == [{"lr": 1e-3, "clip_eps": 0.1}, {"lr": 3e-3, "clip_eps": 0.1}] * 2
    np.testing.assert_allclose(np.asarray(hps.lr), [1e-3, 3e-3, 1e-3, 3e-3])
    np.testing.assert_allclose(np.asarray(hps.clip_eps), 0.1)


@pytest.mark.slow  # a two-agent grid's programs, ~15 s; -m slow
def test_grid_trains_every_combination(xor, tmp_path, monkeypatch):
    """A grid trained by the one-agent program: every agent reported, with its own curves
    (same-seed determinism of a whole run: ``test_cli.py``). The run ends on a refit of the calibration map, and what selection
    receives is scored on that map: the best subsets and the episodes in progress."""
    from jaxsel import env as E
    from jaxsel.reward import reward_of_words

    seen = {}
    real_select = S.select

    def spy(reward, runner, env_params, *args, **kwargs):
        seen.update(runner=runner, env_params=env_params)
        return real_select(reward, runner, env_params, *args, **kwargs)

    monkeypatch.setattr(S, "select", spy)
    s = spec(grid=["lr=1e-3,3e-3"])
    doc = train_run(xor, s, out=tmp_path / "a", progress=False)
    runner, params = seen["runner"], seen["env_params"]
    best = jax.vmap(reward_of_words, in_axes=(None, 0))(params.reward, runner.best_words)
    np.testing.assert_allclose(runner.best_score, np.asarray(best), atol=1e-5)
    in_progress = jax.vmap(jax.vmap(E.rescore, in_axes=(0, None)), in_axes=(0, None))(
        runner.env_state, params
    )
    np.testing.assert_allclose(runner.env_state.score, in_progress.score, atol=1e-5)
    assert sorted((a["seed"], a["hyperparams"]["lr"]) for a in doc["agents"]) == [
        (0, 1e-3),
        (0, 3e-3),
    ]
    lines = [json.loads(x) for x in (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) == TINY.num_chunks
    assert len(lines[0]["episode_return_per_agent"]) == 2
    for key in (
        "episode_return",
        "value_loss",
        "policy_loss",
        "entropy",
        "approx_kl",
        "clip_frac",
        "n_features",
        "jaccard",
    ):
        assert key in lines[0]
    assert "after_spearman" in lines[1]["calibration"]


def test_grid_parse_errors():
    for bad, msg in (
        (["lr"], "name=v1"),
        (["lr=a,b"], "numbers"),
        (["foo=1"], "unknown"),
        (["lr=-1"], r"must lie in \(0, ∞\)"),
        (["lr=1e-3", "lr=1e-2"], "given twice"),
    ):
        with pytest.raises(JaxselError, match=msg):
            parse_grid(bad)


def test_more_devices_than_visible_are_refused(xor):
    n = len(jax.devices())
    with pytest.raises(JaxselError, match=f"only {n} device"):
        train_run(xor, spec(devices=n + 1), progress=False)


def _np_gae(rewards, values, dones, last_value, gamma, lam):
    adv = np.zeros_like(rewards)
    next_adv, next_value = np.zeros_like(last_value), last_value
    for t in reversed(range(len(rewards))):
        nonterminal = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * nonterminal - values[t]
        next_adv = delta + gamma * lam * nonterminal * next_adv
        adv[t], next_value = next_adv, values[t]
    return adv


def test_gae_matches_a_numpy_reference():
    from jaxsel.agents.ppo import gae

    rng = np.random.default_rng(0)
    T_, E_ = 12, 5
    rewards = rng.normal(size=(T_, E_)).astype(np.float32)
    values = rng.normal(size=(T_, E_)).astype(np.float32)
    dones = rng.random((T_, E_)) < 0.25
    last = rng.normal(size=E_).astype(np.float32)
    got = gae(rewards, values, dones, last, 0.9, 0.8)
    want = _np_gae(rewards, values, dones.astype(np.float32), last, 0.9, 0.8)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)


def test_ppo_loss_matches_a_numpy_reference():
    from jaxsel.agents.ppo import Transition, ppo_loss

    rng = np.random.default_rng(1)
    n, a = 32, 6
    logits = rng.normal(size=(n, a)).astype(np.float32)
    mask = rng.random((n, a)) < 0.7
    mask[:, 0] = True
    action = np.array([rng.choice(np.flatnonzero(m)) for m in mask])
    old_logp = rng.normal(-1.5, 0.5, n).astype(np.float32)
    value = rng.normal(size=n).astype(np.float32)
    old_value = value + rng.normal(0, 0.5, n).astype(np.float32)
    adv = rng.normal(size=n).astype(np.float32)
    targets = rng.normal(size=n).astype(np.float32)
    hp, clip = Hyperparams(vf_coef=0.5, ent_coef=0.01), 0.2
    t = Transition(None, action, mask, old_logp, old_value, None, None)
    total, (v_loss, pg, entropy, _, clip_frac) = ppo_loss(logits, value, t, adv, targets, clip, hp)

    z = np.where(mask, logits.astype(np.float64), -np.inf)
    logp_all = z - np.log(np.exp(z - z.max(1, keepdims=True)).sum(1, keepdims=True))
    logp_all -= z.max(1, keepdims=True)
    logp = logp_all[np.arange(n), action]
    ratio = np.exp(logp - old_logp)
    a_norm = (adv - adv.mean()) / (adv.std() + 1e-8)
    want_pg = -np.minimum(ratio * a_norm, np.clip(ratio, 1 - clip, 1 + clip) * a_norm).mean()
    v_clip = old_value + np.clip(value - old_value, -clip, clip)
    want_v = 0.5 * np.maximum((value - targets) ** 2, (v_clip - targets) ** 2).mean()
    p = np.exp(logp_all)
    want_ent = -np.where(mask, p * np.where(mask, logp_all, 0.0), 0.0).sum(1).mean()
    np.testing.assert_allclose(float(pg), want_pg, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(v_loss), want_v, rtol=1e-5)
    np.testing.assert_allclose(float(entropy), want_ent, rtol=1e-5)
    np.testing.assert_allclose(float(total), want_pg + 0.5 * want_v - 0.01 * want_ent, rtol=1e-5)
    assert float(clip_frac) == pytest.approx((np.abs(ratio - 1) > clip).mean())


def test_best_subset_is_rescored_when_the_map_changes(xor):
    """Across chunks every score is the current map's: after a change that lowers every
    reward, the best score is the best subset's reward under the new map, not a stale score
    (kept by the best, or by an episode in progress that then ends) no new subset can reach;
    with a grid of count penalties, under each agent's own."""
    from jaxsel import env as E
    from jaxsel.agents.config import expand_grid
    from jaxsel.agents.ppo import agent_env
    from jaxsel.reward import reward_of_words
    from jaxsel.reward.host import Reward

    reward = Reward(xor)
    for grid in (["lr=1e-3,3e-3"], ["count=0.001,0.2"]):  # the reward's λ, then each agent's
        hps, seeds, _ = expand_grid(Hyperparams(), parse_grid(grid), [0])
        before = E.EnvParams(reward=reward.params, start_features=TINY.start_features)
        init_v, chunk_v = compiled_train(TINY)
        rs = init_v(jax.numpy.stack([jax.random.PRNGKey(s) for s in seeds]), hps, before)
        rs, _ = chunk_v(rs, hps, before)
        harsher = reward.params.weights.replace(count_penalty=0.2, corr_penalty=0.3)
        after = before.replace(reward=reward.params.replace(weights=harsher))
        rs = compiled_rescore()(rs, hps, after)  # what the run does after each refit of the map
        rs, _ = chunk_v(rs, hps, after)
        own = jax.vmap(agent_env, in_axes=(None, 0))(after, hps).reward
        want = jax.vmap(reward_of_words)(own, rs.best_words)
        np.testing.assert_allclose(np.asarray(rs.best_score), np.asarray(want), atol=1e-5)


def test_orthogonal_init_without_lapack():
    from jaxsel.initializers import orthogonal

    for shape in ((24, 64), (64, 64), (64, 1)):
        w = np.asarray(orthogonal(2.0)(jax.random.PRNGKey(0), shape))
        small = min(shape)
        gram = w.T @ w if shape[0] >= shape[1] else w @ w.T
        np.testing.assert_allclose(gram, 4.0 * np.eye(small), atol=1e-4)
    # vmapped over agents (the grid's init) it stays plain ops: no LAPACK custom call.
    hlo = (
        jax.jit(jax.vmap(lambda k: orthogonal()(k, (24, 64))))
        .lower(jax.random.split(jax.random.PRNGKey(0), 3))
        .as_text()
    )
    assert "lapack" not in hlo.lower()


def test_training_program_has_no_lapack_calls(xor):
    """LAPACK's batched FFI kernels (potrf, geqrf) deadlocked inside the vmapped training
    program on 2 cores; the compiled init and chunk must not contain any."""
    from jaxsel import env as E
    from jaxsel.agents.config import expand_grid
    from jaxsel.reward.host import Reward

    reward = Reward(xor)
    hps, seeds, _ = expand_grid(Hyperparams(), parse_grid(["lr=1e-3,3e-3"]), [0])
    env_params = E.EnvParams(reward=reward.params, start_features=TINY.start_features)
    init_v, chunk_v = compiled_train(TINY)
    keys = jax.numpy.stack([jax.random.PRNGKey(s) for s in seeds])
    init_program, _ = train_programs(TINY.program_key())
    lowered = init_program.lower(keys, hps, env_params, jax.numpy.int32(TINY.num_updates))
    assert "lapack" not in lowered.as_text().lower()
    rs = init_v(keys, hps, env_params)
    assert "lapack" not in chunk_v.program.lower(rs, hps, env_params).as_text().lower()
