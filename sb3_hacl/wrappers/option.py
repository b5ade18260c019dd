"""The subgoal / option wrapper: what the executor sees, earns, and where its episodes end."""

from __future__ import annotations

import math
import os
import warnings
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor

from sb3_hacl.config import HACLConfig
from sb3_hacl.envs.adapter import adapter_for
from sb3_hacl.high_level import EXPLOIT, EXPLORE, HighLevel
from sb3_hacl.options import OptionState, advance, decide, end_option, new_episode, steps_left, subgoal_point
from sb3_hacl.presets import resolve_config
from sb3_hacl.random_walk import RandomWalks, collect_random_walks
from sb3_hacl.rewards import executor_reward, executor_step_reward
from sb3_hacl.type_aliases import OptionReport
from sb3_hacl.wrappers.observation import ExecutorObservation, GoalEncoder
from sb3_hacl.wrappers.position import POSITION_KEY, AgentPositionWrapper
from sb3_hacl.wrappers.recorder import TRAJECTORY_KEY

REPORT_KEY = "hacl"
#: ``info`` key of the random-walk steps an explorer took after this step (``config.probe_walk``)
WALK_STEPS_KEY = "hacl_walk_steps"
#: ``info`` key of "this step is an explorer's" (with ``config.explore_bonus``: its count bonus is paid)
EXPLORE_STEP_KEY = "hacl_explore"
ROLES = (EXPLORE, EXPLOIT)


class HACLOptionWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    Turn a task env into the executor's env: **an option is an episode**.

    At each option start the conductor of this env's role (HC-explore or HC-exploit) picks a
    subgoal among the target set. The executor then acts; the option ends when the agent's
    nearest macro-state is the subgoal (``terminated``), after ``option_steps`` steps
    (``truncated``), or when the real episode ends. Each step pays Eq. 6. Between options,
    ``reset()`` is a *soft* reset: the inner env goes on where it is, and only a real episode end
    resets it (like SB3's ``EpisodicLifeEnv``), so a ``Monitor`` inside sees the real episodes.

    The observation is ``Dict(observation, desired_goal, achieved_goal)`` (SB3's goal-env layout;
    :meth:`compute_reward` is vectorised, ``info["is_success"]`` is "subgoal reached"), or the same
    three parts in one ``Box`` (``config.observation_layout``; ``"auto"`` is flat for vector task
    observations, see :class:`~sb3_hacl.wrappers.observation.ExecutorObservation`). At every
    option end, ``info["hacl"]`` reports the outcome for the learner.

    The env below must carry the agent position (:class:`AgentPositionWrapper`) and, for graph
    growth, a :class:`~sb3_hacl.wrappers.GraphRecorder`; :func:`make_hacl_env` builds the stack.

    :param env: the wrapped task env
    :param config: a :class:`~sb3_hacl.config.HACLConfig`, a dict of its fields, or a preset name
    :param role: ``"explore"`` or ``"exploit"``; :class:`~sb3_hacl.callbacks.HACLCallback`
        reassigns it
    :param learner: the learner to read (and, when this wrapper owns it, to update). ``None``: a
        private learner this wrapper updates itself from its own reports (one env, no SB3); seed it
        with :meth:`seed_graph`
    :param seed: seed of the subgoal sampling
    """

    def __init__(
        self,
        env: gym.Env,
        config: Union[HACLConfig, dict[str, Any], str, None] = None,
        role: str = EXPLOIT,
        learner: Optional[HighLevel] = None,
        seed: Optional[int] = None,
    ) -> None:
        super().__init__(env)
        self.config = resolve_config(config if config is not None else (learner.config if learner else HACLConfig()))
        # the spec records the config (as a dict), not the learner object a rebuilt stack would not share
        gym.utils.RecordConstructorArgs.__init__(self, config=self.config.to_dict(), role=role, seed=seed)
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        try:
            position_dim = int(env.get_wrapper_attr("position_dim"))
        except AttributeError:
            raise ValueError(
                "HACLOptionWrapper needs the agent position below it: wrap the env in AgentPositionWrapper "
                "and GraphRecorder first, or use sb3_hacl.wrappers.make_hacl_env"
            ) from None
        self.role = role
        self.learner = learner if learner is not None else HighLevel(self.config)
        self.owns_learner = learner is None
        if (
            self.learner.config.goal_encoding != self.config.goal_encoding
            or self.learner.config.max_macros != self.config.max_macros
        ):
            raise ValueError("the learner's goal_encoding and max_macros must match the wrapper's config")
        self.encoder = GoalEncoder(
            self.config.goal_encoding, self.config.max_macros, position_dim, self.config.goal_scale, self.config.goal_clip
        )
        self.layout = ExecutorObservation(self.config.observation_layout, env.observation_space, self.encoder.spaces())
        self.observation_space = self.layout.space
        self._rng = np.random.default_rng(seed)
        self._needs_reset = True
        self._obs: Any = None
        self._position = np.zeros(position_dim)
        self._nearest = -1
        self._state = OptionState(previous=self.config.max_targets)
        self._decision_n_live = 0
        #: an evaluation env's wrapper (rl-zoo3's): the HACL callback of the run it evaluates hands it the
        #: training learner at training start (:meth:`hacl_evaluate_with`)
        self.follow_training_learner = False
        #: set once it follows: HC-exploit decides greedily and ``info["is_success"]`` is the task's,
        #: at real episode ends only (what an evaluation callback expects)
        self.evaluation_mode = False
        self._warned_alone = False

    # --- gymnasium API ---------------------------------------------------------------------------------
    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._needs_reset = True
        info: dict[str, Any] = {}
        if self._needs_reset:
            self._obs, info = self.env.reset(seed=seed, options=options)
            self._position = info.pop(POSITION_KEY)
            if self.owns_learner and TRAJECTORY_KEY in info:
                self.learner.apply_trajectory(*info[TRAJECTORY_KEY])
            self._state = new_episode(self.learner, self.role, self._rng)
            self._needs_reset = False
        self._nearest = self._nearest_macro(self._position)
        decide(
            self.learner,
            EXPLOIT if self._state.exploiting else self.role,
            self._state,
            self._rng,
            deterministic=self.evaluation_mode,
            nearest=self._nearest,
            position=self._position,
        )
        self._decision_n_live = self.learner.n_live
        return self._observation(), info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("the option ended with the real episode: call reset() before step()")
        before = self._position
        self._obs, extrinsic, terminated, truncated, info = self.env.step(action)
        # internal plumbing: SB3's DummyVecEnv deep-copies every info, so the position stops here
        self._position = np.asarray(info.pop(POSITION_KEY), dtype=float)
        if self.config.explore_bonus > 0:  # the explorers' count bonus (a VecCountBonus above) needs them
            # an explorer: HC-explore, or a planning HC-exploit env before any reward (it wanders the frontier)
            no_reward = self.config.planning and self.learner.best_reward_position is None
            explorer = (self.role == EXPLORE and not self._state.exploiting) or no_reward
            info[POSITION_KEY], info[EXPLORE_STEP_KEY] = self._position, explorer
        if self.owns_learner and TRAJECTORY_KEY in info:
            self.learner.apply_trajectory(*info[TRAJECTORY_KEY])
        self._nearest = self._nearest_macro(self._position)
        extrinsic = float(extrinsic)
        if not math.isfinite(extrinsic):
            raise ValueError(f"the task env returned a non-finite reward {extrinsic!r}; HACL's rewards need finite ones")
        if extrinsic > self._state.reward:  # where the reward was: the planner's destination
            self._state.reward, self._state.reward_position = extrinsic, tuple(self._position.tolist())
        reached, exceeded = advance(self.learner, self._state, self._nearest, extrinsic, self._position)
        config = self.config
        failed = exceeded or (config.penalize_termination and terminated and not reached)
        reward = executor_step_reward(reached, failed, extrinsic, config.alpha, config.c2, config.c3)
        if config.terminal_step_cost and terminated and not reached:
            reward -= config.alpha * config.c3 * steps_left(self.learner, self._state)
        if config.progress_reward:
            reward += config.alpha * config.progress_reward * self._progress(before, self._position)
        episode_end = terminated or truncated
        # with config.terminal_timeout an exceeded option is terminal for the executor: SB3 bootstraps no value past it
        option_terminated = bool(reached or terminated or (exceeded and config.terminal_timeout))
        option_truncated = not option_terminated and bool(exceeded or truncated)
        if reached or exceeded or episode_end:
            if config.probe_walk and not episode_end and not self.evaluation_mode and self._walks_now():
                # the executor's option is over (its flags stand); the walk may end the real episode
                terminated, truncated = self._walk(info)
                episode_end = terminated or truncated
            report = self._finish_option(reached, terminated, episode_end)
            info[REPORT_KEY] = report
            if self.owns_learner:
                self.learner.apply_option(0, report)
        if self.evaluation_mode:
            task_success = info.pop("is_success", None)
            if episode_end and task_success is not None:
                info["is_success"] = task_success
        else:
            info["is_success"] = bool(reached)
        return self._observation(), reward, option_terminated, option_truncated, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Eq. 6 without the extrinsic and step-limit terms (what HER can recompute), vectorised."""
        reached = self.encoder.reached(self.learner, achieved_goal, desired_goal)
        config = self.config
        return np.asarray(executor_reward(reached, False, 0.0, config.alpha, config.c2, config.c3), dtype=np.float32)

    # --- internals ---------------------------------------------------------------------------------------
    def _nearest_macro(self, position: np.ndarray) -> int:
        return self.learner.graph.nearest_index(position)

    def _progress(self, before: np.ndarray, after: np.ndarray) -> float:
        """How much nearer the step brought the agent to its subgoal (``config.progress_reward``; 0 without one)."""
        point = subgoal_point(self.learner, self._state.subgoal_macro, self._state.probe)
        if point is None:
            return 0.0
        return float(np.linalg.norm(before - point) - np.linalg.norm(after - point))

    def _walks_now(self) -> bool:
        """
        Whether the option now ending brought an explorer to its HC-explore target (as
        :meth:`_finish_option` reports it), and walks are on now (``config.walk_after_reward``).
        """
        state = self._state
        if not self.config.walk_after_reward and self.learner.best_reward_position is not None:
            return False
        return state.target is not None and state.target_hit and (self.role == EXPLORE or self.config.wanderer_attempts)

    def _walk(self, info: dict[str, Any]) -> tuple[bool, bool]:
        """
        Go-Explore's explore step (``config.probe_walk``): uniformly random actions from here, until
        the walk's length or the real episode's end. A reward found is the option's
        (``state.reward``), the recorder's trajectory chunks join this step's, and the walk's steps
        are reported in ``info`` (frames that SB3 does not count). Returns the last step's
        ``(terminated, truncated)``.
        """
        state = self._state
        chunks = [info[TRAJECTORY_KEY]] if TRAJECTORY_KEY in info else []
        terminated = truncated = False
        steps = 0
        while steps < self.config.probe_walk and not (terminated or truncated):
            self._obs, extrinsic, terminated, truncated, walk_info = self.env.step(random_action(self.action_space, self._rng))
            steps += 1
            self._position = np.asarray(walk_info.pop(POSITION_KEY), dtype=float)
            extrinsic = float(extrinsic)
            if not math.isfinite(extrinsic):
                raise ValueError(f"the task env returned a non-finite reward {extrinsic!r}; HACL's rewards need finite ones")
            if extrinsic > state.reward:
                state.reward, state.reward_position = extrinsic, tuple(self._position.tolist())
            if TRAJECTORY_KEY in walk_info:
                if self.owns_learner:
                    self.learner.apply_trajectory(*walk_info[TRAJECTORY_KEY])
                else:
                    chunks.append(walk_info[TRAJECTORY_KEY])
            if "episode" in walk_info:  # the Monitor below: the real episode ended in the walk
                info["episode"] = walk_info["episode"]
        if chunks:
            info[TRAJECTORY_KEY] = join_chunks(chunks)
        info[WALK_STEPS_KEY] = steps
        if self.owns_learner:
            self.learner.walk_frames += steps
        self._nearest = self._nearest_macro(self._position)
        return bool(terminated), bool(truncated)

    def _observation(self) -> Any:
        state = self._state
        return self.layout.build(
            self._obs, self.encoder, self.learner, state.subgoal_macro, self._position, self._nearest, state.probe
        )

    def _finish_option(self, reached: bool, terminated: bool, episode_end: bool) -> OptionReport:
        if self.follow_training_learner and self.owns_learner and not self._warned_alone:
            self._warned_alone = True
            warnings.warn(
                "a HACL evaluation env runs without the training learner (in another process than the "
                "HACLCallback, or not under an EvalCallback of its run?): it has no graph and no subgoals. "
                "Use a DummyVecEnv for it.",
                RuntimeWarning,
                stacklevel=2,
            )
        state = self._state
        previous = state.previous
        end_option(state, reached)
        # a planning HC-exploit env heading for a frontier target before any reward explores too; its
        # attempts count for the curriculum with config.wanderer_attempts
        explore = state.target is not None and (self.role == EXPLORE or self.config.wanderer_attempts)
        hl_end = episode_end or (explore and state.target_hit)
        report = OptionReport(
            role=EXPLORE if explore else (EXPLOIT if state.exploiting else self.role),
            target=state.target if explore else 0,  # type: ignore[arg-type]
            target_macro=self.learner.macro_of_slot(state.target) if explore else -1,  # type: ignore[arg-type]
            previous=previous,
            action=None if state.planned else state.subgoal,
            n_live=self._decision_n_live,
            extrinsic=state.extrinsic,
            reached=reached,
            target_reached=bool(explore and state.target_hit),
            steps=state.steps,
            hl_end=hl_end,
            hl_terminal=terminated or (explore and state.target_hit),
            next_previous=state.previous,
            planned=state.planned,
            reward=state.reward,
            reward_position=state.reward_position,
            subgoal=state.subgoal,
            episode_end=episode_end,
            terminated=terminated,
        )
        if explore and state.target_hit:
            state.target = None  # a new HC-explore target at the next decision
            state.probe_due = self.config.planning  # the planner explores around the target first
            # or HC-exploit takes the rest of the real episode from the frontier (no new target)
            state.exploiting = self.config.exploit_on_arrival and self.role == EXPLORE
        if episode_end:
            self._needs_reset = True
        return report

    # --- the learner connection (called through VecEnv.env_method) -----------------------------------------
    def subgoal_position(self) -> Optional[np.ndarray]:
        """Position of the current option's subgoal macro-state (``None`` without one)."""
        if not self.learner.ready:
            return None
        return subgoal_point(self.learner, self._state.subgoal_macro, self._state.probe)

    def hacl_config(self) -> dict[str, Any]:
        return self.config.to_dict()

    def hacl_attach(self, learner: HighLevel) -> None:
        """Share the owner's learner (same process: the callback's object itself)."""
        self._check_compatible(learner.config)
        self.learner = learner
        self.owns_learner = False
        self.evaluation_mode = False  # the callback drives this env: it trains

    def hacl_evaluate_with(self, learner: HighLevel) -> None:
        """
        Evaluate the training ``learner`` (same process, the callback's object): HC-exploit decides
        greedily and ``info["is_success"]`` is the task's, at real episode ends only, as an
        evaluation callback expects. The next reset starts a new episode.
        """
        self.hacl_attach(learner)
        self.evaluation_mode = True
        self._needs_reset = True

    def hacl_sync(self, snapshot: dict[str, Any]) -> None:
        """Refresh a replica of the owner's learner (another process)."""
        if self.owns_learner:
            self.learner = HighLevel(self.config)
            self.owns_learner = False
        self.learner.load_live_state_dict(snapshot)

    def hacl_set_role(self, role: str) -> None:
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        if role != self.role:
            self.role = role
            self._needs_reset = True

    def hacl_random_walks(self, n_episodes: int, seed: Optional[int] = None) -> RandomWalks:
        """Random-walk episodes on the task env below any ``Monitor`` (they are not training episodes)."""
        position_wrapper, below_monitor = _find_walk_env(self.env)
        walks = collect_random_walks(
            below_monitor, n_episodes, seed=seed, position_fn=position_wrapper.position_fn, max_steps_per_episode=100_000
        )
        self._needs_reset = True
        return walks

    def hacl_rng_state(self) -> dict[str, Any]:
        """The subgoal sampler's state and the task env's ``np_random`` state (for checkpoints)."""
        return {"subgoals": self._rng.bit_generator.state, "task": self.unwrapped.np_random.bit_generator.state}

    def hacl_load_rng_state(self, state: dict[str, Any]) -> None:
        self._rng.bit_generator.state = state["subgoals"]
        self.unwrapped.np_random.bit_generator.state = state["task"]

    def hacl_monitor_folder(self) -> Optional[str]:
        """The folder of the ``Monitor`` file below this wrapper (rl-zoo3's run folder), if any."""
        env: gym.Env = self.env
        while isinstance(env, gym.Wrapper):
            if isinstance(env, Monitor) and env.results_writer is not None:
                return os.path.dirname(os.path.abspath(env.results_writer.file_handler.name))
            env = env.env
        return None

    def hacl_summary(self) -> dict[str, Any]:
        """What this env believes (for consistency checks across processes)."""
        return {
            "n_macros": self.learner.graph.n_macros,
            "positions": self.learner.graph.positions.copy(),
            "targets": list(self.learner.targets.targets),
            "role": self.role,
        }

    def seed_graph(self, n_episodes: Optional[int] = None, seed: Optional[int] = None) -> int:
        """Standalone use: seed this wrapper's own learner with random walks; returns the frames used."""
        if not self.owns_learner:
            raise RuntimeError("this wrapper reads a learner it does not own; seed through its owner")
        walks = self.hacl_random_walks(self.config.seed_episodes if n_episodes is None else n_episodes, seed)
        self.learner.seed(walks.trajectories, walks.frames)
        return walks.frames

    def _check_compatible(self, other: HACLConfig) -> None:
        difference = self.config.mismatch(other)
        if difference is not None:
            name, mine, theirs = difference
            raise ValueError(
                f"HACL wrapper and learner disagree on {name} ({mine!r} vs {theirs!r}): build both from the same config"
            )
        self.config = other


def _find_walk_env(env: gym.Env) -> tuple[AgentPositionWrapper, gym.Env]:
    """
    The position wrapper, and the env random walks should run on: below any Monitor (they are not
    training episodes), with the task family's walk wrappers (e.g. Montezuma's: a walk's episode
    ends at a death there too, so the clip length drops the dead positions and no edge joins a
    death to the respawn point).
    """
    position_wrapper: Optional[AgentPositionWrapper] = None
    current: gym.Env = env
    while True:
        if isinstance(current, AgentPositionWrapper) and position_wrapper is None:
            position_wrapper = current
        if isinstance(current, Monitor):
            current = current.env
            break
        if not isinstance(current, gym.Wrapper):
            break
        current = current.env
    if position_wrapper is None:
        raise ValueError("no AgentPositionWrapper below the HACL wrapper")
    walk_env = current if isinstance(current, gym.Env) else position_wrapper.env
    adapter = adapter_for(walk_env)
    return position_wrapper, walk_env if adapter is None else adapter.wrap_walk(walk_env)


def random_action(space: gym.Space, rng: np.random.Generator) -> Any:
    """A uniformly random action of ``space`` drawn from ``rng`` (so a checkpoint's RNG state covers it)."""
    if isinstance(space, spaces.Discrete):
        return int(space.start + rng.integers(space.n))
    if isinstance(space, spaces.MultiDiscrete):
        return (space.start + rng.integers(space.nvec)).astype(space.dtype)
    if isinstance(space, spaces.MultiBinary):
        return rng.integers(2, size=space.shape).astype(space.dtype)
    if isinstance(space, spaces.Box) and space.is_bounded():
        return rng.uniform(space.low, space.high).astype(space.dtype)
    return space.sample()


def join_chunks(chunks: list[tuple[np.ndarray, int]]) -> tuple[np.ndarray, int]:
    """
    Consecutive trajectory chunks of one episode as one (each starts with the last position of
    the one before, :class:`~sb3_hacl.wrappers.GraphRecorder`); the clip is the last chunk's.
    """
    if len(chunks) == 1:
        return chunks[0]
    positions = [chunks[0][0]] + [chunk[0][1:] for chunk in chunks[1:]]
    return np.concatenate(positions), chunks[-1][1]
