"""Any .pomdp file as a Gymnasium environment: the classic files of the repository, the env
checker, the exact belief against the standalone filter, the vector env against single envs,
and the refusals."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import finger_pomdp
from finger_pomdp import PomdpFileEnv, PomdpFileVectorEnv, TabularFilter, TabularPomdp, errors

from conftest import REPO

MODELS = REPO / "crates" / "pomdp-classics" / "models"


@pytest.mark.parametrize("name", ["tiger.pomdp", "hallway2.pomdp", "tag.pomdp"])
def test_every_classic_passes_the_env_checker(name: str) -> None:
    for belief in (False, True):
        env = PomdpFileEnv(MODELS / name, horizon=30, belief=belief)
        check_env(env, skip_render_check=True)
        assert env.discount == 0.95


def test_gym_make_builds_it_from_a_path() -> None:
    env = gym.make(finger_pomdp.FILE_ENV_ID, path=str(MODELS / "tiger.pomdp"), belief=True)
    obs, info = env.reset(seed=3)
    assert obs["obs"] == 2, "no observation before the first action"
    assert np.allclose(obs["belief"], [0.5, 0.5])
    assert info["state"] in (0, 1)


def test_the_belief_is_the_standalone_filters_on_the_same_actions_and_observations() -> None:
    text = (MODELS / "hallway2.pomdp").read_text()
    env = PomdpFileEnv(text=text, horizon=50, belief=True)
    model = TabularPomdp.from_pomdp(text)
    rng = np.random.default_rng(0)
    for seed in range(5):
        filt = TabularFilter(model)
        obs, info = env.reset(seed=seed)
        assert np.allclose(obs["belief"], model.start(), atol=1e-7)
        done = False
        while not done:
            a = int(rng.integers(env.action_space.n))
            before = info["state"]
            obs, reward, terminated, truncated, info = env.step(a)
            filt.update(a, obs["obs"])
            np.testing.assert_allclose(env.belief_array(), filt.belief, atol=1e-12)
            np.testing.assert_allclose(obs["belief"], filt.belief, atol=1e-6)
            assert filt.belief[info["state"]] > 0.0, "the true state is in the belief's support"
            # The reward is the expected R(s, a) of the state the step left (rounded to f32).
            assert reward == pytest.approx(env.reward(before, a), rel=1e-6)
            done = terminated or truncated


def test_tigers_rewards_and_discounted_return() -> None:
    env = PomdpFileEnv(MODELS / "tiger.pomdp", horizon=10)
    assert env.reward(0, 0) == -1.0 and env.reward(0, 1) == -100.0 and env.reward(0, 2) == 10.0
    env.reset(seed=0)
    total = 0.0
    for t in range(10):
        _, reward, terminated, truncated, info = env.step(0)
        total += 0.95**t * reward
        assert (terminated, truncated) == (False, t == 9)
    assert info["discounted_return"] == pytest.approx(total)
    with pytest.raises(errors.EpisodeOverError):
        env.step(0)


def test_the_vector_env_plays_the_episodes_of_single_envs_seeded_s_plus_i() -> None:
    path = MODELS / "tag.pomdp"
    n, horizon = 4, 12
    vec = PomdpFileVectorEnv(n, path, horizon=horizon, belief=True)
    singles = [PomdpFileEnv(path, horizon=horizon, belief=True) for _ in range(n)]
    obs, info = vec.reset(seed=7)
    for i, env in enumerate(singles):
        o, inf = env.reset(seed=7 + i)
        assert obs["obs"][i] == o["obs"] and info["state"][i] == inf["state"]
    rng = np.random.default_rng(1)
    ended = [False] * n
    for _ in range(30):
        actions = rng.integers(vec.single_action_space.n, size=n)
        obs, reward, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            if ended[i]:
                o, inf = env.reset()
                r, te, tr = 0.0, False, False
                ended[i] = False
            else:
                o, r, te, tr, inf = env.step(int(actions[i]))
                ended[i] = te or tr
            assert obs["obs"][i] == o["obs"] and reward[i] == r
            assert (terminated[i], truncated[i]) == (te, tr)
            assert info["state"][i] == inf["state"]
            np.testing.assert_array_equal(obs["belief"][i], o["belief"])


def test_bad_files_and_bad_actions_are_refused() -> None:
    text = (MODELS / "tiger.pomdp").read_text()
    bad = text.replace("tiger-left : hear-left 0.85", "tiger-left : hear-left 0.95")
    with pytest.raises(errors.PomdpParseError) as e:
        PomdpFileEnv(text=bad)
    assert e.value.line > 0 and f"line {e.value.line}" in str(e.value)
    with pytest.raises(errors.PomdpModelError):
        PomdpFileEnv(text=text, horizon=0)
    with pytest.raises(ValueError):
        PomdpFileEnv()
    env = PomdpFileEnv(text=text)
    env.reset(seed=0)
    with pytest.raises(errors.InvalidActionError):
        env.step(3)
    with pytest.raises(errors.InvalidActionError):
        env.step(1.5)
    vec = PomdpFileVectorEnv(2, text=text)
    vec.reset(seed=0)
    with pytest.raises(errors.ShapeError):
        vec.step(np.zeros(3, np.int64))
