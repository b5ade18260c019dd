"""
Generic save helpers, as SB3's ``save_util``: atomic file writes (a reader never sees a
half-written file, a crash never leaves one), zip archives with a JSON header, and class import
by name. Imports nothing of sb3_hacl (a moved name resolves on access).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pkgutil
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from typing import IO, Any, Union

PathLike = Union[str, "os.PathLike[str]"]


def atomic_write(path: PathLike, write: Callable[[IO[bytes]], object]) -> None:
    """
    Call ``write(stream)`` on a temporary file beside ``path``, fsync it, then rename it over
    ``path`` (``os.replace`` is atomic on POSIX and Windows). The file gets the permissions of
    a plain ``open`` (``0o666`` less the umask), and temporary files that killed writers left
    for ``path`` are removed first.

    :param path: the file to (re)write
    :param write: writes the whole content to the binary stream it is given
    """
    target = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(target))
    remove_stale_temporaries(directory, os.path.basename(target))
    handle, temporary = tempfile.mkstemp(dir=directory, prefix=f".tmp-{os.getpid()}-", suffix=os.path.basename(target))
    try:
        with os.fdopen(handle, "wb") as stream:
            write(stream)
            stream.flush()
            if hasattr(os, "fchmod"):  # mkstemp makes 0o600 files
                os.fchmod(stream.fileno(), 0o666 & ~_umask())
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise


def remove_stale_temporaries(directory: str, name: str) -> list[str]:
    """
    Remove the ``.tmp-<pid>-*<name>`` files of :func:`atomic_write` in ``directory`` whose
    writer process is gone (a kill mid-write leaves one). Returns the removed names.
    """
    removed = []
    for entry in os.listdir(directory):
        if not (entry.startswith(".tmp-") and entry.endswith(name)):
            continue
        pid_text = entry[len(".tmp-") :].split("-", 1)[0]
        if pid_text.isdigit() and not _alive(int(pid_text)):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(os.path.join(directory, entry))
                removed.append(entry)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's), or cannot tell: keep its file
    return True


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write(path, lambda stream: stream.write(text.encode("utf-8")))


def read_archive(
    path: Union[PathLike, IO[bytes], io.IOBase],
    kind: str,
    meta_name: str,
    required: tuple[str, ...],
    optional: tuple[str, ...] = (),
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """
    Read one of our zip files whole: its JSON metadata and the bytes of its other members.

    :param path: the file (or a binary stream)
    :param kind: what it is, for the errors ("policy", "checkpoint")
    :param meta_name: the JSON member
    :param required: the other members it must have
    :param optional: members read when present
    :raises FileNotFoundError: if it does not exist
    :raises ValueError: if it is truncated, corrupt, foreign, or lacks a member
    """
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            missing = {meta_name, *required} - names
            if missing:
                raise ValueError(f"missing {sorted(missing)}")
            meta = json.loads(archive.read(meta_name))
            members = {name: archive.read(name) for name in (*required, *optional) if name in names}
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, ValueError, KeyError, OSError, EOFError) as error:  # JSONDecodeError is a ValueError
        raise ValueError(f"{path} is not a readable sb3-hacl {kind}: {error}") from error
    return meta, members


def check_format(meta: Any, path: object, kind: str, expected: str, version: int) -> None:
    """Refuse metadata of another format or format version, naming what was found."""
    found = meta.get("format") if isinstance(meta, dict) else None
    if found != expected:
        raise ValueError(f"{path} is not an sb3-hacl {kind} (format {found!r})")
    if meta.get("format_version") != version:
        raise ValueError(f"{path} has {kind} format version {meta.get('format_version')}, this sb3-hacl reads {version}")


def check_format_or_trusted(
    meta: Any, path: object, kind: str, expected: str, version: int, trust: bool, danger: str, verb: str, after: str
) -> None:
    """
    :func:`check_format`, except that format version 1 (whose files hold pickles) passes with
    ``trust`` and is refused without it: ``"{path} is an sb3-hacl {kind} of format 1: {danger}.
    {verb} it with trust=True (--trust) only if you trust where it came from; {after}"``.
    """
    if isinstance(meta, dict) and meta.get("format") == expected and meta.get("format_version") == 1:
        if not trust:
            raise ValueError(
                f"{path} is an sb3-hacl {kind} of format 1: {danger}. {verb} it with trust=True (--trust) "
                f"only if you trust where it came from; {after}"
            )
        return
    check_format(meta, path, kind, expected, version)


def moved_names(module: str, moved: dict[str, str]) -> Callable[[str], Any]:
    """
    A module-level ``__getattr__`` for names that moved: ``moved`` maps each old name to where it
    lives now (``"package.module:Qual.name"``, resolved with ``pkgutil.resolve_name`` on access),
    and each access warns with a ``DeprecationWarning``.

    :param module: the old module's name, for the messages
    """

    def __getattr__(name: str) -> Any:
        if name not in moved:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        warnings.warn(
            f"{module}.{name} moved to {moved[name].replace(':', '.')}; the old name goes in a later release",
            DeprecationWarning,
            stacklevel=2,
        )
        return pkgutil.resolve_name(moved[name])

    return __getattr__


#: ``import_class`` trusted a prefix of the name; resolve_class takes known classes only (or ``trust``)
__getattr__ = moved_names("sb3_hacl.io_utils", {"import_class": "sb3_hacl.save_util:resolve_class"})
