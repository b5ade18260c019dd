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
import tempfile
import zipfile
import zlib
from collections.abc import Callable
from typing import IO, Any, NamedTuple, Optional, Union

import numpy as np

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


#: one mebibyte, one gibibyte
MiB, GiB = 2**20, 2**30


class ReadLimits(NamedTuple):
    """
    The most a load reads from a file, checked before the bytes are read: a member's size is
    read from the zip directory and confirmed by reading at most one byte past the limit, an
    array's shape and dtype from its ``.npy`` header. A member a load does not need is never read.
    The defaults hold every file this package writes for the paper's tasks with a wide margin;
    raise them (``limits=ReadLimits(member_bytes=...)``) only for files you trust.

    :param json_bytes: a JSON member (``hacl.json``, ``executor.json``, ``checkpoint.json``, ...)
    :param member_bytes: any other member: an agent's tables and weights, a checkpoint's
        ``agent.zip`` (a checkpoint's ``replay_buffer.npz`` is held to the size of the executor's own
        buffer instead, which the run allocated already)
    :param json_depth: how deeply a JSON member may nest
    """

    json_bytes: int = 32 * MiB
    member_bytes: int = 512 * MiB
    json_depth: int = 64

    def for_member(self, name: str) -> int:
        """The byte limit of the member ``name``."""
        return self.json_bytes if name.endswith(".json") else self.member_bytes


DEFAULT_LIMITS = ReadLimits()


def loads_json(data: bytes, where: str, depth: int = DEFAULT_LIMITS.json_depth) -> Any:
    """
    ``json.loads`` that refuses a document nested deeper than ``depth`` (levels of arrays and objects),
    so that the decoders that walk it never recurse further.

    :param where: the file or member, for the error
    :raises ValueError: naming ``where``
    """
    try:
        text = data.decode("utf-8") if isinstance(data, (bytes, bytearray)) else str(data)
    except UnicodeDecodeError as error:
        raise ValueError(f"{where} is not UTF-8 text: {error}") from None
    try:
        value = json.loads(text)
    except RecursionError:  # the C parser stops at Python's recursion limit
        raise ValueError(f"{where} nests deeper than {depth} levels") from None
    except ValueError as error:  # JSONDecodeError is a ValueError
        raise ValueError(f"{where} is not valid JSON: {error}") from None
    level, deepest = [value], 0
    while any(isinstance(node, (dict, list)) for node in level):  # breadth first: the check does not recurse
        deepest += 1
        if deepest > depth:
            raise ValueError(f"{where} nests deeper than {depth} levels")
        level = [item for node in level for item in _children(node)]
    return value


def _children(node: Any) -> Any:
    if isinstance(node, dict):
        return node.values()
    return node if isinstance(node, list) else ()


def read_member(archive: zipfile.ZipFile, name: str, limit: int, where: str) -> bytes:
    """
    The bytes of one zip member, refused if its recorded size, or the bytes it actually
    inflates to, exceed ``limit`` (at most ``limit + 1`` bytes are ever read).

    :param where: the file, for the error
    :raises ValueError: naming ``where`` and the member
    """
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise ValueError(f"{where}: member {name} is {info.file_size} bytes, over the {limit}-byte limit")
    with archive.open(info) as stream:
        data = stream.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{where}: member {name} inflates to more than its {limit}-byte limit")
    return data


class ArchiveMembers(dict[str, bytes]):
    """The members :func:`read_archive` read, by name; :attr:`names` lists every member the file has."""

    names: frozenset[str] = frozenset()


def read_archive(
    path: Union[PathLike, IO[bytes], io.IOBase],
    kind: str,
    meta_name: str,
    required: tuple[str, ...],
    optional: Union[tuple[str, ...], Callable[[Any], tuple[str, ...]]] = (),
    limits: ReadLimits = DEFAULT_LIMITS,
) -> tuple[dict[str, Any], ArchiveMembers]:
    """
    Read one of our zip files: its JSON metadata and the bytes of the other members it needs,
    each within ``limits``; no other member is read.

    :param path: the file (or a binary stream)
    :param kind: what it is, for the errors ("policy", "checkpoint")
    :param meta_name: the JSON member
    :param required: the other members it must have
    :param optional: members read when present, or a function of the metadata that names them
    :param limits: the most bytes each member may hold
    :raises FileNotFoundError: if it does not exist
    :raises ValueError: if it is truncated, corrupt, foreign, oversized, or lacks a member
    """
    where = os.fspath(path) if isinstance(path, (str, os.PathLike)) else f"the {kind} stream"
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            missing = {meta_name, *required} - names
            if missing:
                raise ValueError(f"missing {sorted(missing)}")
            header = read_member(archive, meta_name, limits.for_member(meta_name), where)
            meta = loads_json(header, meta_name, limits.json_depth)
            wanted = optional(meta) if callable(optional) else optional
            members = ArchiveMembers()
            for name in (*required, *wanted):
                if name in names:
                    members[name] = read_member(archive, name, limits.for_member(name), where)
            members.names = frozenset(names)
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, ValueError, KeyError, OSError, EOFError, zlib.error) as error:
        if isinstance(error, ValueError) and str(error).startswith(where):
            raise ValueError(str(error)) from None
        raise ValueError(f"{where} is not a readable sb3-hacl {kind}: {error}") from error
    return meta, members


def _npy_header(stream: IO[bytes], key: str, where: str) -> tuple[tuple[int, ...], np.dtype]:
    """The shape and dtype an ``.npy`` stream's header declares: numbers, booleans or text, never objects."""
    try:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
        else:
            raise ValueError(f"npy format version {version}")
    except (ValueError, SyntaxError, TypeError, EOFError) as error:
        raise ValueError(f"{where}: array {key!r} has no readable header: {error}") from None
    if dtype.hasobject or dtype.kind not in "biufcUS":
        raise ValueError(f"{where}: array {key!r} has dtype {dtype}, not numbers or text")
    return tuple(int(n) for n in shape), dtype


#: checks an array's declared shape and dtype: returns what is wrong, or ``None``
ArrayCheck = Callable[[str, tuple[int, ...], np.dtype], Optional[str]]


def read_npz(data: bytes, where: str, check: Optional[ArrayCheck] = None) -> dict[str, np.ndarray]:
    """
    The arrays of an ``.npz`` held in ``data``, each checked from its header before its data is
    read: numbers only (no pickled objects), exactly as many bytes as the member holds, and
    ``check(name, shape, dtype)`` when given.

    :param where: the file and member, for the errors
    :raises ValueError: naming ``where`` and the array
    """
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            for info in archive.infolist():
                key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                with archive.open(info) as stream:
                    shape, dtype = _npy_header(stream, key, where)
                    declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
                    if declared != info.file_size - stream.tell():
                        raise ValueError(
                            f"{where}: array {key!r} declares {shape} {dtype}, which its {info.file_size} bytes do not hold"
                        )
                    problem = check(key, shape, dtype) if check is not None else None
                    if problem is not None:
                        raise ValueError(f"{where}: array {key!r} is {shape} {dtype}: {problem}")
                with archive.open(info) as stream:
                    arrays[key] = np.lib.format.read_array(stream, allow_pickle=False)
    except (zipfile.BadZipFile, OSError, EOFError, KeyError, zlib.error) as error:
        raise ValueError(f"{where} is not readable: {error}") from None
    return arrays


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
