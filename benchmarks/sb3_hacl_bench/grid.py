"""
The benchmark grid: (task x method x seed) cells, resumable, run as Ray tasks or in-process.

Ray is the engine when it is installed: a local Ray started in this process by default, or an
existing cluster with ``address``. ``max_parallel`` caps how many cells run at once. Without
Ray (or with ``use_ray=False``) the cells run one after another in this process.

A local Ray started here runs its workers at the normal priority (niceness 0), like the cells run
in-process. Ray's own default is niceness 15: beside any other job on the machine its workers then
starve (importing torch took 42 s instead of 2 s beside two benchmark runs on 2 cores). Set
``RAY_worker_niceness`` yourself to choose another value; a cluster you started keeps its own.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Sequence
from typing import Any, Optional

from sb3_hacl_bench.cells import FLAT_METHODS, Cell, load_cell_result, nocl_source, run_cell
from sb3_hacl_bench.tasks import task_supports

# Ray's own spelling: the raylet that ray.init starts reads its workers' niceness from it
RAY_NICENESS = "RAY_worker_niceness"


def make_cells(
    tasks: Sequence[str],
    methods: Sequence[str],
    seeds: Sequence[int],
    hacl_budget: int,
    flat_budget: int,
    flat_seeds: Optional[Sequence[int]] = None,
    check_freq: int = 12_000,
    rule: str = "stays-solved",
    params: Sequence[tuple[str, Any]] = (),
) -> list[Cell]:
    """
    The grid's cells; the plain SB3 agents (``ppo``, ``a2c``, ``dqn``) get ``flat_budget`` and
    ``flat_seeds`` (default: ``seeds``), every other method ``hacl_budget`` and ``seeds``. A method
    that does not run on a task (HER on the chain) is left out of it. ``params`` go to the baselines.
    """
    cells = []
    for task, method in itertools.product(tasks, methods):
        if task_supports(task, method) is not None:
            continue
        flat = method in FLAT_METHODS
        for seed in flat_seeds if flat and flat_seeds is not None else seeds:
            budget = flat_budget if flat else hacl_budget
            cells.append(Cell(task, method, seed, budget, check_freq, rule=rule, params=tuple(params)))
    return cells


def pending_cells(cells: Sequence[Cell], out: str) -> list[Cell]:
    """Cells without a finished result (a crashed or interrupted cell left none, so it runs again)."""
    return [cell for cell in cells if load_cell_result(cell.path(out)) is None]


def _ready(cell: Cell, out: str, cells: Sequence[Cell]) -> bool:
    """HACL-NoCL takes HACL*'s graph: it waits until every ``hacl`` cell of its task has finished."""
    if cell.method != "hacl-nocl":
        return True
    sources = [c for c in cells if c.task == cell.task and c.method == "hacl"]
    finished = all(load_cell_result(c.path(out)) is not None for c in sources)
    return finished and nocl_source(out, cell.task) is not None


def run_grid(
    cells: Sequence[Cell],
    out: str,
    use_ray: Optional[bool] = None,
    address: Optional[str] = None,
    max_parallel: Optional[int] = None,
    on_result: Optional[Callable[[dict[str, Any]], None]] = None,
) -> list[dict[str, Any]]:
    """
    Run the cells that have no result yet under ``out``; HACL-NoCL cells wait until the ``hacl``
    cells of their task have finished (they take HACL*'s graph, see :func:`~sb3_hacl_bench.cells.nocl_source`).

    :param use_ray: ``None``: Ray if it is installed; ``True``: Ray (an error without it); ``False``: in-process
    :param address: an existing Ray cluster (``ray start --head`` prints it); ``None``: a local Ray
    :param max_parallel: most cells at once (default: Ray's CPU count)
    :return: the results of the cells run now
    """
    todo = pending_cells(cells, out)
    if use_ray is None:
        try:
            import ray  # noqa: F401
        except ImportError:
            use_ray = False
        else:
            use_ray = True
    if not use_ray:
        if address is not None:
            raise ValueError("address needs Ray: install the bench extra (pip install 'sb3-hacl[bench]')")
        return _run_sequential(todo, out, on_result, cells)
    return _run_ray(todo, out, address, max_parallel, on_result, cells)


def _run_sequential(todo: list[Cell], out: str, on_result, cells: Sequence[Cell]) -> list[dict[str, Any]]:
    results = []
    waiting = list(todo)
    while waiting:
        ready = [cell for cell in waiting if _ready(cell, out, cells)]
        if not ready:
            break  # NoCL cells whose task's HACL cells are not all in this grid's results
        for cell in ready:
            waiting.remove(cell)
            try:
                result = run_cell(cell, out)
            except Exception as error:  # one crashed cell must not end the grid; it reruns next time
                result = _failure(cell, error)
            results.append(result)
            if on_result is not None:
                on_result(result)
    return results


def _run_ray(
    todo: list[Cell], out: str, address: Optional[str], max_parallel: Optional[int], on_result, cells: Sequence[Cell]
) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise ValueError("use_ray=True needs Ray: install the bench extra (pip install 'sb3-hacl[bench]')") from None
    started_here = not ray.is_initialized()
    if started_here:
        start_ray(address)
    try:
        limit = max_parallel or max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote_run = ray.remote(num_cpus=1, max_retries=0)(run_cell)
        waiting, results = list(todo), []
        running: dict[Any, Cell] = {}
        while waiting or running:
            for cell in [c for c in waiting if _ready(c, out, cells)][: max(0, limit - len(running))]:
                waiting.remove(cell)
                running[remote_run.remote(cell, out)] = cell
            if not running:
                break  # only NoCL cells left, and no finished HACL run to give them a graph
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                cell = running.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as error:  # a crashed cell (or a lost worker): it reruns next time
                    result = _failure(cell, error)
                results.append(result)
                if on_result is not None:
                    on_result(result)
        return results
    finally:
        if started_here:
            ray.shutdown()


def start_ray(address: Optional[str] = None) -> None:
    """
    Start a local Ray in this process, or connect to a cluster.

    :param address: an existing cluster's address; ``None``: a new local Ray, even if an earlier
        ``ray start`` left its address behind, whose workers run at niceness 0 unless
        ``RAY_worker_niceness`` is set
    """
    import ray

    before = os.environ.get(RAY_NICENESS)
    if not address:
        os.environ.setdefault(RAY_NICENESS, "0")
    try:
        ray.init(address=address or "local", include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    finally:
        if before is None:
            os.environ.pop(RAY_NICENESS, None)


def _failure(cell: Cell, error: BaseException) -> dict[str, Any]:
    return {"cell": cell.name, "error": f"{type(error).__name__}: {error}"}
