"""
The trained agent: HC-exploit plus the executor, with SB3's ``predict`` signature. It is not an SB3
``BasePolicy``: it drives one (the executor's). Its evaluation env is
:func:`~sb3_hacl.wrappers.evaluation.make_eval_env`; its file is :mod:`sb3_hacl.agent_file`.
"""

from __future__ import annotations

import io
from collections.abc import Iterable
from typing import Any, NamedTuple, Optional, Union

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_hacl.agent_file import file_name, read_agent_file, write_agent_file
from sb3_hacl.envs.adapter import get_adapter
from sb3_hacl.graph import StateGraph
from sb3_hacl.high_level import EXPLOIT, HighLevel
from sb3_hacl.io_utils import DEFAULT_LIMITS, PathLike, ReadLimits
from sb3_hacl.options import GOAL, OptionState, advance, decide, end_option, subgoal_point
from sb3_hacl.save_util import describe_space
from sb3_hacl.wrappers.observation import ExecutorObservation, GoalEncoder


def _observation_batch(raw: Any, single: bool, n_envs: int) -> np.ndarray:
    """The task observations as a batch; a Dict one (a goal env's, unflattened) as an object array of dicts."""
    if isinstance(raw, dict):
        batch = np.empty(n_envs, dtype=object)
        for i in range(n_envs):
            batch[i] = raw if single else {key: np.asarray(value)[i] for key, value in raw.items()}
        return batch
    return np.asarray(raw)[None] if single else np.asarray(raw)


class OptionStates(NamedTuple):
    """
    Each env's option as :meth:`HierarchicalAgent.predict` carries it from call to call, as
    sb3-contrib's ``RNNStates`` carries an LSTM's: int arrays of shape ``(n_envs,)``.

    :param previous: slot of the last reached subgoal (``max_targets`` before any)
    :param subgoal: target slot of the current subgoal, or -1
    :param subgoal_macro: the current subgoal's macro-state; -1 without one, -2 / -3 for the
        planner's probe and reward points, -4 for go-anywhere's goal point
    :param steps: executor steps taken in the current option
    """

    previous: np.ndarray
    subgoal: np.ndarray
    subgoal_macro: np.ndarray
    steps: np.ndarray

    @classmethod
    def initial(cls, n_envs: int, max_targets: int) -> OptionStates:
        """The state before any decision: no subgoal reached, none chosen."""
        return cls.from_array(np.tile(np.array([max_targets, -1, -1, 0], dtype=np.int64), (n_envs, 1)))

    @classmethod
    def from_array(cls, array: np.ndarray) -> OptionStates:
        """From an ``(n_envs, 4)`` array, columns in field order."""
        rows = np.asarray(array, dtype=np.int64).reshape(-1, 4)
        return cls(*(rows[:, column].copy() for column in range(4)))

    def as_array(self) -> np.ndarray:
        """An ``(n_envs, 4)`` int array, columns in field order."""
        return np.stack([np.asarray(field, dtype=np.int64).reshape(-1) for field in self], axis=1)


def _option_states(state: Any, n_envs: int) -> OptionStates:
    """``state`` as :class:`OptionStates`; an ``(n_envs, 4)`` array (or a one-element tuple of one) is read too."""
    if isinstance(state, OptionStates):
        array = state.as_array()
    else:
        array = np.asarray(state[0] if isinstance(state, tuple) and len(state) == 1 else state, dtype=np.int64)
    if array.size != 4 * n_envs:
        raise ValueError(f"state holds {array.size // 4} envs' options, but the observation has {n_envs} envs")
    return OptionStates.from_array(array)


class HierarchicalAgent:
    """
    HC-exploit plus the trained executor (the paper's test phase: no target, no HC-explore, no graph
    growth).

    :meth:`predict` has SB3's signature and carries each env's option in ``state``, an
    :class:`OptionStates` (previous-subgoal slot, subgoal slot or -1, subgoal macro-state or -1,
    steps in the option), as ``RecurrentPPO`` carries its LSTM state in ``RNNStates``, so
    ``stable_baselines3.common.evaluation.evaluate_policy`` works on an env built by :func:`make_eval_env`.

    :param executor: the trained SB3 model (observation ``Dict(observation, desired_goal, achieved_goal)``)
    :param learner: the learner state (graph, target set, conductors, config)
    :param metadata: JSON-able facts saved with the policy (e.g. ``env_id``, ``env_kwargs``)
    :param task_observation_space: the task's observation space; needed with
        ``observation_layout="flat"`` (the executor only sees the flattened Box)
    """

    def __init__(
        self,
        executor: BaseAlgorithm,
        learner: HighLevel,
        metadata: Optional[dict[str, Any]] = None,
        task_observation_space: Optional[spaces.Space] = None,
    ) -> None:
        self.executor = executor
        self.learner = learner
        self.metadata: dict[str, Any] = dict(metadata or {})
        config = learner.config
        dim = learner.graph.position_dim
        if dim is None:
            raise ValueError("the learner's graph is empty: train (or seed) before building a policy")
        self.encoder = GoalEncoder(config.goal_encoding, config.max_macros, dim, config.goal_scale, config.goal_clip)
        # the executor's input space says which layout the (possibly "auto") config resolved to
        task_space: spaces.Space = executor.observation_space
        if isinstance(task_space, spaces.Dict):
            task_space = task_space["observation"]
            layout = "dict"
            given = task_observation_space
            if isinstance(given, (spaces.Dict, spaces.Tuple)) and spaces.flatten_space(given) == task_space:
                task_space = given  # a Dict task observation, flattened for the executor
        else:
            layout = "flat"
            if task_observation_space is None:
                raise ValueError("a flat-layout executor needs task_observation_space (the task env's observation space)")
            task_space = task_observation_space
        if config.observation_layout not in ("auto", layout):
            raise ValueError(
                f"the executor takes {layout}-layout observations but the config says "
                f"observation_layout={config.observation_layout!r}"
            )
        self.task_observation_space: spaces.Space = task_space
        self._layout = ExecutorObservation(layout, task_space, self.encoder.spaces())
        view = self.metadata.get("executor_view")  # a task family's executor view, rebuilt here
        self._saved_view = None if view is None else get_adapter(view).saved_view
        if view is not None and self._saved_view is None:
            raise ValueError(f"the saved agent's executor view {view!r} has no saved_view in its task adapter")
        self._rng = np.random.default_rng(0)
        #: how :meth:`predict` with a ``goal`` walks the graph: ``"target"`` (each option's subgoal is
        #: the next live target on the path, as in training) or ``"macro"`` (the next macro-state)
        self.goal_hops = "target"
        #: with a ``goal``, once the agent is in the goal's macro-state, aim the last option at the
        #: goal point itself (reached within ``delta / 2``), as training aims at the reward's point;
        #: ``False``: stop at the macro-state (within the graph's resolution of the goal)
        self.goal_approach = True
        #: with a ``goal``: a greedy option that has run more than this many steps without reaching
        #: its subgoal samples the executor's actions instead (a deterministic executor that bumps
        #: into a wall does so forever; chosen on Maze15's tuning seeds, docs/reuse.md); ``None``:
        #: always greedy. Sampling draws from torch's global generator: seed it for repeatable runs
        self.unstick_steps: Optional[int] = max(1, self.config.option_steps // 4)

    @property
    def config(self):
        return self.learner.config

    def initial_state(self, n_envs: int) -> OptionStates:
        """Each env's option before the first decision."""
        return OptionStates.initial(n_envs, self.config.max_targets)

    def predict(
        self,
        observation: Union[np.ndarray, dict[str, np.ndarray]],
        state: Optional[tuple[np.ndarray, ...]] = None,
        episode_start: Optional[np.ndarray] = None,
        deterministic: bool = True,
        goal: Optional[np.ndarray] = None,
    ) -> tuple[np.ndarray, OptionStates]:
        """
        :param observation: ``{"observation": ..., "agent_position": ...}`` (batched or single)
        :param state: the :class:`OptionStates` returned by the previous call (``None`` at the start)
        :param episode_start: which envs start a new episode (their option state is reset)
        :param deterministic: greedy conductor and executor (the default, as for evaluation)
        :param goal: go somewhere else than the task's goal: a position (one for all envs, or one
            per env). The high level then plans over the state graph's transitions to the
            macro-state nearest it, and gives the executor the first target on that path (or the
            macro-state itself) as each option's subgoal; the conductor is not asked.
            Once there, the last option aims at ``goal`` itself (:attr:`goal_approach`); an option
            under way when the goal changes ends as usual before the next one heads there
        :return: the actions and the new state
        """
        if not isinstance(observation, dict) or "agent_position" not in observation:
            raise ValueError("HierarchicalAgent needs observations with the agent position: build the env with make_eval_env")
        positions = np.asarray(observation["agent_position"], dtype=float)
        single = positions.ndim == 1
        positions = positions[None] if single else positions
        raw_batch = _observation_batch(observation["observation"], single, len(positions))
        options = self._options_at_start(state, episode_start, len(positions))
        nearest, _ = self.learner.graph.nearest(positions)
        goals = self._goal_points(goal, len(positions))
        destinations = None if goals is None else self.learner.graph.nearest(goals)[0]
        desired, achieved = [], []
        for i in range(len(positions)):
            destination = None if destinations is None else int(destinations[i])
            point = None if goals is None else goals[i]
            subgoal, agent = self._step_option(options, i, int(nearest[i]), positions[i], deterministic, destination, point)
            desired.append(subgoal)
            achieved.append(agent)
        executor_obs = self._layout.make_batch(
            self._task_view(raw_batch, options, positions, goals), np.stack(desired), np.stack(achieved)
        )
        actions, _ = self.executor.predict(executor_obs, deterministic=deterministic)
        if goals is not None and deterministic and self.unstick_steps is not None:
            stuck = options[:, 3] > self.unstick_steps  # a greedy option this long without its subgoal: sample
            if stuck.any():
                sampled, _ = self.executor.predict(executor_obs, deterministic=False)
                actions = np.where(stuck.reshape((-1,) + (1,) * (np.ndim(actions) - 1)), sampled, actions)
        return (actions[0] if single else actions), OptionStates.from_array(options)

    # --- predict, step by step ------------------------------------------------------------------------------
    def _options_at_start(self, state: Any, episode_start: Optional[np.ndarray], n_envs: int) -> np.ndarray:
        """Each env's option as an ``(n_envs, 4)`` array: the carried state, reset where an episode starts."""
        options = (self.initial_state(n_envs) if state is None else _option_states(state, n_envs)).as_array()
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            options[starts] = self.initial_state(int(starts.sum())).as_array()
        return options

    def _goal_points(self, goal: Optional[np.ndarray], n_envs: int) -> Optional[np.ndarray]:
        """Each env's goal position, ``(n_envs, dim)`` (``None`` without one)."""
        if goal is None:
            return None
        goals = np.asarray(goal, dtype=float)
        dim = int(self.learner.graph.position_dim or 0)
        if goals.ndim == 1 and goals.shape == (dim,):
            goals = np.broadcast_to(goals, (n_envs, dim))
        if goals.shape != (n_envs, dim) or not np.all(np.isfinite(goals)):
            raise ValueError(f"goal must be a finite position of dimension {dim} (or one per env), got shape {np.shape(goal)}")
        return goals

    def _step_option(
        self,
        options: np.ndarray,
        i: int,
        nearest: int,
        position: np.ndarray,
        deterministic: bool,
        destination: Optional[int] = None,
        goal: Optional[np.ndarray] = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Env ``i``'s option after its last step (ended? then HC-exploit decides again, or the
        planner heads for ``destination``, the macro-state of the point ``goal``), written back
        into ``options``; returns the executor's goal pair for this step.
        """
        row = options[i]
        option = OptionState(
            previous=int(row[0]), subgoal=None if row[1] < 0 else int(row[1]), subgoal_macro=int(row[2]), steps=int(row[3])
        )
        if option.subgoal_macro == GOAL:
            option.probe = goal
        if option.subgoal_macro != -1 and option.steps > 0:  # the previous step ended here: did it end the option?
            option.steps -= 1
            reached, exceeded = advance(self.learner, option, nearest, 0.0, position)
            end_option(option, reached)
            if reached or exceeded:
                option.subgoal, option.subgoal_macro = None, -1
        if option.subgoal_macro == -1:
            if destination is None:
                decide(self.learner, EXPLOIT, option, self._rng, deterministic, nearest=nearest, position=position)
            else:
                self._head_for(option, nearest, destination, goal)
        if option.subgoal_macro == GOAL and option.probe is None:  # the goal was dropped mid-option
            option.subgoal_macro = -1
        desired, agent = self.encoder.encode(self.learner, option.subgoal_macro, position, nearest, probe=option.probe)
        options[i] = (
            option.previous,
            -1 if option.subgoal is None else option.subgoal,
            option.subgoal_macro,
            option.steps + 1,
        )
        return desired, agent

    def _head_for(self, option: OptionState, nearest: int, destination: int, goal: Optional[np.ndarray] = None) -> None:
        """
        A new option towards ``destination``: the first target on a shortest graph path, or the
        destination; in the destination itself, the point ``goal`` (with :attr:`goal_approach`).
        """
        if self.goal_hops not in ("target", "macro"):
            raise ValueError(f"goal_hops must be 'target' or 'macro', got {self.goal_hops!r}")
        if self.goal_approach and goal is not None and nearest == destination:
            option.steps = 0
            option.subgoal, option.subgoal_macro, option.planned = None, GOAL, True
            option.probe = np.asarray(goal, dtype=float)
            return
        hop = self.learner.next_on_path(nearest, destination, first_hop=self.goal_hops == "macro")
        macro = destination if hop < 0 else hop  # no known path: aim straight at it
        option.steps = 0
        option.subgoal, option.subgoal_macro, option.planned = self.learner.slot_of(macro), macro, True

    def _task_view(
        self, raw_batch: np.ndarray, options: np.ndarray, positions: np.ndarray, goals: Optional[np.ndarray] = None
    ) -> np.ndarray:
        """The task observations as the executor saw them in training (a task family's view, e.g. a painted frame)."""
        if self._saved_view is None:
            return raw_batch
        view = self._saved_view
        return np.stack(
            [
                view(frame, subgoal_point(self.learner, int(row[2]), None if goals is None else goals[i]), position)
                for i, (frame, row, position) in enumerate(zip(raw_batch, options, positions, strict=True))
            ]
        )

    def step_fn(self, to_observation: Any = None):
        """
        ``step_fn(obs, policy_state) -> (action, next_state)`` for the exact optimality checks
        (:func:`~sb3_hacl.envs.is_optimal_chain_policy`): the state is a hashable tuple.

        :param to_observation: maps the task observation to this policy's input; the default takes
            the task's own position (the chain: the state; the mazes: decoded from the cell index)
        """

        discrete = isinstance(self.executor.action_space, spaces.Discrete)

        def step(obs: Any, policy_state: Any) -> tuple[Any, Any]:
            observation = to_observation(obs) if to_observation is not None else obs
            state = None if policy_state is None else OptionStates.from_array(np.array(policy_state)[None])
            action, new_state = self.predict(observation, state, deterministic=True)
            options = tuple(int(v) for v in new_state.as_array()[0])
            if discrete:
                return int(np.asarray(action).reshape(-1)[0]), options
            return np.asarray(action), options  # a Box action (continuous control) stays an array

        return step

    @classmethod
    def load_learner(
        cls, path: Union[PathLike, io.IOBase], *, trust: bool = False, limits: ReadLimits = DEFAULT_LIMITS
    ) -> tuple[HighLevel, dict[str, Any]]:
        """
        The high level of a saved policy (graph, target set with its per-target tallies,
        conductors) and its metadata, without building (or reading) the executor: what the plots need.
        """
        return cls.load(path, trust=trust, learner_only=True, limits=limits)  # type: ignore[return-value]

    # --- save / load ---------------------------------------------------------------------------------------
    def save(self, path: Union[PathLike, io.IOBase], custom_classes: Iterable[type] = ()) -> None:
        """
        One zip file, with no pickle in it (format 2): the executor as JSON, ``.npz`` and a
        weights-only torch file (:mod:`sb3_hacl.save_util`, optimizer state included); the graph,
        the conductors, the target set and the config as JSON and ``.npz``. Written atomically to
        a path, or to a binary stream.

        :param custom_classes: classes the executor's attributes name besides SB3's and
            sb3-contrib's (a custom policy or features extractor); :meth:`load` needs them again
        """
        write_agent_file(path, self.executor, self.learner, self.metadata, self.task_observation_space, custom_classes)

    @classmethod
    def load(
        cls,
        path: Union[PathLike, io.IOBase],
        device: str = "auto",
        custom_objects: Optional[dict[str, Any]] = None,
        *,
        trust: bool = False,
        custom_classes: Iterable[type] = (),
        env: Any = None,
        learner_only: bool = False,
        limits: ReadLimits = DEFAULT_LIMITS,
    ) -> HierarchicalAgent:
        """
        Load a policy written by :meth:`save`. Nothing in the file is unpickled and no module it
        names is imported (:mod:`sb3_hacl.save_util`), unless ``trust=True``.

        :param device: the executor's torch device
        :param custom_objects: executor attributes to use instead of the saved ones, as in SB3's ``load``
        :param trust: also load files of format 1, whose executor is in SB3's own format (which
            unpickles, i.e. can run any code), and import the modules a file names
        :param custom_classes: classes the file may name besides SB3's and sb3-contrib's
        :param env: a VecEnv to attach to the executor (an off-policy executor with ``HerReplayBuffer``
            needs it to rebuild its buffer)
        :param learner_only: return ``(learner, metadata)`` instead: the graph, targets and
            conductors without the executor (:meth:`load_learner`; the executor's members are not read)
        :param limits: the most bytes each member may hold (:class:`~sb3_hacl.io_utils.ReadLimits`);
            raise them only for files you trust
        :raises ValueError: on a truncated, corrupt or foreign file, another format version, or a
            format-1 file without ``trust``; the error names the file and what is wrong
        """
        learner, metadata, executor, saved_space = read_agent_file(
            path,
            device,
            custom_objects,
            trust=trust,
            custom_classes=custom_classes,
            env=env,
            learner_only=learner_only,
            limits=limits,
        )
        if executor is None:
            return learner, metadata  # type: ignore[return-value]
        try:
            return cls(executor, learner, metadata, saved_space)
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{file_name(path)}: the executor does not fit the saved learner: {error}") from None

    def check_spaces(self, observation_space: spaces.Space, action_space: spaces.Space, where: str = "the env") -> None:
        """
        Refuse an env whose task observation or action space differs from the ones this agent was trained on.

        :param observation_space: the task env's observation space (without :func:`make_eval_env`'s wrapping)
        :param where: what the env is, for the error
        :raises ValueError: naming both spaces
        """
        if observation_space != self.task_observation_space:
            raise ValueError(
                f"{where} has observation space {describe_space(observation_space)}, "
                f"but this agent was trained on {describe_space(self.task_observation_space)}"
            )
        if action_space != self.executor.action_space:
            raise ValueError(
                f"{where} has action space {describe_space(action_space)}, "
                f"but this agent acts in {describe_space(self.executor.action_space)}"
            )

    @property
    def graph(self) -> StateGraph:
        return self.learner.graph
