"""
Smoke runs of the documented commands: ``SB3_HACL_SMOKE=N`` makes ``train`` stop after at most
``N`` executor steps past where it starts (a resume trains ``N`` more), and ``train``,
``evaluate`` and ``delta`` play at most 1 evaluation episode or 5 random walks. Each command
says so in one line. ``tests/test_doc_commands.py`` runs every command of the docs this way.
"""

from __future__ import annotations

import os
from typing import Optional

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
