"""Every registered zbgym environment against Gymnasium's rules (built from the registry)."""
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import zbgym  # noqa: F401  (registers the environments)

ENV_IDS = sorted(i for i in gym.registry if i.startswith("zbgym/"))
# Repose and Hopper run their `tiny` presets in CI.
KWARGS = {"zbgym/Repose-v0": {"fidelity": "tiny"}, "zbgym/Hopper-v0": {"fidelity": "tiny"}}


def make(env_id, **kw):
    return gym.make(env_id, **{**KWARGS.get(env_id, {}), **kw})


def test_all_five_are_registered():
    assert ENV_IDS == ["zbgym/Drop-v0", "zbgym/Hopper-v0", "zbgym/Repose-v0", "zbgym/Roll-v0", "zbgym/Slip-v0"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_with_warnings_as_errors(env_id):
    env = make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rewards(env_id):
    def rollout():
        env = make(env_id)
        env.reset(seed=7)
        env.action_space.seed(7)
        out = []
        for _ in range(2):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            out.append((obs.tobytes(), reward, info["seed"], info["parameters"]))
        return out
    assert rollout() == rollout()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_step_contract_and_render(env_id):
    env = make(env_id, render_mode="rgb_array")
    obs, info = env.reset(seed=1)
    assert obs.dtype == np.float32 and obs[0] == 0.0 and obs[1] == env.unwrapped.target
    obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert reward == pytest.approx(-info["relative_error"]) and reward <= 0
    assert obs[0] == pytest.approx(info[env.unwrapped.observable], rel=1e-6)
    # The middle of the action box is the middle of the parameter ranges.
    for name, (lo, hi) in env.unwrapped.ranges.items():
        assert info["parameters"][name] == pytest.approx((lo + hi) / 2)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0  # not a blank picture


def test_budget_truncates_and_tolerance_terminates():
    env = gym.make("zbgym/Drop-v0", max_episode_steps=2)
    env.reset(seed=0)
    assert not env.step(np.array([-1.0], np.float32))[3]
    assert env.step(np.array([-1.0], np.float32))[3]  # truncated at the budget
    env = gym.make("zbgym/Drop-v0", tolerance=10.0)  # any error is below 1000 %
    env.reset(seed=0)
    assert env.step(np.array([0.0], np.float32))[2]


def test_drop_target_choice():
    assert gym.make("zbgym/Drop-v0").unwrapped.target == 4.69
    assert gym.make("zbgym/Drop-v0", target="max").unwrapped.target == 6.0
    assert gym.make("zbgym/Drop-v0", target=5.5).unwrapped.target == 5.5
    with pytest.raises(ValueError, match="target"):
        gym.make("zbgym/Drop-v0", target="median")


def test_ranges_and_fixed_parameters_by_keyword():
    env = gym.make("zbgym/Slip-v0", ranges={"mu_s_pw": (0.5, 0.6)}, fixed_parameters={"e_pw": 0.5})
    env.reset(seed=0)
    info = env.step(np.array([1.0], np.float32))[4]
    assert info["parameters"]["mu_s_pw"] == pytest.approx(0.6)
    assert info["parameters"]["e_pw"] == 0.5
    with pytest.raises(ValueError, match="outside"):
        gym.make("zbgym/Slip-v0", ranges={"mu_s_pw": (-1.0, 0.6)})


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickling(env_id):
    env = make(env_id)
    env.reset(seed=3)
    env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    # The clone is the same environment: the same next step, bit for bit, from the same state.
    assert (clone.unwrapped.target, clone.unwrapped.ranges) == (env.unwrapped.target, env.unwrapped.ranges)
    action = env.action_space.sample()
    obs, reward, *_, info = env.step(action)
    obs2, reward2, *_, info2 = clone.step(action)
    assert obs.tobytes() == obs2.tobytes() and reward == reward2 and info2["seed"] == info["seed"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sync_vector_env(env_id):
    envs = gym.vector.SyncVectorEnv([lambda: make(env_id) for _ in range(2)])
    envs.reset(seed=[1, 2])
    obs, rewards, *_ = envs.step(np.zeros(envs.action_space.shape, np.float32))
    assert obs.shape == (2, 2) and rewards.shape == (2,)
    envs.close()


def test_async_vector_env_spawn():
    # One environment in each of two spawned processes, made by "module:id".
    for env_id in ("zbgym/Drop-v0", "zbgym/Repose-v0"):
        kw = KWARGS.get(env_id, {})
        envs = gym.vector.AsyncVectorEnv([lambda: gym.make(f"zbgym:{env_id}", **kw) for _ in range(2)],
                                         context="spawn")
        envs.reset(seed=[1, 2])
        obs, rewards, *_ = envs.step(np.zeros(envs.action_space.shape, np.float32))
        assert obs.shape == (2, 2) and np.all(rewards <= 0)
        envs.close()
