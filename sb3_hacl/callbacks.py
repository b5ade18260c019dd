"""
The SB3 half of HACL: :class:`HACLCallback`, the single writer of the learner state.

Every step it applies the envs' reports (``info["hacl_trajectory"]`` chunks to the graph,
``info["hacl"]`` option outcomes to the conductors and the target set), and keeps the envs'
view of the learner current: in-process envs share the callback's learner object; envs in
other processes get snapshots (``env_method("hacl_sync", ...)``) whenever it changed, at most
every ``sync_interval`` steps.

Also :class:`EveryNTimestepsOnGrid`, SB3's ``EveryNTimesteps`` on fixed multiples, the trigger of
the solve checks, the checkpoints and the benchmark's curves.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections import deque
from typing import Any, Optional, Union

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EventCallback, EveryNTimesteps
from stable_baselines3.common.utils import safe_mean
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from sb3_hacl.config import HACLConfig
from sb3_hacl.envs.adapter import METRICS_KEY
from sb3_hacl.high_level import EXPLOIT, EXPLORE, HighLevel
from sb3_hacl.presets import resolve_config
from sb3_hacl.rollout import continue_rollout_from
from sb3_hacl.validation import check_int
from sb3_hacl.wrappers.option import REPORT_KEY, WALK_STEPS_KEY
from sb3_hacl.wrappers.recorder import TRAJECTORY_KEY


class EveryNTimestepsOnGrid(EveryNTimesteps):
    """
    SB3's :class:`~stable_baselines3.common.callbacks.EveryNTimesteps` on a fixed grid: the event
    fires at the first step at or past each multiple of ``n_steps`` (``model.num_timesteps``, over
    all envs). SB3's counts each period from the step that fired, so it drifts by the overshoot
    when the number of envs does not divide ``n_steps``; on the grid, checks stay comparable
    across runs with different ``n_envs`` and a resumed run keeps its schedule. Subclass it and
    override ``_on_event``, or pass the ``callback`` to trigger, as with SB3's.

    :param n_steps: timesteps between two events (>= 1)
    :param callback: the callback to trigger (``None``: a subclass's ``_on_event``)
    """

    def __init__(self, n_steps: int, callback: Optional[BaseCallback] = None) -> None:
        super().__init__(check_int("n_steps", n_steps, minimum=1), callback)  # type: ignore[arg-type]

    @property
    def next_trigger(self) -> int:
        """The timestep at or after which the next event fires."""
        return self.last_time_trigger + self.n_steps

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last_time_trigger >= self.n_steps:
            self.last_time_trigger = self.num_timesteps - self.num_timesteps % self.n_steps
            return self._on_event()
        return True


class HACLCallback(BaseCallback):
    """
    Drive HACL inside ``model.learn``: seed the graph (Algorithm 3, line 1; the frames count),
    assign roles (the first ``n_explore`` envs run HC-explore), train the conductors, expand the
    target set, keep the envs in sync, and log under ``hacl/``.

    :param config: HACL hyperparameters (config, dict of fields, or preset name); must match the
        envs' (checked at training start). ``None`` (and no ``learner``): the envs' config, read at
        training start, so a YAML file states it once, in the wrapper
    :param learner: an existing learner to continue (e.g. seeded by :class:`~sb3_hacl.HACL`)
    :param seed: seed of the random-walk seeding
    :param log_interval: steps between ``hacl/`` log records (they are also recorded at every rollout end)
    :param save_path: where to write the trained agent (a :class:`~sb3_hacl.agent.HierarchicalAgent`
        zip) at training end; ``"auto"``: ``hacl_agent.zip`` in the folder of the first training
        env's ``Monitor`` file (rl-zoo3's run folder); ``None``: not written
    :param verbose: 1 prints each curriculum expansion
    """

    def __init__(
        self,
        config: Union[HACLConfig, dict[str, Any], str, None] = None,
        learner: Optional[HighLevel] = None,
        seed: Optional[int] = None,
        log_interval: int = 64,
        save_path: Optional[str] = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if learner is not None and config is not None:
            raise ValueError("give HACLCallback a config or a learner, not both (a learner carries its config)")
        self._config_from_envs = learner is None and config is None
        self.learner = learner if learner is not None else HighLevel(resolve_config(config))
        self.config = self.learner.config
        self.seed = seed
        self.log_interval = check_int("log_interval", log_interval, minimum=1)
        if save_path is not None and not isinstance(save_path, str):
            raise TypeError(f"save_path must be None, 'auto' or a file path, got {type(save_path).__name__}")
        self.save_path = save_path
        self.saved_to: Optional[str] = None
        #: stop training once :attr:`frames` reaches it (``HACL.learn`` sets it; ``None``: SB3's timesteps decide)
        self.frame_limit: Optional[int] = None
        self._shared = False
        self._dirty = False
        self._steps_since_sync = 0
        self._stage_changed = False
        self._returns: deque[float] = deque(maxlen=100)
        self._metrics: deque[dict[str, Any]] = deque(maxlen=100)  # a task family's per-episode metrics

    @property
    def frames(self) -> int:
        """Environment steps so far, graph seeding included."""
        return int(self.num_timesteps) + self.learner.seed_frames + self.learner.walk_frames

    # --- SB3 hooks ---------------------------------------------------------------------------------------
    def _init_callback(self) -> None:
        venv = self.training_env
        try:
            configs = venv.env_method("hacl_config")
        except AttributeError:
            raise ValueError(
                "HACLCallback needs envs wrapped by HACLOptionWrapper (see sb3_hacl.wrappers.make_hacl_env)"
            ) from None
        if self._config_from_envs and not self.learner.ready:
            self.learner = HighLevel(HACLConfig.from_dict(configs[0]))
            self.config = self.learner.config
        for index, values in enumerate(configs):
            difference = HACLConfig.from_dict(values).mismatch(self.config)
            if difference is not None:
                name, theirs, mine = difference
                raise ValueError(
                    f"env {index}'s HACL wrapper has {name}={theirs!r}, the callback {mine!r}: build both from the same config"
                )
        n_envs = venv.num_envs
        if self.config.n_explore > n_envs:
            raise ValueError(f"n_explore={self.config.n_explore} exceeds the number of envs ({n_envs})")
        for index in range(n_envs):
            venv.env_method("hacl_set_role", EXPLORE if index < self.config.n_explore else EXPLOIT, indices=[index])
        self._shared = isinstance(venv.unwrapped, DummyVecEnv)
        if self._shared:
            venv.env_method("hacl_attach", self.learner)

    def seed_graph(self, venv: VecEnv) -> int:
        """
        Algorithm 3, lines 1-3, once: ``seed_episodes`` random walks in the first env of ``venv``
        build the first graph and ``ExpandT(m1)``. Returns the frames they took (0 if already done,
        or with ``seed_episodes=0``, where the executor's first trajectory seeds the graph).
        """
        if self.learner.ready or self.config.seed_episodes == 0:
            return 0
        walks = venv.env_method("hacl_random_walks", self.config.seed_episodes, self.seed, indices=[0])[0]
        self.learner.seed(walks.trajectories, walks.frames)
        return int(walks.frames)

    def _on_training_start(self) -> None:
        self._hand_learner_to_evaluation_envs()
        seeded = False
        frames = self.seed_graph(self.training_env)
        if frames:
            seeded = True
            if self.verbose:
                print(
                    f"HACL: seeded the graph with {self.config.seed_episodes} random-walk episodes "
                    f"({frames} frames): {self.learner.graph.n_macros} macro-states, "
                    f"targets {self.learner.targets.targets}"
                )
        self._sync(force=True)
        self._stage_changed = self.learner.ready  # the first pictures show the stage training starts from
        if seeded or self.model.num_timesteps == 0:
            # The envs were reset before the target set existed: restart them so that the first
            # options have subgoals (and, after seeding, the task envs start fresh).
            continue_rollout_from(self.model, self.training_env.reset(), np.ones(self.training_env.num_envs, dtype=bool))

    def _hand_learner_to_evaluation_envs(self) -> None:
        """
        Give the training learner to the HACL wrappers of the evaluation callbacks that run beside
        this one (rl-zoo3's ``EvalCallback`` env, built from the same ``env_wrapper``): SB3 passes
        ``learn()``'s locals, its root callback among them, to ``on_training_start``. Only wrappers
        that ask for it (``follow_training_learner``) and live in this process are given it.
        """
        pending = [self.locals.get("callback")]
        while pending:
            callback = pending.pop()
            if isinstance(callback, CallbackList):
                pending.extend(callback.callbacks)
            elif isinstance(callback, EventCallback):
                pending.append(callback.callback)
            venv = getattr(callback, "eval_env", None)
            if callback is not self and isinstance(venv, VecEnv):
                for wrapper in _evaluation_wrappers(venv):
                    wrapper.hacl_evaluate_with(self.learner)

    def _on_step(self) -> bool:
        learner = self.learner
        frames = self.frames
        for index, info in enumerate(self.locals["infos"]):
            chunk = info.get(TRAJECTORY_KEY)
            if chunk is not None and learner.apply_trajectory(chunk[0], chunk[1]):
                self._dirty = True
            report = info.get(REPORT_KEY)
            if report is not None:
                added = learner.apply_option(index, report, frames)
                self._dirty = True
                self._stage_changed = self._stage_changed or bool(added)
                if added and self.verbose:
                    record = learner.targets.history[-1]
                    print(
                        f"HACL: stage {record.stage} ({record.reason}) at {frames} frames: added {list(added)}, "
                        f"{len(learner.targets)} targets, {learner.graph.n_macros} macro-states"
                    )
            episode = info.get("episode")
            if episode is not None:
                self._returns.append(float(episode["r"]))
            metrics = info.get(METRICS_KEY)
            if metrics is not None:
                self._metrics.append(metrics)
            walked = info.get(WALK_STEPS_KEY)
            if walked:
                learner.walk_frames += int(walked)
        self._steps_since_sync += 1
        if not self._shared and self._dirty and self._steps_since_sync >= self.config.sync_interval:
            self._sync()
        if self.n_calls % self.log_interval == 0:
            self._log()
        # the explorers' random walks are frames SB3 does not count: with them, stop at the run's frame
        # budget (without them SB3's own count stops the run, at the end of a rollout, as it always did)
        return self.frame_limit is None or self.learner.walk_frames == 0 or self.frames < self.frame_limit

    def _on_rollout_end(self) -> None:
        self._log()  # before SB3 trains and dumps its logs, so every dump carries hacl/
        if self._stage_changed:
            self._stage_changed = False
            self._log_pictures()

    def _log_pictures(self) -> None:
        """At a stage change, with a TensorBoard folder: the graph with its targets' success, and the curriculum."""
        from stable_baselines3.common.logger import Image, TensorBoardOutputFormat

        if not any(isinstance(form, TensorBoardOutputFormat) for form in self.logger.output_formats):
            return
        from sb3_hacl.plotting import figure_array, plot_curriculum, plot_target_success

        learner, exclude = self.learner, ("stdout", "log", "json", "csv")
        targets = learner.targets
        graph = figure_array(
            lambda stream: plot_target_success(
                learner.graph, targets.target_success_rates(), stream, targets.targets, title=f"stage {targets.stage}"
            )
        )
        self.logger.record("hacl/targets", Image(graph, "HWC"), exclude=exclude)
        timeline = figure_array(lambda stream: plot_curriculum(targets.history, stream))
        self.logger.record("hacl/curriculum", Image(timeline, "HWC"), exclude=exclude)

    def _on_training_end(self) -> None:
        if getattr(self, "model", None) is None:  # rl-zoo3 calls this after a failed start, too
            return
        self._log()
        if self.save_path is not None and self.learner.ready:
            self.saved_to = self._save_agent(self.save_path)
            if self.verbose and self.saved_to is not None:
                print(f"HACL: saved the agent to {self.saved_to}")

    def _save_agent(self, save_path: str) -> Optional[str]:
        from sb3_hacl.agent import HierarchicalAgent  # the agent module needs the wrappers, not this one

        venv = self.training_env
        if save_path == "auto":
            folder = venv.env_method("hacl_monitor_folder", indices=[0])[0]
            if folder is None:  # e.g. rl-zoo3's optimisation trials, which log no Monitor files
                warnings.warn(
                    "HACLCallback(save_path='auto'): the training envs write no Monitor file, so there is no "
                    "run folder; the agent is not saved (give a path to save it)",
                    RuntimeWarning,
                    stacklevel=2,
                )
                return None
            save_path = os.path.join(folder, "hacl_agent.zip")
        task_space = venv.get_attr("layout", indices=[0])[0].task_space
        spec = venv.get_attr("spec", indices=[0])[0]
        metadata = {"env_id": spec.id if spec is not None else None, "frames": self.frames, "seed": self.seed}
        with contextlib.suppress(AttributeError):  # a task family's executor view: the saved agent rebuilds it
            metadata["executor_view"] = venv.get_attr("executor_view_name", indices=[0])[0]
        HierarchicalAgent(self.model, self.learner, metadata, task_space).save(save_path)
        return save_path

    # --- persistence ------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """What the callback keeps between steps: the last 100 episode returns and task-family metrics."""
        return {"returns": [float(r) for r in self._returns], "metrics": [dict(m) for m in self._metrics]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (a checkpoint's; ``metrics`` may be missing from older ones)."""
        self._returns.clear()
        self._returns.extend(float(r) for r in state["returns"])
        self._metrics.clear()
        self._metrics.extend(dict(m) for m in state.get("metrics", []))

    # --- internals ------------------------------------------------------------------------------------------
    def _sync(self, force: bool = False) -> None:
        if self._shared:
            return
        if force or self._dirty:
            self.training_env.env_method("hacl_sync", self.learner.live_state_dict())
            self._dirty = False
            self._steps_since_sync = 0

    def _log(self) -> None:
        learner = self.learner
        subgoal_rate, option_length = learner.option_statistics()
        record = self.logger.record
        record("hacl/frames", self.frames)
        record("hacl/n_macros", learner.graph.n_macros)
        record("hacl/n_targets", len(learner.targets))
        record("hacl/stage", max(learner.targets.stage, 0))
        record("hacl/target_success_rate", learner.targets.success_rate)
        record("hacl/subgoal_success_rate", subgoal_rate)
        record("hacl/option_length", option_length)
        if learner.config.stall_draw:
            record("hacl/stalled", float(learner.stalled))  # HC-explore draws any target (the curriculum is frozen)
        if self._returns:
            record("hacl/ep_return", float(np.mean(self._returns)))
        if self._metrics:  # the task adapter's info metrics (e.g. Montezuma's key points), over the last 100 episodes
            for name in self._metrics[-1]:
                values = [float(episode[name]) for episode in self._metrics if name in episode]
                record(f"hacl/{name}", float(safe_mean(values)))


def _evaluation_wrappers(venv: VecEnv) -> list[Any]:
    """The HACL wrappers with ``follow_training_learner`` in ``venv``'s envs, if they live in this process."""
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    if not isinstance(venv, DummyVecEnv):
        return []  # another process: such a wrapper warns that it runs without a learner
    found = []
    for top in venv.envs:
        env: Any = top
        while env is not None:
            if getattr(env, "follow_training_learner", False):
                found.append(env)
                break
            env = getattr(env, "env", None)
    return found
