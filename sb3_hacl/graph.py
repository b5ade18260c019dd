"""The state graph of macro-states (Section 3.4.1, Algorithm 1)."""

from __future__ import annotations

import os
import warnings
import zipfile
from typing import Any, Optional

import numpy as np

from sb3_hacl.io_utils import DEFAULT_LIMITS, PathLike, atomic_write, read_npz
from sb3_hacl.validation import check_float, check_int

#: Upper bound on ``points x macros`` distances held in memory at once by :meth:`StateGraph.nearest`.
_CHUNK_ELEMENTS = 1 << 20


class StateGraph:
    """
    Macro-states (points in agent-position space) and the symmetric transitions between them.

    :meth:`update` is Algorithm 1 of the paper: a first pass adds a macro-state at every
    trajectory position farther than ``delta`` from all existing ones (in trajectory order, so
    indices are in discovery order), a second pass links the nearest macro-states of consecutive
    positions. The last ``clip_length`` positions of a trajectory are ignored by both passes
    (the paper's clip, for the dead transitions before a death).

    Distances are Euclidean. A position exactly ``delta`` away from a macro-state belongs to it
    (the paper adds a macro-state only when the distance is ``> delta``): for the mazes' diagonal
    neighbours pass ``delta=math.sqrt(2)``, not a rounded ``1.4142``. ``delta=0`` makes every
    distinct position its own macro-state. Ties in the nearest lookup go to the lower index.
    Self-transitions are not stored (the paper's edges have ``i != j``).

    :param delta: distance threshold for adding a macro-state (>= 0)
    :param clip_length: default number of trailing positions ignored by :meth:`update` (>= 0)
    :param max_macros: capacity (the paper's M); once reached, positions that would have made a
        new macro-state are assigned to the nearest existing one, with one warning
    """

    FORMAT = "sb3-hacl/state-graph"
    FORMAT_VERSION = 1

    def __init__(self, delta: float, clip_length: int = 0, max_macros: int = 1000) -> None:
        self.delta = check_float("delta", delta, minimum=0.0)
        self.clip_length = check_int("clip_length", clip_length, minimum=0)
        self.max_macros = check_int("max_macros", max_macros, minimum=1)
        self._dim: Optional[int] = None
        self._n = 0
        self._positions = np.empty((0, 0))
        self._adjacency = np.zeros((0, 0), dtype=bool)
        self._capacity_warned = False
        self._cache: dict[bytes, int] = {}
        self._cache_n = -1
        self._version = 0  # changes whenever a macro-state or an edge is added
        self._hops: dict[int, tuple[int, np.ndarray]] = {}
        self._steps: dict[int, tuple[int, dict[int, int]]] = {}  # destination -> (version, {macro: next macro})
        #: changes when :meth:`load_state_dict` replaces the content (a macro-state never moves otherwise)
        self.generation = 0

    # --- read access ---------------------------------------------------------------------------
    @property
    def n_macros(self) -> int:
        """Number of macro-states."""
        return self._n

    def __len__(self) -> int:
        return self._n

    @property
    def position_dim(self) -> Optional[int]:
        """Dimension of positions (``None`` until the first update)."""
        return self._dim

    @property
    def positions(self) -> np.ndarray:
        """Read-only ``(n_macros, dim)`` array of macro-state positions, in discovery order."""
        view = self._positions[: self._n]
        view.flags.writeable = False
        return view

    @property
    def adjacency(self) -> np.ndarray:
        """Read-only symmetric boolean ``(n_macros, n_macros)`` adjacency matrix."""
        view = self._adjacency[: self._n, : self._n]
        view.flags.writeable = False
        return view

    @property
    def capacity_reached(self) -> bool:
        """Whether the graph holds ``max_macros`` macro-states."""
        return self._n >= self.max_macros

    def edges(self) -> np.ndarray:
        """``(n_edges, 2)`` array of index pairs ``i < j``, sorted."""
        i, j = np.nonzero(np.triu(self.adjacency, k=1))
        return np.stack([i, j], axis=1).astype(np.int64)

    @property
    def n_edges(self) -> int:
        return int(np.count_nonzero(np.triu(self.adjacency, k=1)))

    def neighbours(self, index: int) -> np.ndarray:
        """Indices of the macro-states linked to ``index``."""
        if not 0 <= index < self._n:
            raise IndexError(f"macro-state index {index} out of range 0..{self._n - 1}")
        return np.flatnonzero(self._adjacency[index, : self._n])

    def hops_to(self, destination: int) -> np.ndarray:
        """
        Edge counts of the shortest paths from every macro-state to ``destination`` (breadth-first
        over the transitions; -1 where none leads there). Cached until the graph changes.
        """
        if not 0 <= destination < self._n:
            raise IndexError(f"macro-state index {destination} out of range 0..{self._n - 1}")
        cached = self._hops.get(destination)
        if cached is not None and cached[0] == self._version:
            return cached[1]
        adjacency = self._adjacency[: self._n, : self._n]
        hops = np.full(self._n, -1, dtype=np.int64)
        hops[destination] = 0
        frontier = np.zeros(self._n, dtype=bool)
        frontier[destination] = True
        distance = 0
        while frontier.any():
            distance += 1
            frontier = adjacency[frontier].any(axis=0) & (hops < 0)
            hops[frontier] = distance
        if len(self._hops) > 64:
            self._hops = {}
        self._hops[destination] = (self._version, hops)
        return hops

    def step_towards(self, current: int, destination: int) -> int:
        """
        The macro-state after ``current`` on a shortest path of transitions to ``destination``: among
        the neighbours one hop closer (:meth:`hops_to`), the nearest to ``current`` (the lowest index
        among equally near ones). Remembered per destination until the graph changes: a planner walks
        the same paths at every decision.

        :raises ValueError: if ``current`` is ``destination`` or no path joins them
        """
        cached = self._steps.get(destination)
        if cached is None or cached[0] != self._version:
            if len(self._steps) > 64:
                self._steps = {}
            cached = self._steps[destination] = (self._version, {})
        step = cached[1].get(current)
        if step is None:
            hops = self.hops_to(destination)
            if current == destination or hops[current] < 0:
                raise ValueError(f"no step from macro-state {current} towards {destination}")
            closer = np.flatnonzero(self.adjacency[current] & (hops == hops[current] - 1))
            offsets = self.positions[closer] - self.positions[current]
            step = cached[1][current] = int(closer[np.argmin(np.einsum("ij,ij->i", offsets, offsets))])
        return step

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Vectorised nearest macro-state lookup.

        :param points: ``(m, dim)`` positions (or one ``(dim,)`` position)
        :return: ``(indices, distances)``, each of shape ``(m,)`` (or scalars for one position)
        """
        if self._n == 0:
            raise ValueError("the state graph has no macro-states yet; update it with a trajectory first")
        array = np.asarray(points, dtype=float)
        single = array.ndim == 1
        array = self._check_points(array[None] if single else array, "points")
        indices, distances = self._nearest(array, self._positions[: self._n])
        if single:
            return indices[0], distances[0]
        return indices, distances

    def nearest_index(self, position: np.ndarray) -> int:
        """
        The nearest macro-state of one validated ``(dim,)`` position, or -1 for an empty graph.
        The per-step fast path of the wrappers (no checks, no chunking); ties go to the lower index.
        Answers are cached per position until a macro-state is added (existing ones never move),
        which makes revisited positions (grid cells, Atari pixels) nearly free.
        """
        if self._n == 0:
            return -1
        if self._cache_n != self._n or len(self._cache) > 100_000:
            self._cache, self._cache_n = {}, self._n
        key = position.tobytes()
        index = self._cache.get(key)
        if index is None:
            difference = self._positions[: self._n] - position
            index = int(np.argmin(np.einsum("ij,ij->i", difference, difference)))
            self._cache[key] = index
        return index

    def position_of(self, index: int) -> np.ndarray:
        """Position of one macro-state (a read-only view)."""
        view = self._positions[index]
        view.flags.writeable = False
        return view

    # --- Algorithm 1 ---------------------------------------------------------------------------
    def update(self, trajectory: np.ndarray, clip_length: Optional[int] = None) -> int:
        """
        Algorithm 1 (UpdateG) with the trajectory ``s_0 .. s_n``.

        :param trajectory: ``(n + 1, dim)`` positions in visiting order
        :param clip_length: trailing positions to ignore; defaults to ``self.clip_length``
        :return: the number of macro-states added
        """
        clip = self.clip_length if clip_length is None else clip_length
        check_int("clip_length", clip, minimum=0)
        points = self._check_points(np.asarray(trajectory, dtype=float), "trajectory")
        used = points[: max(len(points) - clip, 0)]
        if len(used) == 0:
            return 0
        added, nearest = self._add_macros(used)
        if len(used) > 1:
            indices = nearest  # without new macro-states, the first pass's nearest are the final ones
            if indices is None or added:
                indices = self._nearest(used, self._positions[: self._n])[0]
            src, dst = indices[:-1], indices[1:]
            moved = src != dst
            if added or not self._adjacency[src[moved], dst[moved]].all():
                self._version += 1
            self._adjacency[src[moved], dst[moved]] = True
            self._adjacency[dst[moved], src[moved]] = True
        elif added:
            self._version += 1
        return added

    def _add_macros(self, points: np.ndarray) -> tuple[int, Optional[np.ndarray]]:
        # A point within delta of an existing macro-state can never become one (adding macro-states
        # only lowers its minimum distance), so only the others need the sequential pass.
        nearest: Optional[np.ndarray] = None
        if self._n:
            nearest, dist = self._nearest(points, self._positions[: self._n])
            candidates = points[dist > self.delta]
        else:
            candidates = points
        start = self._n
        for point in candidates:
            if self._n > start:
                fresh = self._positions[start : self._n]
                if np.sqrt(np.min(np.sum((fresh - point) ** 2, axis=1))) <= self.delta:
                    continue
            if self._n >= self.max_macros:
                if not self._capacity_warned:
                    warnings.warn(
                        f"StateGraph reached max_macros={self.max_macros}; further new positions are "
                        "assigned to their nearest macro-state. Raise max_macros or delta.",
                        RuntimeWarning,
                        stacklevel=3,
                    )
                    self._capacity_warned = True
                break
            self._append(point)
        return self._n - start, nearest

    def _append(self, point: np.ndarray) -> None:
        if self._n == len(self._positions):
            capacity = min(max(2 * self._n, 16), self.max_macros)
            positions = np.zeros((capacity, point.shape[0]))
            positions[: self._n] = self._positions[: self._n]
            adjacency = np.zeros((capacity, capacity), dtype=bool)
            adjacency[: self._n, : self._n] = self._adjacency[: self._n, : self._n]
            self._positions, self._adjacency = positions, adjacency
        self._positions[self._n] = point
        self._n += 1

    @staticmethod
    def _nearest(points: np.ndarray, macros: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Differences, not the |a|^2 + |b|^2 - 2ab expansion: distances must be exact enough that
        # a diagonal maze step compares equal to sqrt(2).
        rows = max(1, _CHUNK_ELEMENTS // max(1, len(macros) * points.shape[1]))
        indices = np.empty(len(points), dtype=np.int64)
        distances = np.empty(len(points))
        for lo in range(0, len(points), rows):
            chunk = points[lo : lo + rows]
            squared = np.sum((chunk[:, None, :] - macros[None, :, :]) ** 2, axis=2)
            best = np.argmin(squared, axis=1)
            indices[lo : lo + rows] = best
            distances[lo : lo + rows] = np.sqrt(squared[np.arange(len(chunk)), best])
        return indices, distances

    def _check_points(self, points: np.ndarray, name: str) -> np.ndarray:
        if points.ndim != 2 or points.shape[1] == 0:
            raise ValueError(f"{name} must have shape (n, dim) with dim >= 1, got shape {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError(f"{name} contains NaN or infinite positions; positions must be finite")
        if self._dim is None:
            self._dim = points.shape[1]
            self._positions = np.zeros((0, self._dim))
        elif points.shape[1] != self._dim:
            raise ValueError(f"{name} has positions of dimension {points.shape[1]}, the graph has {self._dim}")
        return points

    # --- state, save and load --------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to rebuild the graph, as plain values and arrays (copies)."""
        return {
            "format": self.FORMAT,
            "format_version": self.FORMAT_VERSION,
            "delta": self.delta,
            "clip_length": self.clip_length,
            "max_macros": self.max_macros,
            "position_dim": -1 if self._dim is None else self._dim,
            "positions": self.positions.copy(),
            "edges": self.edges(),
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> StateGraph:
        """A graph rebuilt from :meth:`state_dict` (its delta, clip length and capacity included); validates everything."""
        return cls._validated(state)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """
        Replace this graph's content by :meth:`state_dict`'s (delta, clip length and capacity
        included); everything is checked before anything is set, and :attr:`generation` moves on
        (what caches macro-state positions by graph must look at it).

        :raises ValueError: naming what in ``state`` is invalid
        """
        loaded = self._validated(state)
        generation, version = self.generation + 1, self._version + 1
        self.__dict__.update(loaded.__dict__)
        self.generation, self._version = generation, version

    @classmethod
    def _validated(cls, state: dict[str, Any]) -> StateGraph:
        fmt = str(state.get("format", ""))
        if fmt != cls.FORMAT:
            raise ValueError(f"not an sb3-hacl state graph (format {fmt!r}, expected {cls.FORMAT!r})")
        version = int(state.get("format_version", -1))
        if version != cls.FORMAT_VERSION:
            raise ValueError(f"state graph format version {version} is not supported (expected {cls.FORMAT_VERSION})")
        delta = _saved_scalar(state, "delta", float)
        graph = cls(delta, _saved_scalar(state, "clip_length", int), _saved_scalar(state, "max_macros", int))
        raw_positions, raw_edges = np.asarray(state["positions"]), np.asarray(state["edges"])
        if raw_positions.size and raw_positions.dtype.kind not in "iuf":
            raise ValueError(f"state graph positions must be real numbers, got dtype {raw_positions.dtype}")
        if raw_edges.size and raw_edges.dtype.kind not in "iu":
            raise ValueError(f"state graph edges must be integers, got dtype {raw_edges.dtype}")
        positions = raw_positions.astype(float)
        edges = raw_edges.astype(np.int64).reshape(-1, 2)
        dim = _saved_scalar(state, "position_dim", int)
        if dim == -1:
            if len(positions) or len(edges):
                raise ValueError("state graph without a position dimension must be empty")
            return graph
        if positions.ndim != 2 or positions.shape[1] != dim or len(positions) > graph.max_macros:
            raise ValueError(f"state graph positions have shape {positions.shape}; expected (<= max_macros, {dim})")
        if not np.all(np.isfinite(positions)):
            raise ValueError("state graph positions contain NaN or infinite values")
        n = len(positions)
        if len(edges) and (edges.min() < 0 or edges.max() >= n or np.any(edges[:, 0] == edges[:, 1])):
            raise ValueError("state graph edges refer to missing macro-states or are self-loops")
        graph._dim = dim
        graph._positions = np.zeros((max(n, 1), dim))
        graph._positions[:n] = positions
        graph._adjacency = np.zeros((max(n, 1), max(n, 1)), dtype=bool)
        graph._adjacency[edges[:, 0], edges[:, 1]] = True
        graph._adjacency[edges[:, 1], edges[:, 0]] = True
        graph._n = n
        return graph

    def save(self, path: PathLike) -> None:
        """Write the graph to ``path`` (``.npz``) atomically: a temporary file, then a rename."""
        state = self.state_dict()
        state["format"] = np.array(state["format"])
        atomic_write(path, lambda stream: np.savez(stream, **state))

    @classmethod
    def load(cls, path: PathLike) -> StateGraph:
        """Load a graph written by :meth:`save`.

        :raises ValueError: if the file is truncated, corrupt, or not a state graph of this version
        """
        limit = DEFAULT_LIMITS.member_bytes
        try:
            with open(path, "rb") as stream:
                data = stream.read(limit + 1)
            if len(data) > limit:
                raise ValueError(f"it is over the {limit}-byte limit")
            state: dict[str, Any] = read_npz(data, os.fspath(path))  # every array's header checked before its data
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as error:
            if isinstance(error, FileNotFoundError):
                raise
            raise ValueError(f"{os.fspath(path)} is not a readable sb3-hacl state graph: {error}") from error
        missing = {
            "format",
            "format_version",
            "delta",
            "clip_length",
            "max_macros",
            "position_dim",
            "positions",
            "edges",
        } - set(state)
        if missing:
            raise ValueError(f"{os.fspath(path)} is not an sb3-hacl state graph (missing {sorted(missing)})")
        state["format"] = str(state["format"])
        try:
            return cls.from_state_dict(state)
        except (ValueError, TypeError) as error:
            raise ValueError(f"{os.fspath(path)}: {error}") from None

    def copy(self) -> StateGraph:
        return StateGraph.from_state_dict(self.state_dict())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StateGraph):
            return NotImplemented
        return (
            self.delta == other.delta
            and self.clip_length == other.clip_length
            and self.max_macros == other.max_macros
            and self._dim == other._dim
            and np.array_equal(self.positions, other.positions)
            and np.array_equal(self.adjacency, other.adjacency)
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"StateGraph(delta={self.delta}, n_macros={self._n}, n_edges={self.n_edges}, max_macros={self.max_macros})"


def _saved_scalar(state: dict[str, Any], key: str, kind: type) -> Any:
    """One number of a saved graph, of the right kind (a 0-d array of a ``.npz`` too), or a ``ValueError`` naming it."""
    value = np.asarray(state[key])
    if value.ndim != 0 or value.dtype.kind not in ("iu" if kind is int else "iuf"):
        raise ValueError(f"state graph {key} must be one {'integer' if kind is int else 'real number'}, got {state[key]!r}")
    return kind(value)
