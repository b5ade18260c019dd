"""
Smoke runs of the documented commands: ``SB3_HACL_SMOKE=N`` makes ``train`` stop after at most
``N`` executor steps past where it starts (a resume trains ``N`` more), and ``train``,
``evaluate`` and ``delta`` play at most 1 evaluation episode or 5 random walks, with the
evaluation's and the solve check's episodes cut at ``N`` steps. Each command says so in one
line. ``tests/test_doc_commands.py`` runs every command of the docs this way.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, Optional

import gymnasium as gym

#: the environment variable
SMOKE_VARIABLE = "SB3_HACL_SMOKE"
SMOKE_EPISODES = 1
SMOKE_WALKS = 5


def smoke_steps() -> Optional[int]:
    """The smoke budget, or ``None`` when the variable is unset or empty."""
    text = os.environ.get(SMOKE_VARIABLE, "").strip()
    if not text:
        return None
    try:
        steps = int(text)
    except ValueError:
        raise SystemExit(f"sb3-hacl: {SMOKE_VARIABLE}={text!r} must be a whole number of steps >= 1") from None
    if steps < 1:
        raise SystemExit(f"sb3-hacl: {SMOKE_VARIABLE}={text!r} must be a whole number of steps >= 1")
    return steps


def smoke_count(given: int, most: int, what: str) -> int:
    """``given`` (episodes, walks), at most ``most`` in a smoke run (which says so)."""
    if smoke_steps() is None or given <= most:
        return given
    print(f"{SMOKE_VARIABLE}: a smoke run, {most} {what} instead of {given}")
    return most


def smoke_task(make_task: Callable[[], gym.Env]) -> Callable[[], gym.Env]:
    """``make_task``, whose envs a smoke run cuts at its ``N`` steps an episode (and says so, once)."""
    steps = smoke_steps()
    if steps is None:
        return make_task
    print(f"{SMOKE_VARIABLE}: a smoke run, evaluation and solve-check episodes cut at {steps} steps")

    def make() -> gym.Env:
        env: Any = gym.wrappers.TimeLimit(make_task(), max_episode_steps=steps)
        return env  # type: ignore[no-any-return]

    return make
