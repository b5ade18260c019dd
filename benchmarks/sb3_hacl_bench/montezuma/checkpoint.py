"""Where a Montezuma run's files lie, and its resumable checkpoints (written, read, and checked against the run's settings)."""

from __future__ import annotations

import json
import os
from typing import Any, Optional


def run_path(out: str, method: str, seed: int) -> str:
    return os.path.join(out, method, f"seed{seed}.json")


def checkpoint_dir(out: str, method: str, seed: int) -> str:
    """Where a run's checkpoints live (removed once its JSON is written)."""
    return os.path.join(out, method, f"seed{seed}.ckpt")


def load_checkpoint(out: str, method: str, seed: int) -> Optional[dict[str, Any]]:
    """The latest checkpoint's record (``None``: none); its ``piece`` folder is complete."""
    path = os.path.join(checkpoint_dir(out, method, seed), "latest.json")
    if not os.path.exists(path):
        return None
    with open(path) as stream:
        return json.load(stream)  # type: ignore[no-any-return]


class CheckpointSettingsError(ValueError):
    """A checkpoint asked to continue under settings other than its own."""


def check_checkpoint_settings(
    folder: str, saved: dict[str, Any], settings: dict[str, Any], defaults: Optional[dict[str, Any]] = None
) -> None:
    """
    Refuse to continue a checkpoint written with other settings (a run must not mix two).

    :param folder: the checkpoint's folder (named in the error)
    :param saved: its record (:func:`load_checkpoint`); one written before settings were recorded
        is not checked
    :param settings: this run's ``n_envs``, ``record_every`` and resolved ``params``
    :param defaults: the method's defaults: a setting the checkpoint did not record (one added
        to the method since) had its default
    """
    if "settings" not in saved:
        return

    def flat(record: dict[str, Any], under: dict[str, Any]) -> dict[str, Any]:  # "param <name>", beside n_envs
        return {
            **{name: value for name, value in record.items() if name != "params"},
            **{f"param {name}": value for name, value in {**under, **record.get("params", {})}.items()},
        }

    old, new = flat(saved["settings"], defaults or {}), flat(settings, {})
    differ = [
        f"{name}: {old.get(name)!r} there, {new.get(name)!r} here"
        for name in sorted(old.keys() | new.keys())
        if old.get(name) != new.get(name)
    ]
    if differ:
        raise CheckpointSettingsError(
            f"the checkpoint {folder} was written with other settings ({'; '.join(differ)}): "
            "run with its settings to continue it, or remove the folder to start again"
        )
