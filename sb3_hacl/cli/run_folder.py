"""
One run per output folder: ``sb3-hacl train`` holds an exclusive lock on ``--out`` for its whole
life, refuses a folder that holds another run unless told to resume or overwrite it, and ties the
folder's files to one run by a run id.
"""

from __future__ import annotations

import csv
import io
import os
import uuid
from types import TracebackType
from typing import IO, Optional

from sb3_hacl.io_utils import atomic_write_text

LOCK_FILE = ".sb3-hacl.lock"
#: the files of a run; a folder holding any of them holds a run
RUN_FILES = ("train_args.json", "checkpoint.zip", "agent.zip", "summary.json", "metrics.csv", "graph.png")


class FolderLocked(RuntimeError):
    """Another process holds the folder's lock."""


class RunFolder:
    """
    The exclusive lock of an output folder (``fcntl.flock`` on :data:`LOCK_FILE`, released by the
    OS when the process ends, so a killed run never leaves a stale lock).

    :param path: the folder (created if missing)
    :raises FolderLocked: on entering, if another process holds the lock
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self._stream: Optional[IO[str]] = None

    def __enter__(self) -> RunFolder:
        os.makedirs(self.path, exist_ok=True)
        refuse_links(self.path)
        try:  # O_NOFOLLOW: a lock file that is a link is never opened (it would truncate what it points to)
            handle = os.open(os.path.join(self.path, LOCK_FILE), os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
        except OSError as error:
            raise OSError(f"{self.path}: cannot open its lock file {LOCK_FILE}: {error.strerror}") from None
        stream = os.fdopen(handle, "a+")
        try:
            _lock(stream)
        except OSError:
            stream.seek(0)
            holder = stream.read().strip() or "another process"
            stream.close()
            raise FolderLocked(f"{self.path} is being written by another sb3-hacl run ({holder})") from None
        stream.seek(0)
        stream.truncate()
        stream.write(f"pid {os.getpid()}")
        stream.flush()
        self._stream = stream
        return self

    def __exit__(
        self, kind: Optional[type[BaseException]], error: Optional[BaseException], traceback: Optional[TracebackType]
    ) -> None:
        if self._stream is not None:
            self._stream.close()  # closing releases the lock
            self._stream = None

    def holds_a_run(self) -> list[str]:
        """The run files already in the folder."""
        return [name for name in RUN_FILES if os.path.exists(os.path.join(self.path, name))]

    def clear(self) -> None:
        """Remove a previous run's files (``--overwrite``), the earlier metrics parts included."""
        for name in os.listdir(self.path):
            if name in RUN_FILES or (name.startswith("metrics-part") and name.endswith(".csv")):
                os.unlink(os.path.join(self.path, name))


def refuse_links(folder: str) -> None:
    """
    Refuse a run folder in which a run file (or the lock, a metrics part, the plots folder) is a
    symbolic link: sb3-hacl writes only inside its folder, and never through a link.

    :raises ValueError: naming the link
    """
    for name in os.listdir(folder):
        is_run_file = name in (*RUN_FILES, LOCK_FILE, "plots") or name.startswith(("metrics-part", ".tmp-"))
        if is_run_file and os.path.islink(os.path.join(folder, name)):
            link = os.path.join(folder, name)
            raise ValueError(f"{link} is a symbolic link; sb3-hacl does not write through links in a run folder")


def _lock(stream: IO[str]) -> None:
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        msvcrt.locking(stream.fileno(), msvcrt.LK_NBLCK, 1)  # type: ignore[attr-defined]
    else:
        fcntl.flock(stream.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)


def new_run_id() -> str:
    """The id that ties a folder's ``train_args.json`` and ``checkpoint.zip`` to one run."""
    return uuid.uuid4().hex


def cut_metrics(out: str, num_timesteps: int, step_column: str = "time/total_timesteps") -> Optional[str]:
    """
    Before a resume: ``metrics.csv`` becomes ``metrics-part<k>.csv`` holding only the rows logged
    at or before the checkpoint's ``num_timesteps`` (the later ones are retrained, and logged
    again by the resumed run). Returns the part's name, or ``None`` without a ``metrics.csv``.
    """
    current = os.path.join(out, "metrics.csv")
    if not os.path.exists(current):
        return None
    with open(current, newline="") as stream:
        rows = list(csv.reader(stream))
    kept = rows[:1]
    if rows and step_column not in rows[0]:
        raise ValueError(
            f"{current} has no {step_column!r} column, so its rows cannot be cut at the checkpoint; "
            "put the column back, or move the file away to resume without it"
        )
    if rows:
        column = rows[0].index(step_column)
        for row in rows[1:]:
            if len(row) != len(rows[0]):
                continue  # a row torn by the kill
            try:
                step = float(row[column])
            except (IndexError, ValueError):
                continue  # a row torn by the kill
            if step <= num_timesteps:
                kept.append(row)
    part = 1
    while os.path.exists(os.path.join(out, f"metrics-part{part}.csv")):
        part += 1
    name = f"metrics-part{part}.csv"
    text = io.StringIO()
    csv.writer(text, lineterminator="\n").writerows(kept)
    atomic_write_text(os.path.join(out, name), text.getvalue())
    os.unlink(current)
    return name
