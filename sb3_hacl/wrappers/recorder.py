"""Graph recording: trajectory chunks for Algorithm 1, the second of the HACL wrappers."""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np

from sb3_hacl.graph import StateGraph
from sb3_hacl.validation import check_int
from sb3_hacl.wrappers.position import POSITION_KEY

TRAJECTORY_KEY = "hacl_trajectory"


class GraphRecorder(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    Buffer the agent's positions (from :class:`AgentPositionWrapper`) over each real episode and
    report them as trajectory chunks ``(positions, clip_length)`` in ``info["hacl_trajectory"]``.

    A chunk is reported at every episode end and, mid-episode, every ``chunk_size`` steps; the
    next chunk starts with the last position of the previous one, so no transition is lost. An
    episode that *terminates* (a death, a game over) is clipped by ``clip_length`` (the paper's
    ``l``); mid-episode chunks keep the last ``clip_length`` positions back until it is known that
    no death follows.

    :param env: an env whose info carries ``agent_position``
    :param clip_length: positions dropped before a terminal end (>= 0)
    :param chunk_size: steps between mid-episode reports (>= 1); bounds the buffer
    :param graph: optional graph to update directly (single env without SB3); under SB3 leave it
        ``None`` and let :class:`~sb3_hacl.callbacks.HACLCallback` apply the reports
    """

    def __init__(self, env: gym.Env, clip_length: int = 0, chunk_size: int = 256, graph: Optional[StateGraph] = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, clip_length=clip_length, chunk_size=chunk_size)  # not the graph
        super().__init__(env)
        self.clip_length = check_int("clip_length", clip_length, minimum=0)
        self.chunk_size = check_int("chunk_size", chunk_size, minimum=1)
        self.graph = graph
        self._buffer: list[np.ndarray] = []

    def _report(self, info: dict[str, Any], positions: list[np.ndarray], clip: int) -> None:
        chunk = (np.asarray(positions, dtype=float), clip)
        info[TRAJECTORY_KEY] = chunk
        if self.graph is not None:
            self.graph.update(chunk[0], clip_length=clip)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._buffer = [_position(info)]
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._buffer.append(_position(info))
        if terminated or truncated:
            self._report(info, self._buffer, self.clip_length if terminated else 0)
            self._buffer = []
        elif len(self._buffer) > self.chunk_size + self.clip_length:
            keep = self.clip_length + 1
            self._report(info, self._buffer[: -self.clip_length] if self.clip_length else self._buffer, 0)
            self._buffer = self._buffer[-keep:]
        return obs, float(reward), terminated, truncated, info


def _position(info: dict[str, Any]) -> np.ndarray:
    try:
        return info[POSITION_KEY]
    except KeyError:
        raise KeyError("GraphRecorder needs info['agent_position']: wrap the env in AgentPositionWrapper first") from None
