"""RND: the intrinsic reward falls where the agent keeps going and stays high where it never went."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import A2C, DQN, PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecFrameStack

from sb3_hacl.exploration import ObservationFeatures, RNDCallback


class FewStates(gym.Env):
    """Observations from Discrete(40), but the agent only ever sees 0..3."""

    observation_space = spaces.Discrete(40)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return 0, {}

    def step(self, action):
        self._t += 1
        return int(self.np_random.integers(4)), 0.0, False, self._t >= 25, {}


class Frames(gym.Env):
    """36x36 grey frames; a bright square moves with the actions."""

    observation_space = spaces.Box(0, 255, (36, 36, 1), dtype=np.uint8)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._x, self._t = 10, 0
        return self._frame(), {}

    def _frame(self):
        frame = np.zeros((36, 36, 1), dtype=np.uint8)
        frame[10:16, self._x : self._x + 6] = 200
        return frame

    def step(self, action):
        self._t += 1
        self._x = int(np.clip(self._x + (1 if action else -1), 0, 30))
        return self._frame(), 0.0, False, self._t >= 20, {}


def _trained_rnd(seed=0):
    venv = make_vec_env(FewStates, n_envs=4, seed=seed)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=4, seed=seed)
    rnd = RNDCallback(warmup_steps=16, learning_rate=1e-3)
    model.learn(128, callback=rnd)  # the warm-up and one rollout
    before = rnd.intrinsic_reward(np.arange(4))
    model.learn(6000, callback=rnd, reset_num_timesteps=False)
    return rnd, before


def test_the_intrinsic_reward_falls_on_seen_observations_and_stays_high_on_new_ones():
    rnd, before = _trained_rnd()
    seen = rnd.intrinsic_reward(np.arange(4))
    new = rnd.intrinsic_reward(np.arange(4, 40))
    assert seen.mean() < 0.2 * before.mean()  # the predictor learned what it was shown
    assert new.min() > 10 * seen.max()  # and nothing about what it never saw
    assert rnd.warmup_frames == 16 * 4  # the warm-up's steps are frames


def test_the_policy_follows_the_mixed_advantages():
    venv = make_vec_env(FewStates, n_envs=2, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=0)
    seen = {}

    class Spy(RNDCallback):
        def _on_rollout_end(self):
            external = model.rollout_buffer.advantages.copy()
            super()._on_rollout_end()
            seen["external"], seen["mixed"] = external, model.rollout_buffer.advantages.copy()

    model.learn(32, callback=Spy(int_coef=0.0, ext_coef=2.0, warmup_steps=4))
    # with no intrinsic weight, the mix is exactly the extrinsic advantage scaled by ext_coef
    assert np.allclose(seen["mixed"], 2.0 * seen["external"])


def test_it_runs_on_stacked_frames_and_sees_the_last_one():
    venv = VecFrameStack(make_vec_env(Frames, n_envs=2, seed=0), 4)
    model = PPO("CnnPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0)
    rnd = RNDCallback(warmup_steps=8)
    model.learn(64, callback=rnd)
    assert rnd.features.shape == (1, 36, 36)
    stack = np.zeros((4, 36, 36), dtype=np.uint8)  # channel-first, as SB3's VecTransposeImage gives it
    stack[-1] = 7
    assert np.all(ObservationFeatures(model.observation_space)(stack[None])[0] == 7)
    assert rnd.intrinsic_reward(stack[None]).shape == (1,)


def test_a2c_works_and_off_policy_algorithms_are_refused():
    A2C("MlpPolicy", make_vec_env(FewStates, n_envs=2, seed=0), seed=0).learn(64, callback=RNDCallback(warmup_steps=2))
    dqn = DQN("MlpPolicy", make_vec_env(FewStates, n_envs=1, seed=0), learning_starts=10)
    with pytest.raises(TypeError, match="on-policy"):
        dqn.learn(20, callback=RNDCallback())


@pytest.mark.parametrize("name, value", [("int_coef", -1.0), ("update_proportion", 0.0), ("warmup_steps", -1)])
def test_bad_parameters_are_refused_by_name(name, value):
    with pytest.raises((ValueError, TypeError), match=name):
        RNDCallback(**{name: value})


def test_unsupported_observations_are_refused():
    with pytest.raises(ValueError, match="RND supports"):
        ObservationFeatures(spaces.Dict({"a": spaces.Discrete(3)}))


def test_its_state_is_saved_and_a_restored_callback_continues_without_a_second_warm_up(tmp_path):
    import torch

    venv = make_vec_env(FewStates, n_envs=4, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=4, seed=0)
    rnd = RNDCallback(warmup_steps=16, learning_rate=1e-3)
    model.learn(256, callback=rnd)
    torch.save(rnd.state_dict(), tmp_path / "rnd.pt")
    restored = RNDCallback(warmup_steps=16, learning_rate=1e-3)
    restored.load_state_dict(torch.load(tmp_path / "rnd.pt", weights_only=True))  # kept until the networks exist
    again = PPO("MlpPolicy", make_vec_env(FewStates, n_envs=4, seed=1), n_steps=32, batch_size=64, n_epochs=4, seed=0)
    restored.init_callback(again)
    observations = np.arange(40)
    assert np.allclose(restored.intrinsic_reward(observations), rnd.intrinsic_reward(observations))
    assert restored.warmup_frames == 64 and np.allclose(restored.obs_rms.mean, rnd.obs_rms.mean)
    steps_before = again.num_timesteps
    again.learn(128, callback=restored, reset_num_timesteps=False)
    assert restored.warmup_frames == 64 and again.num_timesteps - steps_before == 128  # no second warm-up
    other = PPO("MlpPolicy", make_vec_env(FewStates, n_envs=2, seed=1), n_steps=32, batch_size=64, seed=0)
    mismatched = RNDCallback()
    mismatched.load_state_dict(torch.load(tmp_path / "rnd.pt", weights_only=True))
    with pytest.raises(ValueError, match="saved for 4 envs, the model has 2"):
        mismatched.init_callback(other)
    with pytest.raises(RuntimeError, match="has not been used"):
        RNDCallback().state_dict()


@pytest.mark.parametrize("proportion", [0.25, 1.0])
def test_the_predictor_computes_only_its_update_proportion_of_each_minibatch(proportion):
    import torch

    model = PPO("MlpPolicy", make_vec_env(FewStates, n_envs=2, seed=0), n_steps=32, batch_size=64, n_epochs=4, seed=0)
    rnd = RNDCallback(warmup_steps=2, update_proportion=proportion)
    model.learn(64, callback=rnd)  # builds the networks
    seen = []
    novelty = rnd.networks.novelty
    rnd.networks.novelty = lambda features: seen.append(len(features)) or novelty(features)
    size = 4000
    inputs = torch.zeros(size, 40)
    rnd._train(inputs, inputs, torch.zeros(size))
    expected = proportion * size * 4  # 4 epochs
    assert all(n <= 64 for n in seen)
    assert abs(sum(seen) - expected) <= 0.1 * expected  # about 4000 of 16000 (binomial sd 55), or all


def test_discrete_features_are_one_hot_rows_for_any_batch_shape():
    features = ObservationFeatures(spaces.Discrete(5, start=2))
    obs = np.array([[2, 6], [4, 3]])
    one_hot = features(obs, batch_dims=2)
    assert one_hot.shape == (2, 2, 5) and one_hot.dtype == np.float32
    np.testing.assert_array_equal(one_hot, np.eye(5, dtype=np.float32)[obs - 2])
    np.testing.assert_array_equal(features(np.array([6]))[0], [0, 0, 0, 0, 1])
