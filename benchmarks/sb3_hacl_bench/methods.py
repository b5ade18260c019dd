"""
The benchmark's methods, each behind one small interface (:class:`MethodRun`) so that every one is
trained, checked and counted the same way: HACL and its ablations, the plain SB3 agents, and the
exploration baselines of :mod:`sb3_hacl.exploration`.

Baselines (their defaults, :data:`BASELINE_DEFAULTS`, come from the recorded sweep in
``docs/results/sweeps``):

- ``ppo-count``: PPO (``EXECUTOR_DEFAULTS["ppo"]``) with ``beta / sqrt(n(cell))`` over the cells
  of HACL's position function (:class:`~sb3_hacl.exploration.VecCountBonus`);
- ``ppo-rnd``: the same PPO with random network distillation (:class:`~sb3_hacl.exploration.RNDCallback`);
  its warm-up steps are frames;
- ``dqn-her``: DQN (``EXECUTOR_DEFAULTS["dqn"]``) with ``HerReplayBuffer``, the task's goal
  position as the desired goal (:class:`~sb3_hacl.exploration.GoalPositionEnv`); mazes only;
- ``rppo-count``: sb3-contrib's ``RecurrentPPO`` with the count bonus: on the chain, the flat
  agent that can represent the optimal policy at all (a reactive one never can). Its chain check
  samples episodes (:func:`~sb3_hacl.envs.optimality.sample_chain_policy`): an LSTM state cannot
  be enumerated, so the check errs in its favour.

On the continuous PointMaze tasks (all with ``EXECUTOR_DEFAULTS["sac"]``, HACL's SAC executor's
settings, and SB3's ``MultiInputPolicy`` on the task's goal-env observation):

- ``sac-her``: SAC with ``HerReplayBuffer`` on the task's own ``achieved_goal``/``desired_goal``;
- ``tqc-her``: the same with sb3-contrib's TQC in SAC's place (``EXECUTOR_DEFAULTS["tqc"]``, the
  same settings), the strongest off-the-shelf goal-conditioned agent for these mazes;
- ``sac-count``: SAC with the count bonus over cells of the ball's ``(x, y)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from stable_baselines3 import A2C, DQN, PPO, SAC, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env

from sb3_hacl.envs import StochasticChainEnv, adapter_for
from sb3_hacl.envs.optimality import OptimalityResult, sample_chain_policy
from sb3_hacl.exploration import GoalPositionEnv, RNDCallback, make_count_bonus_env
from sb3_hacl.hacl import executor_defaults
from sb3_hacl.type_aliases import PolicyStep

#: the baselines' settings; ``--param key=value`` overrides them (the sweeps do)
BASELINE_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo-count": {"beta": 0.1, "cell_size": 1.0},
    "ppo-rnd": {"int_coef": 1.0, "ext_coef": 2.0, "warmup_steps": 1024},
    "dqn-her": {"n_sampled_goal": 4},
    "rppo-count": {"beta": 0.1, "cell_size": 1.0, "lstm_hidden_size": 32},
    "sac-her": {"n_sampled_goal": 4},
    "tqc-her": {"n_sampled_goal": 4},
    "sac-count": {"beta": 0.1, "cell_size": 1.0},
}
BASELINE_METHODS = tuple(BASELINE_DEFAULTS)


def as_env_action(action: Any, space: gym.Space) -> Any:
    """A predicted action as one env takes it: an ``int`` for a discrete space, an array otherwise."""
    if isinstance(space, gym.spaces.Discrete):
        return int(np.asarray(action).reshape(-1)[0])
    return np.asarray(action).reshape(space.shape)


class MethodRun:
    """
    One training run of a method, as the benchmark drives it.

    :param model: the SB3 model that trains
    :param callbacks: callbacks that are part of the method (RND's), given to every ``learn``
    """

    def __init__(self, model: BaseAlgorithm, callbacks: Optional[list[BaseCallback]] = None) -> None:
        self.model = model
        self.callbacks = callbacks or []

    @property
    def frames(self) -> int:
        """Every environment step so far."""
        return int(self.model.num_timesteps)

    def learn(self, total_frames: int, callback: BaseCallback) -> None:
        """Train on until ``total_frames`` frames in all."""
        remaining = total_frames - self.frames
        if remaining > 0:
            callbacks = CallbackList([*self.callbacks, callback]) if self.callbacks else callback
            self.model.learn(remaining, callback=callbacks, reset_num_timesteps=False)

    def step_fn(self) -> PolicyStep:
        """The greedy policy as ``step(obs, state) -> (action, state)``."""

        space = self.model.action_space

        def step(obs: Any, state: Any) -> tuple[Any, Any]:
            return as_env_action(self.model.predict(obs, deterministic=True)[0], space), None

        return step

    def check_env(self, task_env: gym.Env) -> gym.Env:
        """The env the greedy policy is checked on (the task env, or a view of it)."""
        return task_env

    def check(self, task_env: gym.Env) -> Optional[dict[str, Any]]:
        """Is the greedy policy exactly optimal (``None``: nothing to check yet)?"""
        return check_point(exact_result(self.step_fn(), self.check_env(task_env)), task_env)

    def final(self) -> dict[str, Any]:
        """What the result file records of the run's end state."""
        return {}

    def close(self) -> None:
        self.model.get_env().close()  # type: ignore[union-attr]


def exact_result(step: PolicyStep, env: gym.Env) -> OptimalityResult:
    """
    A flat policy's exact check: its task family's (the chain's and the mazes' in the ``native``
    adapter, MiniGrid's), given the policy as it is, since it reads the raw observation.
    """
    adapter = adapter_for(env)
    result = None if adapter is None or adapter.optimality is None else adapter.optimality(lambda _: step, env)
    if result is None:
        raise ValueError(f"no optimality check for {type(env.unwrapped).__name__}")
    return result  # type: ignore[no-any-return]


def solves_by_goal(env: gym.Env) -> bool:
    """
    Whether a task's benchmark solve is reaching the goal rather than the exact optimum: MiniGrid's
    (its own notion of success), whose exact check still records whether the way was the shortest.
    """
    adapter = adapter_for(env)
    return adapter is not None and adapter.name == "minigrid"


def check_point(result: OptimalityResult, env: gym.Env) -> dict[str, Any]:
    """
    One check of the learning curve: ``optimal`` (exact), and on tasks solved by reaching the goal
    (:func:`solves_by_goal`) also ``solved`` (the goal reached, which the solve rule reads) and
    ``length`` (the greedy episode's steps to the goal, ``None`` if it never got there).
    """
    point: dict[str, Any] = {"optimal": bool(result.optimal)}
    if solves_by_goal(env):
        point["solved"] = result.length is not None
        point["length"] = result.length
    success_rate = getattr(result, "success_rate", None)
    if success_rate is not None:  # a continuous task's check (pointmaze_success)
        point["success_rate"] = success_rate
        point["path_length"] = result.path_length  # type: ignore[attr-defined]
        point["shortest_path"] = result.shortest_path  # type: ignore[attr-defined]
        point["closest_cells"] = result.closest_cells  # type: ignore[attr-defined]
    return point


class RNDRun(MethodRun):
    """PPO with RND: its warm-up's random steps count as frames."""

    def __init__(self, model: BaseAlgorithm, rnd: RNDCallback) -> None:
        super().__init__(model, [rnd])
        self.rnd = rnd

    @property
    def frames(self) -> int:
        return int(self.model.num_timesteps) + self.rnd.warmup_frames


class HERRun(MethodRun):
    """DQN with HER: checked on the goal-env view of the task, the task's goal desired."""

    def check_env(self, task_env: gym.Env) -> gym.Env:
        return GoalPositionEnv(task_env)


class RecurrentRun(MethodRun):
    """RecurrentPPO: the LSTM state travels with the policy state; the chain check samples episodes."""

    def step_fn(self) -> PolicyStep:
        def step(obs: Any, state: Any) -> tuple[int, Any]:
            lstm, start = (None, True) if state is None else (state, False)
            action, lstm = self.model.predict(obs, state=lstm, episode_start=np.array([start]), deterministic=True)
            return int(np.asarray(action).reshape(-1)[0]), lstm

        return step

    def check(self, task_env: gym.Env) -> Optional[dict[str, Any]]:
        unwrapped = task_env.unwrapped
        if isinstance(unwrapped, StochasticChainEnv):
            result = sample_chain_policy(self.step_fn(), n_states=unwrapped.n_states, episodes=1000)
            return {"optimal": result.optimal, "check": "sampled, 1000 episodes"}
        return super().check(task_env)


def her_replay_kwargs(n_sampled_goal: int) -> dict[str, Any]:
    """Keyword arguments of an off-policy algorithm for ``HerReplayBuffer`` ("future" goals), for every HER method here."""
    her = {"n_sampled_goal": n_sampled_goal, "goal_selection_strategy": "future"}
    return {"replay_buffer_class": HerReplayBuffer, "replay_buffer_kwargs": her}


def baseline_params(
    method: str, params: dict[str, Any], defaults: Optional[dict[str, dict[str, Any]]] = None
) -> dict[str, Any]:
    """
    The method's settings: its defaults with ``params`` over them (unknown names refused).

    :param defaults: method -> its defaults (default: :data:`BASELINE_DEFAULTS`; a method not in it has none)
    """
    own = (BASELINE_DEFAULTS if defaults is None else defaults).get(method, {})
    unknown = set(params) - set(own)
    if unknown:
        raise ValueError(f"{method} has no parameter(s) {sorted(unknown)}; it has {sorted(own) or 'none'}")
    return {**own, **params}


def _policy_name(venv: Any) -> str:
    return "MultiInputPolicy" if isinstance(venv.observation_space, gym.spaces.Dict) else "MlpPolicy"


def make_flat_run(method: str, env_id: str, n_envs: int, seed: int, env_kwargs: Optional[dict[str, Any]] = None) -> MethodRun:
    """A plain SB3 agent (``ppo``, ``a2c``, ``dqn``, ``sac``) with the executor's settings."""
    algo: Any = {"ppo": PPO, "a2c": A2C, "dqn": DQN, "sac": SAC}[method]
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    return MethodRun(algo(_policy_name(venv), venv, seed=seed, verbose=0, **executor_defaults(method)))


def _ppo_count(env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]) -> MethodRun:
    venv = make_count_bonus_env(
        env_id, n_envs, settings["beta"], settings["cell_size"], seed=seed, env_kwargs=env_kwargs or None
    )
    return MethodRun(PPO("MlpPolicy", venv, seed=seed, verbose=0, **executor_defaults("ppo")))


def _ppo_rnd(env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]) -> MethodRun:
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs or None)
    model = PPO("MlpPolicy", venv, seed=seed, verbose=0, **executor_defaults("ppo"))
    return RNDRun(model, RNDCallback(settings["int_coef"], settings["ext_coef"], warmup_steps=settings["warmup_steps"]))


def _dqn_her(env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]) -> MethodRun:
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, wrapper_class=GoalPositionEnv, env_kwargs=env_kwargs or None)
    her = her_replay_kwargs(settings["n_sampled_goal"])
    return HERRun(DQN("MultiInputPolicy", venv, seed=seed, verbose=0, **her, **executor_defaults("dqn")))


def _rppo_count(env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]) -> MethodRun:
    from sb3_contrib import RecurrentPPO

    venv = make_count_bonus_env(
        env_id, n_envs, settings["beta"], settings["cell_size"], seed=seed, env_kwargs=env_kwargs or None
    )
    kwargs = executor_defaults("ppo")
    # one small LSTM shared by actor and critic: one bit of memory is what the chain needs, and
    # the default pair of 256-unit LSTMs runs at a seventh of the speed here
    kwargs["policy_kwargs"] = {
        **kwargs["policy_kwargs"],
        "lstm_hidden_size": int(settings["lstm_hidden_size"]),
        "shared_lstm": True,
        "enable_critic_lstm": False,
    }
    return RecurrentRun(RecurrentPPO("MlpLstmPolicy", venv, seed=seed, verbose=0, **kwargs))


def _off_policy_her(
    algo_class: Any, env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]
) -> MethodRun:
    """SAC or TQC (``algo_class``) with ``HerReplayBuffer`` on the task's own goals."""
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs or None)
    kwargs = executor_defaults(algo_class.__name__.lower())
    # HER samples only from finished episodes: the random start lasts until every env has ended one
    limit = venv.get_attr("spec")[0].max_episode_steps
    kwargs["learning_starts"] = max(kwargs["learning_starts"], n_envs * (limit or 0) + n_envs)
    her = her_replay_kwargs(settings["n_sampled_goal"])
    return MethodRun(algo_class("MultiInputPolicy", venv, seed=seed, verbose=0, **her, **kwargs))


def _sac_her(env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]) -> MethodRun:
    return _off_policy_her(SAC, env_id, n_envs, seed, settings, env_kwargs)


def _tqc_her(env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]) -> MethodRun:
    from sb3_contrib import TQC

    return _off_policy_her(TQC, env_id, n_envs, seed, settings, env_kwargs)


def _sac_count(env_id: str, n_envs: int, seed: int, settings: dict[str, Any], env_kwargs: dict[str, Any]) -> MethodRun:
    venv = make_count_bonus_env(
        env_id, n_envs, settings["beta"], settings["cell_size"], seed=seed, env_kwargs=env_kwargs or None
    )
    return MethodRun(SAC(_policy_name(venv), venv, seed=seed, verbose=0, **executor_defaults("sac")))


_BUILDERS: dict[str, Callable[[str, int, int, dict[str, Any], dict[str, Any]], MethodRun]] = {
    "ppo-count": _ppo_count,
    "ppo-rnd": _ppo_rnd,
    "dqn-her": _dqn_her,
    "rppo-count": _rppo_count,
    "sac-her": _sac_her,
    "tqc-her": _tqc_her,
    "sac-count": _sac_count,
}


def make_baseline_run(
    method: str, env_id: str, n_envs: int, seed: int, params: dict[str, Any], env_kwargs: Optional[dict[str, Any]] = None
) -> MethodRun:
    """One of :data:`BASELINE_METHODS` on ``env_id``, with its settings (:func:`baseline_params`)."""
    if method not in _BUILDERS:
        raise ValueError(f"unknown baseline {method!r}; baselines: {list(BASELINE_METHODS)}")
    return _BUILDERS[method](env_id, n_envs, seed, baseline_params(method, params), env_kwargs or {})
