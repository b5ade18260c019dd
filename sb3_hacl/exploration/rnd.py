"""
Random network distillation (Burda, Edwards, Storkey, Klimov 2018) for SB3's on-policy algorithms.

The recipe, as published:

- a fixed, randomly initialised *target* network and a *predictor* trained to match it on the
  observations the agent visits; the intrinsic reward of a transition is the predictor's error on
  its next observation, high where the agent has rarely been;
- the networks see the observation normalised by a running mean and standard deviation, clipped
  to ``[-5, 5]``, after a *warm-up* of random steps that initialises those statistics (the
  warm-up's steps are frames too: :attr:`RNDCallback.warmup_frames`);
- intrinsic rewards are divided by a running standard deviation of their discounted
  (non-episodic) return;
- intrinsic and extrinsic returns are kept apart: the algorithm's own critic learns the
  extrinsic, episodic return; a second critic here learns the intrinsic, non-episodic return
  with its own discount; the policy follows ``ext_coef * A_ext + int_coef * A_int``;
- the predictor trains on a random ``update_proportion`` of each batch (only those samples are
  computed).

For images (Atari) the networks see the last frame of the stack only, as in the paper.

:class:`RNDCallback` plugs this into ``PPO``, ``A2C`` or sb3-contrib's ``RecurrentPPO``: at each
rollout end it computes the intrinsic rewards and advantages, mixes them into the rollout
buffer's advantages, and trains its networks, before the algorithm trains on the buffer.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.running_mean_std import RunningMeanStd
from torch import nn

from sb3_hacl.rollout import continue_rollout_from
from sb3_hacl.validation import check_float, check_int


def _image_trunk(channels: int, height: int, width: int) -> tuple[nn.Module, int]:
    trunk = nn.Sequential(
        nn.Conv2d(channels, 32, 8, stride=4),
        nn.LeakyReLU(),
        nn.Conv2d(32, 64, 4, stride=2),
        nn.LeakyReLU(),
        nn.Conv2d(64, 64, 3, stride=1),
        nn.LeakyReLU(),
        nn.Flatten(),
    )
    with th.no_grad():
        size = int(trunk(th.zeros(1, channels, height, width)).shape[1])
    return trunk, size


def _vector_trunk(size: int, hidden: int) -> tuple[nn.Module, int]:
    return nn.Sequential(nn.Linear(size, hidden), nn.LeakyReLU(), nn.Linear(hidden, hidden), nn.LeakyReLU()), hidden


class RNDNetworks(nn.Module):
    """
    Target, predictor and intrinsic critic over normalised observation features.

    :param feature_shape: ``(d,)`` for vectors, ``(1, H, W)`` for a frame
    :param embedding_dim: output size of target and predictor
    :param hidden: width of the vector networks
    """

    def __init__(self, feature_shape: tuple[int, ...], embedding_dim: int = 64, hidden: int = 128) -> None:
        super().__init__()

        def trunk() -> tuple[nn.Module, int]:
            if len(feature_shape) == 3:
                return _image_trunk(*feature_shape)
            return _vector_trunk(feature_shape[0], hidden)

        target_trunk, size = trunk()
        self.target = nn.Sequential(target_trunk, nn.Linear(size, embedding_dim))
        predictor_trunk, size = trunk()
        width = 4 * embedding_dim
        self.predictor = nn.Sequential(
            predictor_trunk,
            nn.Linear(size, width),
            nn.ReLU(),
            nn.Linear(width, width),
            nn.ReLU(),
            nn.Linear(width, embedding_dim),
        )
        critic_trunk, size = trunk()
        self.critic = nn.Sequential(critic_trunk, nn.Linear(size, 1))
        for parameter in self.target.parameters():
            parameter.requires_grad_(False)

    def novelty(self, features: th.Tensor) -> th.Tensor:
        """The predictor's squared error per sample (the raw intrinsic reward)."""
        return (self.predictor(features) - self.target(features)).pow(2).mean(dim=1)

    def value(self, features: th.Tensor) -> th.Tensor:
        return self.critic(features).squeeze(-1)


class ObservationFeatures:
    """
    What the RND networks see of an observation: a one-hot for ``Discrete``, the vector for a 1-d
    ``Box``, the last frame (channel-first) for an image.

    :param space: the algorithm's observation space
    """

    def __init__(self, space: spaces.Space) -> None:
        self.space = space
        if isinstance(space, spaces.Discrete):
            self.shape: tuple[int, ...] = (int(space.n),)
        elif isinstance(space, spaces.Box) and is_image_space(space, check_channels=False):
            self.channels_first = is_image_space_channels_first(space)
            height, width = space.shape[1:] if self.channels_first else space.shape[:2]
            self.shape = (1, int(height), int(width))
        elif isinstance(space, spaces.Box) and len(space.shape) == 1:
            self.shape = (int(space.shape[0]),)
        else:
            raise ValueError(
                f"RND supports Discrete, 1-d Box and image observations, got {space}; "
                "give the algorithm one of those (e.g. flatten a Dict observation)"
            )

    def __call__(self, observations: Any, batch_dims: int = 1) -> np.ndarray:
        """Features of a batch (``batch_dims`` leading dimensions) of observations, as float32."""
        obs = np.asarray(observations)
        lead = obs.shape[:batch_dims]
        if isinstance(self.space, spaces.Discrete):
            index = obs.reshape(*lead).astype(np.int64) - int(self.space.start)
            one_hot = np.zeros((*lead, self.shape[0]), dtype=np.float32)  # not np.eye(n)[index]: n x n per call
            np.put_along_axis(one_hot, index[..., None], 1.0, axis=-1)
            return one_hot
        if len(self.shape) == 3:
            frame = obs[(..., slice(-1, None), slice(None), slice(None))] if self.channels_first else obs[..., -1:]
            if not self.channels_first:
                frame = np.moveaxis(frame, -1, -3)
            return frame.astype(np.float32).reshape(*lead, *self.shape)
        return obs.astype(np.float32).reshape(*lead, *self.shape)


class RNDCallback(BaseCallback):
    """
    RND for an on-policy SB3 algorithm: ``model.learn(n, callback=RNDCallback())``.

    >>> model = PPO("MlpPolicy", env, gamma=0.999)
    >>> rnd = RNDCallback(int_coef=1.0, ext_coef=2.0)
    >>> model.learn(1_000_000, callback=rnd)
    >>> frames = model.num_timesteps + rnd.warmup_frames

    :param int_coef: weight of the intrinsic advantage
    :param ext_coef: weight of the extrinsic advantage (the algorithm's own)
    :param gamma_int: discount of the intrinsic return
    :param gae_lambda_int: GAE lambda of the intrinsic return (``None``: the algorithm's)
    :param update_proportion: fraction of each batch the predictor trains on
    :param warmup_steps: vector steps of random actions that initialise the observation statistics
        (their frames count: ``warmup_steps * n_envs``)
    :param learning_rate: Adam step of the predictor and the intrinsic critic
    :param n_epochs: passes over each batch (``None``: the algorithm's, or 1 without one)
    :param batch_size: minibatch size (``None``: the algorithm's, or the whole batch)
    :param embedding_dim: output size of the target and the predictor
    :param clip: clip of the normalised observations
    :param verbose: SB3's verbosity
    """

    def __init__(
        self,
        int_coef: float = 1.0,
        ext_coef: float = 2.0,
        gamma_int: float = 0.99,
        gae_lambda_int: Optional[float] = None,
        update_proportion: float = 0.25,
        warmup_steps: int = 1024,
        learning_rate: float = 1e-4,
        n_epochs: Optional[int] = None,
        batch_size: Optional[int] = None,
        embedding_dim: int = 64,
        clip: float = 5.0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.int_coef = check_float("int_coef", int_coef, minimum=0.0)
        self.ext_coef = check_float("ext_coef", ext_coef, minimum=0.0)
        self.gamma_int = check_float("gamma_int", gamma_int, minimum=0.0, maximum=1.0)
        self.gae_lambda_int = None if gae_lambda_int is None else check_float("gae_lambda_int", gae_lambda_int, 0.0, 1.0)
        self.update_proportion = check_float(
            "update_proportion", update_proportion, minimum=0.0, maximum=1.0, min_inclusive=False
        )
        self.warmup_steps = check_int("warmup_steps", warmup_steps, minimum=0)
        self.learning_rate = check_float("learning_rate", learning_rate, minimum=0.0, min_inclusive=False)
        self.n_epochs = None if n_epochs is None else check_int("n_epochs", n_epochs, minimum=1)
        self.batch_size = None if batch_size is None else check_int("batch_size", batch_size, minimum=1)
        self.embedding_dim = check_int("embedding_dim", embedding_dim, minimum=1)
        self.clip = check_float("clip", clip, minimum=0.0, min_inclusive=False)
        #: environment steps of the warm-up (not in ``model.num_timesteps``)
        self.warmup_frames = 0
        self._next: list[np.ndarray] = []
        self._return_filter: Optional[np.ndarray] = None
        self._pending_state: Optional[dict[str, Any]] = None

    # --- setup -------------------------------------------------------------------------------------------
    def _init_callback(self) -> None:
        if not isinstance(self.model, OnPolicyAlgorithm):
            raise TypeError(
                f"RNDCallback needs an on-policy algorithm (PPO, A2C, RecurrentPPO), got {type(self.model).__name__}"
            )
        if hasattr(self, "networks"):
            return  # a later learn() call of the same run
        self.features = ObservationFeatures(self.model.observation_space)
        self.networks = RNDNetworks(self.features.shape, self.embedding_dim).to(self.model.device)
        trainable = [*self.networks.predictor.parameters(), *self.networks.critic.parameters()]
        self.optimizer = th.optim.Adam(trainable, lr=self.learning_rate)
        self.obs_rms = RunningMeanStd(shape=self.features.shape)
        self.return_rms = RunningMeanStd(shape=())
        self._return_filter = np.zeros(self.model.n_envs)
        if self._pending_state is not None:
            state, self._pending_state = self._pending_state, None
            self.load_state_dict(state)

    # --- persistence -------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """
        Everything a continued run needs (tensors and numbers only, for ``torch.save`` and
        ``torch.load(weights_only=True)``): the networks and their optimiser, the observation and
        return statistics, the return filter and the warm-up's frames.
        """
        if not hasattr(self, "networks"):
            raise RuntimeError("RNDCallback.state_dict: the callback has not been used by a model yet")
        assert self._return_filter is not None

        def rms(stats: RunningMeanStd) -> dict[str, Any]:
            return {"mean": th.as_tensor(stats.mean), "var": th.as_tensor(stats.var), "count": float(stats.count)}

        return {
            "networks": self.networks.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "obs_rms": rms(self.obs_rms),
            "return_rms": rms(self.return_rms),
            "return_filter": th.as_tensor(self._return_filter),
            "warmup_frames": int(self.warmup_frames),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """
        Restore :meth:`state_dict`'s output; before the callback's first ``learn`` it is kept and
        applied when the networks are built (then the warm-up is not repeated).

        :raises ValueError: if the saved networks do not fit this model's observations or envs
        """
        self.warmup_frames = int(state["warmup_frames"])
        if not hasattr(self, "networks"):
            self._pending_state = state
            return
        try:
            self.networks.load_state_dict(state["networks"])
        except RuntimeError as error:
            raise ValueError(f"RNDCallback.load_state_dict: the saved networks do not fit this model: {error}") from None
        self.optimizer.load_state_dict(state["optimizer"])
        for name in ("obs_rms", "return_rms"):
            stats: RunningMeanStd = getattr(self, name)
            stats.mean = np.asarray(state[name]["mean"].numpy(), dtype=np.float64).reshape(stats.mean.shape)
            stats.var = np.asarray(state[name]["var"].numpy(), dtype=np.float64).reshape(stats.var.shape)
            stats.count = float(state[name]["count"])
        return_filter = state["return_filter"].numpy()
        if return_filter.shape != (self.model.n_envs,):
            raise ValueError(
                f"RNDCallback.load_state_dict: saved for {return_filter.shape[0]} envs, the model has {self.model.n_envs}"
            )
        self._return_filter = return_filter.astype(np.float64)

    def _on_training_start(self) -> None:
        if self.warmup_frames == 0 and self.warmup_steps > 0:
            self._warm_up()

    def _warm_up(self) -> None:
        """Random actions that initialise the observation statistics; the run continues from where they end."""
        env = self.training_env
        batch: list[np.ndarray] = []
        new_obs, dones = None, None
        for _ in range(self.warmup_steps):
            actions = np.array([self.model.action_space.sample() for _ in range(env.num_envs)])
            new_obs, _, dones, infos = env.step(actions)
            batch.append(self._next_features(new_obs, dones, infos))
        self.obs_rms.update(np.concatenate(batch))
        self.warmup_frames = self.warmup_steps * env.num_envs
        continue_rollout_from(self.model, new_obs, dones)

    # --- per step: remember each transition's next observation ----------------------------------------------
    def _next_features(self, new_obs: Any, dones: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        features = self.features(new_obs)
        for index in np.flatnonzero(dones):
            terminal = infos[index].get("terminal_observation")
            if terminal is not None:  # SB3 has already reset this env: its next observation is the terminal one
                features[index] = self.features(np.asarray(terminal)[None])[0]
        return features

    def _on_rollout_start(self) -> None:
        self._next = []

    def _on_step(self) -> bool:
        self._next.append(self._next_features(self.locals["new_obs"], self.locals["dones"], self.locals["infos"]))
        return True

    # --- per rollout: intrinsic rewards, advantages, training ------------------------------------------------
    def _normalise(self, features: np.ndarray) -> th.Tensor:
        normalised = (features - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + 1e-8)
        return th.as_tensor(np.clip(normalised, -self.clip, self.clip), dtype=th.float32, device=self.model.device)

    def intrinsic_reward(self, observations: Any) -> np.ndarray:
        """The raw intrinsic reward (predictor error) of a batch of observations, in the current statistics."""
        with th.no_grad():
            return self.networks.novelty(self._normalise(self.features(observations))).cpu().numpy()

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer  # type: ignore[attr-defined]
        n_steps, n_envs = buffer.advantages.shape
        if len(self._next) != n_steps:
            return  # an interrupted rollout: SB3 does not train on it
        next_features = np.stack(self._next).reshape(n_steps * n_envs, *self.features.shape)
        self.obs_rms.update(next_features)
        next_input = self._normalise(next_features)
        obs_input = self._normalise(self.features(buffer.observations, batch_dims=2).reshape(-1, *self.features.shape))
        with th.no_grad():
            raw = self.networks.novelty(next_input).cpu().numpy().reshape(n_steps, n_envs)
            values = self.networks.value(obs_input).cpu().numpy().reshape(n_steps, n_envs)
            last_input = self._normalise(self.features(self.model._last_obs))
            last_values = self.networks.value(last_input).cpu().numpy()
        rewards = raw / np.sqrt(self._update_return_rms(raw) + 1e-8)
        advantages = self._intrinsic_advantages(rewards, values, last_values, buffer)
        returns = advantages + values
        buffer.advantages = (self.ext_coef * buffer.advantages + self.int_coef * advantages).astype(np.float32)
        losses = self._train(obs_input, next_input, th.as_tensor(returns.reshape(-1), dtype=th.float32))
        self.logger.record("rnd/intrinsic_reward", float(raw.mean()))
        self.logger.record("rnd/intrinsic_reward_normalised", float(rewards.mean()))
        self.logger.record("rnd/predictor_loss", losses[0])
        self.logger.record("rnd/intrinsic_value_loss", losses[1])
        if self.warmup_frames:
            self.logger.record("rnd/warmup_frames", self.warmup_frames)

    def _update_return_rms(self, raw: np.ndarray) -> float:
        """Update the running variance of the discounted intrinsic return (per env, never reset); return it."""
        assert self._return_filter is not None
        filtered = np.empty_like(raw)
        for step in range(len(raw)):
            self._return_filter = self._return_filter * self.gamma_int + raw[step]
            filtered[step] = self._return_filter
        self.return_rms.update(filtered.reshape(-1))
        return float(self.return_rms.var)

    def _intrinsic_advantages(
        self, rewards: np.ndarray, values: np.ndarray, last_values: np.ndarray, buffer: Any
    ) -> np.ndarray:
        """GAE of the non-episodic intrinsic return: an episode end does not cut it."""
        lam = self.gae_lambda_int if self.gae_lambda_int is not None else float(getattr(buffer, "gae_lambda", 0.95))
        advantages = np.zeros_like(rewards)
        running = np.zeros(rewards.shape[1])
        for step in reversed(range(len(rewards))):
            next_values = last_values if step == len(rewards) - 1 else values[step + 1]
            delta = rewards[step] + self.gamma_int * next_values - values[step]
            running = delta + self.gamma_int * lam * running
            advantages[step] = running
        return advantages

    def _train(self, obs_input: th.Tensor, next_input: th.Tensor, returns: th.Tensor) -> tuple[float, float]:
        size = len(obs_input)
        n_epochs = self.n_epochs or int(getattr(self.model, "n_epochs", 1))
        batch_size = min(size, self.batch_size or int(getattr(self.model, "batch_size", size) or size))
        predictor_losses, value_losses = [], []
        for _ in range(n_epochs):
            order = th.randperm(size, device=obs_input.device)
            for start in range(0, size, batch_size):
                index = order[start : start + batch_size]
                # the predictor trains on a random update_proportion of the minibatch: only those
                # samples go through target and predictor (the paper's mask, without the work
                # on the samples it drops)
                chosen = index[th.rand(len(index), device=index.device) < self.update_proportion]
                if len(chosen):
                    predictor_loss = self.networks.novelty(next_input[chosen]).mean()
                else:
                    predictor_loss = th.zeros((), device=obs_input.device)
                value_loss = 0.5 * (self.networks.value(obs_input[index]) - returns[index]).pow(2).mean()
                self.optimizer.zero_grad()
                (predictor_loss + value_loss).backward()
                self.optimizer.step()
                predictor_losses.append(predictor_loss.item())
                value_losses.append(value_loss.item())
        return float(np.mean(predictor_losses)), float(np.mean(value_losses))
