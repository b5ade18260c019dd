"""The ``HACL`` facade: task env, wrapper stack, executor, callback and training in one object."""

from __future__ import annotations

import contextlib
import copy
import inspect
import io
import os
import pkgutil
import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Optional, Union

import gymnasium as gym
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.auto import AutoChoice, auto_configure
from sb3_hacl.callbacks import HACLCallback
from sb3_hacl.checkpoint import (
    HACLCheckpointCallback,
    checkpoint_policy,
    global_rng_state,
    jsonable_init_args,
    load_global_rng_state,
    load_replay_buffer,
    load_rng_state,
    open_checkpoint,
    rng_state,
    write_checkpoint,
)
from sb3_hacl.config import HACLConfig
from sb3_hacl.envs.adapter import adapter_for_id
from sb3_hacl.envs.user_wrappers import (
    ResolvedWrapper,
    WrappedTask,
    WrapperLike,
    given_wrappers,
    resolve_wrappers,
    wrapper_specs,
)
from sb3_hacl.exploration.count import VecCountBonus
from sb3_hacl.graph import StateGraph
from sb3_hacl.high_level import EXPLOIT, EXPLORE, HighLevel
from sb3_hacl.io_utils import DEFAULT_LIMITS, PathLike, ReadLimits
from sb3_hacl.positions import PositionFn
from sb3_hacl.presets import auto_overrides, load_executor_defaults, resolve_config
from sb3_hacl.save_util import replay_buffer_to_parts, resolve_class, space_mismatch
from sb3_hacl.validation import check_int
from sb3_hacl.wrappers import make_hacl_env
from sb3_hacl.wrappers.option import EXPLORE_STEP_KEY

#: the executors ``algo`` may name, as ``module:Class`` (imported when named, so that ``import
#: sb3_hacl`` loads no sb3-contrib): SB3's, and sb3-contrib's with rl-zoo3's names too. Any other
#: SB3 algorithm: its class, or ``"module:Class"``.
ALGORITHMS: dict[str, str] = {
    "ppo": "stable_baselines3:PPO",
    "a2c": "stable_baselines3:A2C",
    "dqn": "stable_baselines3:DQN",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "qrdqn": "sb3_contrib:QRDQN",
    "trpo": "sb3_contrib:TRPO",
    "ars": "sb3_contrib:ARS",
    "tqc": "sb3_contrib:TQC",
    "crossq": "sb3_contrib:CrossQ",
    "recurrentppo": "sb3_contrib:RecurrentPPO",
    "ppo_lstm": "sb3_contrib:RecurrentPPO",
    "maskableppo": "sb3_contrib:MaskablePPO",
    "ppo_mask": "sb3_contrib:MaskablePPO",
}


def algorithm_class(name: str) -> type[BaseAlgorithm]:
    """
    The algorithm class of one of :data:`ALGORITHMS`' names.

    :raises ValueError: the name is unknown, or its package (sb3-contrib) is missing or too old to have it
    """
    path = ALGORITHMS.get(name.lower())
    if path is None:
        raise ValueError(f"algo must be one of {sorted(ALGORITHMS)}, 'module:Class' or an SB3 algorithm class, got {name!r}")
    module, _, class_name = path.partition(":")
    try:
        return pkgutil.resolve_name(path)
    except ImportError:
        raise ValueError(f"algo {name!r} needs {module.replace('_', '-')}: pip install {module.replace('_', '-')}") from None
    except AttributeError:
        raise ValueError(f"algo {name!r}: the installed {module.replace('_', '-')} has no {class_name}; upgrade it") from None


#: Executor hyperparameters by algorithm, from ``sb3_hacl/presets/executors/<algo>.json`` (why each
#: is what it is: docs/presets.md): for the small tasks' flat inputs (``EXECUTOR_DEFAULTS``) and for
#: image tasks with SB3's NatureCNN (``IMAGE_EXECUTOR_DEFAULTS``, Montezuma's Revenge). Anything
#: passed as ``algo_kwargs`` overrides them; ``zoo_configs/`` holds the same values (tested).
EXECUTOR_DEFAULTS, IMAGE_EXECUTOR_DEFAULTS = load_executor_defaults()


def executor_defaults(algo: str, image: bool = False) -> dict[str, Any]:
    """
    A fresh deep copy of one algorithm's defaults (empty for one without), to pass to its
    constructor: SB3 writes into ``policy_kwargs`` (SAC adds ``use_sde``), which must not reach the table.
    """
    return copy.deepcopy((IMAGE_EXECUTOR_DEFAULTS if image else EXECUTOR_DEFAULTS).get(algo, {}))


class HACL:
    """
    Train HACL with any SB3 algorithm as the executor.

    >>> agent = HACL("HACL/Maze15-v0", algo="ppo", seed=0)
    >>> agent.learn(1_000_000)          # frames, graph seeding included
    >>> agent.save("maze15.zip")        # a HierarchicalAgent file

    :param env: a gymnasium id, or a function returning a new task env
    :param algo: a name of :data:`ALGORITHMS` (SB3's, and sb3-contrib's such as ``"qrdqn"`` or
        ``"ppo_lstm"``), ``"module:Class"``, or any SB3 algorithm class; it gets ``MlpPolicy``
        with the flat observation layout and ``MultiInputPolicy`` with the Dict one (or its own
        variant of them, e.g. ``MlpLstmPolicy``)
    :param config: HACL hyperparameters: ``None`` or ``"auto"`` (the default: chosen from the env
        by a few random walks, which then seed the graph; :mod:`sb3_hacl.auto`, recorded in
        :attr:`auto`), ``{"preset": "auto", field: value, ...}`` (``auto`` with your fields), a
        preset name (:data:`~sb3_hacl.presets.PRESETS`, e.g. the tuned ``"maze15-plan"``), a
        config, or a dict of fields (over the defaults, or over its ``"preset"``)
    :param n_envs: parallel envs (the paper's workers); ``config.n_explore`` of them run HC-explore
    :param vec_env: ``"dummy"`` (one process), ``"subproc"`` (one process per env), or ``"auto"``:
        what the id's task family asks for (:attr:`~sb3_hacl.envs.TaskAdapter.vec_env`: ``"subproc"``
        for Montezuma's ``ALE/...`` ids, whose emulator dominates a step), else ``"dummy"``.
        Runs are bitwise repeatable with ``"dummy"`` only (docs/reliability.md)
    :param seed: seed of everything (envs, executor, seeding walks, subgoal sampling)
    :param algo_kwargs: executor keyword arguments (override :data:`EXECUTOR_DEFAULTS`, or
        :data:`IMAGE_EXECUTOR_DEFAULTS` when the observation holds an image)
    :param env_kwargs: keyword arguments of ``gym.make``
    :param position_fn: how to locate the agent (detected for known envs)
    :param verbose: 0 quiet, 1 curriculum events and SB3's logs
    :param tensorboard_log: SB3's TensorBoard folder
    :param env_wrappers: your own wrappers of the task env, applied in order before HACL's: each a
        ``gymnasium.Wrapper`` class or ``"module:Class"``, alone or as ``(class, kwargs)``. They are
        saved by name with the run, so a checkpoint of a wrapped env resumes
        (:mod:`sb3_hacl.envs.user_wrappers`)
    :param device: the executor's torch device (``algo_kwargs["device"]`` wins)
    """

    def __init__(
        self,
        env: Union[str, Callable[[], gym.Env]],
        algo: Union[str, type[BaseAlgorithm]] = "ppo",
        config: Union[HACLConfig, dict[str, Any], str, None] = None,
        n_envs: int = 6,
        vec_env: str = "auto",
        seed: int = 0,
        algo_kwargs: Optional[dict[str, Any]] = None,
        env_kwargs: Optional[dict[str, Any]] = None,
        position_fn: Union[str, PositionFn, None] = None,
        verbose: int = 0,
        tensorboard_log: Optional[str] = None,
        env_wrappers: Optional[Sequence[WrapperLike]] = None,
        device: str = "auto",
    ) -> None:
        check_int("seed", seed, minimum=0, maximum=2**32 - 1)
        specs = wrapper_specs(env_wrappers)  # numpy's and SB3's seeding range
        #: what a checkpoint needs to rebuild this run (see :mod:`sb3_hacl.checkpoint`)
        self.init_args: dict[str, Any] = {
            # an env factory is not saved: load_checkpoint(path, env=factory) asks for it again
            "env": env,
            "algo": algo if isinstance(algo, str) else f"{algo.__module__}:{algo.__qualname__}",
            "n_envs": n_envs,
            "vec_env": vec_env,
            "seed": seed,
            "algo_kwargs": algo_kwargs,
            "env_kwargs": env_kwargs,
            "position_fn": position_fn if position_fn is None or isinstance(position_fn, str) else None,
            "verbose": verbose,
            "tensorboard_log": tensorboard_log,
            "env_wrappers": specs,
            "device": device,
        }
        check_int("n_envs", n_envs, minimum=1)
        self.vec_env = self._resolve_vec_env(env, vec_env)
        self.algo_class = _resolve_algo(algo)
        self.env_id = env if isinstance(env, str) else getattr(env, "__name__", "custom")
        self.seed = seed
        self.env_kwargs = dict(env_kwargs or {})
        self.env_wrappers = specs
        self.make_task: Callable[[], gym.Env] = (
            WrappedTask(env, self.env_kwargs, given_wrappers(env_wrappers)) if isinstance(env, str) else env
        )
        #: how ``auto`` chose the config (``None`` for a given config or preset), see :mod:`sb3_hacl.auto`
        self.auto: Optional[AutoChoice] = None
        self.config = self._resolve_config(config, n_envs, algo_kwargs, position_fn)
        self.device = device
        self.env: VecEnv = self._make_envs(n_envs, position_fn)
        _check_masks(self.algo_class, self.env)
        self.model = self._make_executor(algo_kwargs, verbose, tensorboard_log, device)
        self.learner = HighLevel(self.config)
        if self.auto is not None and self.auto.walks is not None:  # the measuring walks are the graph seeding
            self.learner.seed(self.auto.walks.trajectories, self.auto.walks.frames)
            if verbose:
                print(self.auto.describe())
        self.callback = HACLCallback(learner=self.learner, seed=seed, verbose=verbose)
        self.verbose = verbose

    # --- construction, step by step -------------------------------------------------------------------
    def _resolve_config(
        self,
        config: Union[HACLConfig, dict[str, Any], str, None],
        n_envs: int,
        algo_kwargs: Optional[dict[str, Any]],
        position_fn: Union[str, PositionFn, None],
    ) -> HACLConfig:
        """
        The config: the given one, else ``auto`` (chosen from the env, :mod:`sb3_hacl.auto`);
        checked against ``n_envs``.
        """
        overrides = auto_overrides(config)
        if overrides is not None:
            self.auto = auto_configure(self.make_task, overrides, position_fn, self.seed, n_envs)
            config = self.auto.config
        resolved = _layout_for_replay_buffer(resolve_config(config), algo_kwargs or {})
        if resolved.n_explore > n_envs:
            raise ValueError(f"config.n_explore={resolved.n_explore} exceeds n_envs={n_envs}")
        return resolved

    @staticmethod
    def _resolve_vec_env(env: Union[str, Callable[[], gym.Env]], vec_env: str) -> str:
        if vec_env not in ("auto", "dummy", "subproc"):
            raise ValueError(f"vec_env must be 'auto', 'dummy' or 'subproc', got {vec_env!r}")
        if vec_env == "auto":
            adapter = adapter_for_id(env) if isinstance(env, str) else None
            return "dummy" if adapter is None else adapter.vec_env
        return vec_env

    def _make_envs(self, n_envs: int, position_fn: Union[str, PositionFn, None]) -> VecEnv:
        """The training envs: the first ``config.n_explore`` run HC-explore, the rest HC-exploit; seeded."""
        config, seed = self.config, self.seed
        factories: list[Callable[[], gym.Env]] = [
            _EnvFactory(self.make_task, config, EXPLORE if i < config.n_explore else EXPLOIT, position_fn, seed + i)
            for i in range(n_envs)
        ]
        envs: VecEnv = SubprocVecEnv(factories) if self.vec_env == "subproc" else DummyVecEnv(factories)
        envs.seed(seed)
        if config.explore_bonus > 0:  # the explorers' count bonus: every env's visits counted, the explorers' steps paid
            envs = VecCountBonus(envs, config.explore_bonus, config.explore_bonus_cell, paid_key=EXPLORE_STEP_KEY)
        return envs

    def _make_executor(
        self, algo_kwargs: Optional[dict[str, Any]], verbose: int, tensorboard_log: Optional[str], device: str = "auto"
    ) -> BaseAlgorithm:
        """The SB3 algorithm on the envs: the policy the observation layout needs, our defaults under ``algo_kwargs``."""
        layout = self.env.get_attr("layout", indices=[0])[0].layout
        table = IMAGE_EXECUTOR_DEFAULTS if _has_image(self.env.observation_space) else EXECUTOR_DEFAULTS
        # a deep copy: SB3 writes into policy_kwargs (SAC adds use_sde), which must not reach the table
        kwargs = copy.deepcopy({**table.get(self.algo_class.__name__.lower(), {}), **(algo_kwargs or {})})
        kwargs.setdefault("device", device)
        policy_name = _policy_name(self.algo_class, layout)
        if policy_name is None:
            self.env.close()
            wanted = "MultiInputPolicy" if layout == "dict" else "MlpPolicy"
            raise ValueError(
                f"{self.algo_class.__name__} has no {wanted}, which the {layout!r} observation layout needs; "
                f"pick another executor or set config.observation_layout to {'flat' if layout == 'dict' else 'dict'!r}"
            )
        try:
            return self.algo_class(
                policy_name, self.env, seed=self.seed, verbose=verbose, tensorboard_log=tensorboard_log, **kwargs
            )
        except (TypeError, ValueError, AssertionError) as error:
            self.env.close()
            raise ValueError(f"{self.algo_class.__name__} cannot be built on this task: {error}") from None

    @property
    def auto_record(self) -> Optional[dict[str, Any]]:
        """What ``auto`` chose and why, as a run records it (``None`` for a given config)."""
        if self.auto is not None:
            return self.auto.to_dict()
        return self._resumed_auto

    _resumed_auto: Optional[dict[str, Any]] = None

    @property
    def frames(self) -> int:
        """Environment steps so far: graph seeding, executor training and the explorers' random walks."""
        return self.learner.seed_frames + int(self.model.num_timesteps) + self.learner.walk_frames

    def seed_graph(self) -> int:
        """Run the random-walk seeding now (otherwise the first ``learn`` does); returns its frames."""
        return self.callback.seed_graph(self.env)

    def learn(
        self,
        total_frames: int,
        callback: Optional[BaseCallback] = None,
        progress_bar: bool = False,
        log_interval: int = 1,
        checkpoint_path: Optional[str] = None,
        checkpoint_freq: int = 50_000,
        checkpoint_replay_buffer: bool = False,
    ) -> HACL:
        """
        Train until ``total_frames`` environment steps in all, seeding included (repeated calls
        continue the run up to the new total).

        :param total_frames: the frame budget of the whole run so far
        :param callback: more SB3 callbacks (e.g. an ``EvalCallback``)
        :param progress_bar: SB3's progress bar
        :param log_interval: SB3's log interval
        :param checkpoint_path: write a checkpoint of the whole run there (atomically) every
            ``checkpoint_freq`` executor steps and at the end; :meth:`resume` continues it
        :param checkpoint_freq: executor steps between checkpoints
        :param checkpoint_replay_buffer: include an off-policy executor's replay buffer
        """
        check_int("total_frames", total_frames, minimum=1)
        if checkpoint_path is not None:
            check_int("checkpoint_freq", checkpoint_freq, minimum=1)
            folder = os.path.dirname(os.path.abspath(checkpoint_path))
            if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
                raise ValueError(f"checkpoint_path {checkpoint_path!r}: the folder {folder} does not exist or is not writable")
        trained_before = int(self.model.num_timesteps)
        self.seed_graph()
        remaining = total_frames - self.frames
        if remaining <= 0:
            if trained_before == 0:
                warnings.warn(
                    f"learn({total_frames}): the graph seeding alone took {self.frames} frames, so the executor "
                    f"was not trained; pass more frames, or lower config.seed_episodes ({self.config.seed_episodes})",
                    stacklevel=2,
                )
            return self
        extra: list[BaseCallback] = [] if callback is None else [callback]
        if checkpoint_path is not None:
            extra.append(HACLCheckpointCallback(self, checkpoint_path, checkpoint_freq, checkpoint_replay_buffer))
        callbacks: BaseCallback = CallbackList([self.callback, *extra]) if extra else self.callback
        self.callback.frame_limit = total_frames
        self.model.learn(
            remaining,
            callback=callbacks,
            progress_bar=progress_bar,
            log_interval=log_interval,
            reset_num_timesteps=False,
        )
        return self

    @classmethod
    def resume(cls, checkpoint_path: str, *, trust: bool = False, **overrides: Any) -> HACL:
        """
        The run saved in a checkpoint (see :meth:`learn`'s ``checkpoint_path``), ready to
        ``learn`` on to a larger total. ``overrides``: ``HACL`` arguments to give again or change;
        ``trust``: as :meth:`load_checkpoint`'s.
        """
        agent, _ = cls.load_checkpoint(checkpoint_path, trust=trust, **overrides)
        return agent

    # --- checkpoints ------------------------------------------------------------------------------------------
    def save_checkpoint(
        self,
        path: PathLike,
        include_replay_buffer: bool = False,
        extra: Optional[dict[str, Any]] = None,
        custom_classes: Iterable[type] = (),
    ) -> None:
        """
        Write a checkpoint of the whole run to ``path``, atomically and without pickle (:mod:`sb3_hacl.checkpoint`).

        :param path: the checkpoint file (``.zip``)
        :param include_replay_buffer: also store an off-policy executor's replay buffer (large)
        :param extra: JSON-serialisable values to keep with it (e.g. a CLI's arguments)

        A run on an env factory is saved without the factory: :meth:`load_checkpoint` and
        :meth:`resume` need it again as ``env=``.
        :param custom_classes: classes the executor names besides SB3's and sb3-contrib's
        """
        policy_bytes = io.BytesIO()
        self.policy().save(policy_bytes, custom_classes)
        buffer_parts: Optional[dict[str, bytes]] = None
        if include_replay_buffer:
            if not isinstance(self.model, OffPolicyAlgorithm) or self.model.replay_buffer is None:
                raise ValueError(f"include_replay_buffer: {type(self.model).__name__} has no replay buffer")
            buffer_parts = replay_buffer_to_parts(self.model.replay_buffer)
        meta = {
            "frames": self.frames,
            "num_timesteps": int(self.model.num_timesteps),
            "init_args": jsonable_init_args(self.init_args),
            "config": self.config.to_dict(),
            "callback": self.callback.state_dict(),
            "rng": rng_state(self.env),
            "explore_bonus": self.env.state_dict() if isinstance(self.env, VecCountBonus) else None,
            "auto": self.auto_record,
            "extra": extra or {},
        }
        write_checkpoint(path, meta, policy_bytes.getvalue(), buffer_parts)

    @classmethod
    def load_checkpoint(
        cls,
        path: PathLike,
        *,
        trust: bool = False,
        custom_classes: Iterable[type] = (),
        limits: ReadLimits = DEFAULT_LIMITS,
        **overrides: Any,
    ) -> tuple[HACL, dict[str, Any]]:
        """
        Rebuild the run saved at ``path``: executor, learner, frame count and random generators
        are the checkpoint's. Everything is checked before training can start; on any error
        the envs are closed and the global random generators are as they were.

        :param path: a file written by :meth:`save_checkpoint`
        :param trust: load format-1 checkpoints (pickled) and import the modules the file names
            (an ``algo``, ``position_fn`` or env id given as ``"module:name"``)
        :param custom_classes: classes the file may name besides SB3's and sb3-contrib's
        :param limits: the most bytes each member may hold (:class:`~sb3_hacl.io_utils.ReadLimits`;
            the replay buffer is held to the executor's own buffer size)
        :param overrides: ``HACL`` arguments to give again (those a checkpoint cannot store, such as
            ``algo_kwargs`` holding classes) or to change (``vec_env``, ``verbose``)
        :return: ``(agent, extra)``: the run, ready for ``learn``, and the ``extra`` values saved with it
        :raises ValueError: naming the file and what is wrong with it
        """
        meta, members = open_checkpoint(path, trust, limits)
        args = _checkpoint_args(meta, path, overrides, trust, custom_classes)
        try:
            config = HACLConfig.from_dict(meta["config"])
        except (TypeError, KeyError, ValueError) as error:
            raise ValueError(f"{path}: checkpoint.json's config is invalid: {error}") from None
        auto = meta.get("auto")
        if auto is not None and not isinstance(auto, dict):
            raise ValueError(
                f"{path}: checkpoint.json's auto must be an object (what auto chose) or null, got {type(auto).__name__}"
            )
        saved_rng = global_rng_state()
        agent: Optional[HACL] = None
        try:
            agent = cls(args.pop("env"), config=config, **args)
            agent._resumed_auto = auto
            agent._restore(meta, members, path, trust, custom_classes, limits)
        except BaseException:
            if agent is not None:
                agent.close()
            load_global_rng_state(saved_rng)
            raise
        return agent, dict(meta.get("extra") or {})

    def _restore(
        self,
        meta: dict[str, Any],
        members: dict[str, bytes],
        path: PathLike,
        trust: bool,
        custom_classes: Iterable[type],
        limits: ReadLimits = DEFAULT_LIMITS,
    ) -> None:
        """Put a checkpoint's executor, replay buffer, learner, callback and generators into this freshly built run."""
        policy = checkpoint_policy(meta, members, path, None, trust, custom_classes, limits)
        executor: BaseAlgorithm = policy.executor
        if type(executor) is not type(self.model):
            raise ValueError(f"{path} holds a {type(executor).__name__} executor, the run builds {type(self.model).__name__}")
        mismatch = space_mismatch(executor, self.model)
        if mismatch is not None:
            what, saved, built = mismatch
            raise ValueError(
                f"{path}: the checkpoint's executor has {what} {saved}, "
                f"but the run on {self.env_id} gives {built}: it is a checkpoint of another task"
            )
        if isinstance(executor, OffPolicyAlgorithm) and executor.replay_buffer is None:  # HER: its buffer needs the envs
            executor = checkpoint_policy(meta, members, path, self.env, trust, custom_classes, limits).executor
        self.env.reset()  # consumes the construction seeds, so that the restored generator states stay
        executor.set_env(self.env)
        executor.tensorboard_log = self.model.tensorboard_log
        self.model = executor
        if isinstance(executor, OffPolicyAlgorithm):
            load_replay_buffer(executor, path, trust)
        self.learner = policy.learner
        self.callback = HACLCallback(learner=self.learner, seed=self.seed, verbose=self.verbose)
        try:
            self.callback.load_state_dict(meta.get("callback") or {"returns": meta.get("returns", [])})
            load_rng_state(meta["rng"], self.env)
            if isinstance(self.env, VecCountBonus):
                self.env.load_state_dict(meta["explore_bonus"])
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError, AttributeError) as error:
            raise ValueError(f"{path}: checkpoint.json's callback or rng state is invalid: {error}") from None
        if self.frames != meta["frames"]:
            raise ValueError(f"{path}: restored {self.frames} frames, the checkpoint says {meta['frames']}")

    def transfer_from(
        self, policy: HierarchicalAgent, keep_reward: bool = False, keep_curriculum: bool = False, keep_executor: bool = False
    ) -> HACL:
        """
        Start this run from what a trained agent knows of the same world, for a new task in it
        (the goal moved): its state graph, and on request its target set and conductors and its
        executor's weights and optimizer state. Call before the first ``learn``; the graph is not
        seeded again, and the frame count starts at 0 (the source run's frames are not this run's).
        The defaults are what was measured to work on a moved goal (docs/reuse.md: the graph
        alone solved 5 of 5 seeds; with the trained executor, 1 of 5; with everything, 0 of 5).

        :param policy: the trained agent (e.g. ``HierarchicalAgent.load(path)`` or ``other.policy()``)
        :param keep_reward: also keep where the source task's reward was (default: forget it, as
            the new task's reward is elsewhere)
        :param keep_curriculum: keep the target set and the conductors (default: start the
            curriculum again from the graph, as a freshly seeded run would: ``ExpandT(m1)``, new
            conductors)
        :param keep_executor: take the executor's weights and optimizer state (default: this
            run's freshly initialised executor learns anew on the transferred graph)
        :raises ValueError: if the executors differ in class or spaces, or this run has trained already
        """
        if self.frames:
            raise ValueError(f"transfer_from: this run has done {self.frames} frames; transfer before the first learn")
        source = policy.executor
        if type(source) is not type(self.model):
            raise ValueError(
                f"transfer_from: the agent's executor is a {type(source).__name__}, this run's a {type(self.model).__name__}"
            )
        mismatch = space_mismatch(source, self.model)
        if mismatch is not None:
            what, theirs, ours = mismatch
            raise ValueError(f"transfer_from: the agent's executor has {what} {theirs}, this run's {ours}")
        if keep_executor:
            self.model.set_parameters(source.get_parameters(), exact_match=True)  # type: ignore[arg-type]
        state = policy.learner.state_dict()
        state["seed_frames"] = 0
        if not keep_reward:
            state["reward"] = None
        if keep_curriculum:
            self.learner = HighLevel.from_state_dict(state)
        else:
            self.learner = HighLevel(self.config, StateGraph.from_state_dict(state["graph"]))
            self.learner.targets.initialize(self.learner.graph)
        self.callback = HACLCallback(learner=self.learner, seed=self.seed, verbose=self.verbose)
        return self

    def policy(self) -> HierarchicalAgent:
        """The trained agent: HC-exploit plus the executor."""
        metadata = {
            "env_id": self.env_id,
            "env_kwargs": self.env_kwargs,
            "env_wrappers": self.env_wrappers,
            "frames": self.frames,
            "seed": self.seed,
        }
        with contextlib.suppress(AttributeError):  # otherwise the executor sees the option wrapper's own observation
            metadata["executor_view"] = self.env.get_attr("executor_view_name", indices=[0])[0]
        task_space = self.env.get_attr("layout")[0].task_space
        return HierarchicalAgent(self.model, self.learner, metadata, task_space)

    def save(self, path: str) -> None:
        """Save the trained agent as one :class:`HierarchicalAgent` file."""
        self.policy().save(path)

    def close(self) -> None:
        self.env.close()


class _EnvFactory:
    """A picklable env factory (SubprocVecEnv sends it to the worker)."""

    def __init__(
        self,
        make_task: Callable[[], gym.Env],
        config: HACLConfig,
        role: str,
        position_fn: Union[str, PositionFn, None],
        seed: int,
    ) -> None:
        self.make_task, self.config, self.role, self.position_fn, self.seed = make_task, config, role, position_fn, seed

    def __call__(self) -> gym.Env:
        return make_hacl_env(self.make_task(), self.config, role=self.role, position_fn=self.position_fn, seed=self.seed)


def _checkpoint_args(
    meta: dict[str, Any], path: PathLike, overrides: dict[str, Any], trust: bool, custom_classes: Iterable[type]
) -> dict[str, Any]:
    """The ``HACL`` arguments a checkpoint records, with ``overrides``; names of modules resolve only with ``trust``."""
    args = dict(meta["init_args"])
    unsaved = args.pop("unsaved", [])
    missing = [name for name in unsaved if name not in overrides]
    if missing:
        raise ValueError(f"{path}: the run's {missing} could not be saved; pass them again to load_checkpoint")
    unknown = sorted(set(args) - set(inspect.signature(HACL.__init__).parameters))
    if unknown:
        raise ValueError(f"{path}: checkpoint.json's init_args has unknown arguments {unknown}")
    for name in ("env", "position_fn"):
        value = args.get(name)
        if isinstance(value, str) and ":" in value and name not in overrides and not trust:
            raise ValueError(
                f"{path}: its {name} {value!r} names a module to import; pass {name}= again, "
                "or trust=True (--trust) to import it (which runs its code)"
            )
    if not isinstance(args.get("env"), str) and "env" not in overrides:
        raise ValueError(f"{path}: checkpoint.json's init_args env must be a gymnasium id, got {args.get('env')!r}")
    _check_tensorboard_log(args.get("tensorboard_log"), path, "tensorboard_log" in overrides or trust)
    if "env_wrappers" not in overrides and args.get("env_wrappers"):
        specs = args["env_wrappers"]
        resolved = resolve_wrappers(specs, trust, custom_classes, path)
        args["env_wrappers"] = [
            ResolvedWrapper(spec["class"], cls, kwargs) for spec, (cls, kwargs) in zip(specs, resolved, strict=True)
        ]
    args.update(overrides)
    if isinstance(args["algo"], str) and ":" in args["algo"]:
        args["algo"] = resolve_class(args["algo"], "algo", custom_classes, trust, path)
    return args


def _check_tensorboard_log(folder: Any, path: PathLike, given: bool) -> None:
    """
    A checkpoint may name a TensorBoard folder only inside its own folder (the run's ``--out``):
    a file does not choose where a resume writes. Give ``tensorboard_log=`` again (or ``trust``)
    to write elsewhere.
    """
    if folder is None or given:
        return
    if not isinstance(folder, str):
        raise ValueError(f"{path}: checkpoint.json's tensorboard_log must be a folder name, got {folder!r}")
    run_folder = os.path.realpath(os.path.dirname(os.path.abspath(os.fspath(path))))
    target = os.path.realpath(folder)
    if os.path.commonpath([run_folder, target]) != run_folder:
        raise ValueError(
            f"{path}: its tensorboard_log {folder!r} is outside the checkpoint's folder {run_folder}; "
            "a file does not choose where a resume writes: pass tensorboard_log= (--tensorboard-log) again to write there"
        )


def _has_image(space: gym.Space) -> bool:
    spaces = space.spaces.values() if isinstance(space, gym.spaces.Dict) else [space]
    return any(is_image_space(sub, check_channels=False) for sub in spaces)


def _policy_name(algo_class: type[BaseAlgorithm], layout: str) -> Optional[str]:
    """The policy alias for the layout: ``MultiInputPolicy``, ``MlpPolicy``, or a variant (``MlpLstmPolicy``)."""
    aliases = list(getattr(algo_class, "policy_aliases", {}))
    prefix = "MultiInput" if layout == "dict" else "Mlp"
    exact = f"{prefix}Policy"
    if exact in aliases:
        return exact
    return next((alias for alias in aliases if alias.startswith(prefix)), None)


def _resolve_algo(algo: Union[str, type[BaseAlgorithm]]) -> type[BaseAlgorithm]:
    if isinstance(algo, str) and ":" in algo:  # the caller's own "module:Class"
        try:
            algo = pkgutil.resolve_name(algo)
        except (ImportError, AttributeError, ValueError) as error:
            raise ValueError(f"algo {algo!r} cannot be imported: {error}") from None
    if isinstance(algo, str):
        return _serves(algorithm_class(algo))
    if isinstance(algo, type) and issubclass(algo, BaseAlgorithm):
        return _serves(algo)
    raise TypeError(f"algo must be a name, 'module:Class' or an SB3 algorithm class, got {algo!r}")


#: algorithms that cannot be the executor, and why
CANNOT_SERVE = {
    "ARS": "it plays its candidate policies in episodes of its own and passes its callbacks no per-step "
    "infos, which carry HACL's option reports, so the high level would never learn",
}


def _check_masks(algo_class: type[BaseAlgorithm], env: VecEnv) -> None:
    """MaskablePPO serves only where the task env gives action masks (sb3-contrib's ``ActionMasker``)."""
    if "Maskable" not in algo_class.__name__ or env.has_attr("action_masks"):
        return
    env.close()
    raise ValueError(
        f"algo {algo_class.__name__} needs action masks, and the task env has no action_masks(): wrap it in "
        "sb3_contrib.common.wrappers.ActionMasker (env_wrappers=[(ActionMasker, {'action_mask_fn': ...})], or "
        "--wrapper on the command line), or use PPO"
    )


def _serves(algo_class: type[BaseAlgorithm]) -> type[BaseAlgorithm]:
    """``algo_class`` if it can be HACL's executor; else a ``ValueError`` that says why not."""
    for base in algo_class.__mro__:
        if base.__name__ in CANNOT_SERVE and base.__module__.startswith("sb3_contrib"):
            raise ValueError(f"algo {algo_class.__name__} cannot be HACL's executor: {CANNOT_SERVE[base.__name__]}")
    return algo_class


def _layout_for_replay_buffer(config: HACLConfig, algo_kwargs: dict[str, Any]) -> HACLConfig:
    """HER relabels Dict goal-env observations: ``"auto"`` becomes ``"dict"``, ``"flat"`` is refused."""
    buffer_class = algo_kwargs.get("replay_buffer_class")
    if not (isinstance(buffer_class, type) and issubclass(buffer_class, HerReplayBuffer)):
        return config
    if config.observation_layout == "flat":
        raise ValueError("HerReplayBuffer needs Dict observations: set observation_layout='dict' or 'auto', not 'flat'")
    if config.progress_reward:
        raise ValueError(
            f"config.progress_reward={config.progress_reward}: HerReplayBuffer's relabelling cannot recompute it "
            "(it depends on each step's start); set progress_reward=0 or use another replay buffer"
        )
    return config.replace(observation_layout="dict")
