"""The key-point curve: the success rates of the paper's Fig. 5 key points, recorded over training."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Optional

import numpy as np

from sb3_hacl.callbacks import EveryNTimestepsOnGrid
from sb3_hacl.envs.montezuma import (
    KEYPOINTS,
    KEYPOINTS_KEY,
)
from sb3_hacl_bench.montezuma.methods import game_env

#: games over which the key-point success rates are taken (as ``hacl/keypoint/*``)
WINDOW = 100


class KeyPointCurve(EveryNTimestepsOnGrid):
    """
    Every ``record_every`` agent steps, the key-point success rates over the last
    :data:`WINDOW` games, the games so far, rooms visited and (for HACL) the graph's size, the
    curriculum's stage and its per-target tallies (attempts, reached), and the policy's entropy
    after its last update (SB3's ``train/entropy_loss``, negated; absent before the first); and
    the frames at the end of the first game that reached each key point.

    :param frames_of: the run's frames so far (HACL adds its graph seeding)
    :param record_every: agent steps between curve points
    :param learner: HACL's learner, for the macro-state and target counts
    """

    def __init__(self, frames_of: Callable[[], int], record_every: int, learner: Any = None) -> None:
        super().__init__(record_every)
        self.frames_of, self.record_every, self.learner = frames_of, record_every, learner
        self.games: deque[dict[str, Any]] = deque(maxlen=WINDOW)
        self.n_games = 0
        self.first: dict[str, Optional[int]] = dict.fromkeys(KEYPOINTS)
        self.most_rooms = 0
        self.best_score = 0.0
        self.curve: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        self.observe(self.locals["infos"])
        return super()._on_step()

    def _on_event(self) -> bool:
        self.curve.append(self.point())
        return True

    def observe(self, infos: Sequence[dict[str, Any]]) -> None:
        """Take in one step's infos (a finished game carries its key points)."""
        for info in infos:
            keypoints = info.get(KEYPOINTS_KEY)
            if keypoints is None:
                continue
            game = dict(keypoints)
            if "episode" in info:
                game["score"] = float(info["episode"]["r"])
                self.best_score = max(self.best_score, game["score"])
            self.games.append(game)
            self.n_games += 1
            self.most_rooms = max(self.most_rooms, int(game["rooms"]))
            for name in KEYPOINTS:
                if game[name] and self.first[name] is None:
                    self.first[name] = self.frames_of()

    def state_dict(self) -> dict[str, Any]:
        """The curve so far, as JSON (a continued run's)."""
        return {
            "games": list(self.games),
            "n_games": self.n_games,
            "first": self.first,
            "most_rooms": self.most_rooms,
            "best_score": self.best_score,
            "curve": self.curve,
            "next": self.next_trigger,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        self.games = deque(state["games"], maxlen=WINDOW)
        self.n_games, self.first = int(state["n_games"]), dict(state["first"])
        self.most_rooms, self.best_score = int(state["most_rooms"]), float(state["best_score"])
        self.curve, self.last_time_trigger = list(state["curve"]), int(state["next"]) - self.n_steps

    def point(self) -> dict[str, Any]:
        games = list(self.games)
        point: dict[str, Any] = {"frames": self.frames_of(), "games": self.n_games}
        for name in KEYPOINTS:
            point[name] = float(np.mean([g[name] for g in games])) if games else 0.0
        point["rooms"] = float(np.mean([g["rooms"] for g in games])) if games else 0.0
        scores = [g["score"] for g in games if "score" in g]
        point["score"] = float(np.mean(scores)) if scores else 0.0
        # the (executor's) policy entropy at its last update, in nats (ln 18 = 2.89 is uniform):
        # whether a rate that falls goes with a policy that has stopped exploring
        model = getattr(self, "model", None)
        entropy_loss = None if model is None else model.logger.name_to_value.get("train/entropy_loss")
        if entropy_loss is not None:
            point["entropy"] = -float(entropy_loss)
        if self.learner is not None:
            targets = self.learner.targets
            point["n_macros"] = int(self.learner.graph.n_macros)
            point["n_targets"] = len(targets)
            point["stage"] = int(targets.stage)
            # HC-explore's attempts at each target and its successes, cumulative (differences
            # between points give the executor's success per target over time)
            point["tallies"] = {str(target): list(tally) for target, tally in sorted(targets.tallies.items())}
        return point


def random_play(seed: int, frames: int, record_every: int) -> KeyPointCurve:
    env = game_env()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    steps = 0
    curve = KeyPointCurve(lambda: steps, record_every)
    for steps in range(1, frames + 1):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        curve.observe([info])
        if steps % record_every == 0:
            curve.curve.append(curve.point())
        if terminated or truncated:
            env.reset()
    env.close()
    return curve
