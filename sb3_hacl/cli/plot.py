"""
``sb3-hacl plot RUN_DIR``: the pictures of a finished (or checkpointed) run.

From the run folder of ``sb3-hacl train``, it writes into ``RUN_DIR/plots`` (or ``--out``):

- ``curves.png``: success rate, return, macro-states, target-set size, stage, and the target and
  subgoal success rates over frames (``metrics.csv``);
- ``targets.png``: the state graph, each target coloured by the executor's success rate there over
  the run (the target set's tallies, in ``agent.zip``);
- ``curriculum.png``: the curriculum's timeline, which targets were added when, and why.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from typing import Any, Optional

import numpy as np

from sb3_hacl.cli.run_folder import refuse_links
from sb3_hacl.plotting import plot_curriculum, plot_curves, plot_target_success

#: the pictures a run's plots are
PICTURES = ("curves.png", "targets.png", "curriculum.png")


def read_metrics(path: str) -> dict[str, np.ndarray]:
    """The columns of a ``metrics.csv`` (SB3's CSV logger) as float arrays, empty cells NaN.

    :raises ValueError: naming the file, if it is empty or not a CSV with a header
    """
    with open(path, newline="") as stream:
        rows = list(csv.reader(stream))
    if len(rows) < 2:
        raise ValueError(f"{path}: no metrics rows (the run logged nothing yet)")
    header, body = rows[0], rows[1:]
    columns: dict[str, list[float]] = {name: [] for name in header}
    for number, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}: line {number} has {len(row)} fields, the header {len(header)}")
        for name, cell in zip(header, row, strict=True):
            try:
                columns[name].append(float(cell) if cell != "" else math.nan)
            except ValueError:
                columns[name].append(math.nan)
    return {name: np.asarray(values, dtype=float) for name, values in columns.items()}


def _learner_of(run_dir: str, trust: bool) -> tuple[Any, dict[str, Any], str]:
    from sb3_hacl.agent import HierarchicalAgent

    agent = os.path.join(run_dir, "agent.zip")
    if os.path.exists(agent):
        learner, metadata = HierarchicalAgent.load_learner(agent, trust=trust)
        return learner, metadata, agent
    checkpoint = os.path.join(run_dir, "checkpoint.zip")
    if os.path.exists(checkpoint):
        from sb3_hacl.checkpoint import open_checkpoint

        _, members = open_checkpoint(checkpoint, trust)
        learner, metadata = HierarchicalAgent.load_learner(io.BytesIO(members["agent.zip"]), trust=trust)
        return learner, metadata, checkpoint
    raise ValueError(f"{run_dir}: holds neither agent.zip nor checkpoint.zip (is it an 'sb3-hacl train' folder?)")


def _background(metadata: dict[str, Any]) -> Optional[Any]:
    """The task's picture, where its env can be made from the saved id without importing anything."""
    env_id = metadata.get("env_id")
    if not isinstance(env_id, str) or ":" in env_id:
        return None
    try:
        from sb3_hacl.delta import task_background
        from sb3_hacl.envs import make_task_env

        return task_background(make_task_env(env_id, **(metadata.get("env_kwargs") or {})))
    except Exception:  # a picture is a nicety: an env that cannot be made here is drawn without one
        return None


def plot_run(run_dir: str, out: Optional[str] = None, trust: bool = False) -> list[str]:
    """
    Write a run's pictures (see the module) and return their paths.

    :param run_dir: the folder ``sb3-hacl train --out`` wrote
    :param out: where the PNGs go (default ``RUN_DIR/plots``)
    :param trust: as ``sb3-hacl evaluate --trust``, for agent files of format 1
    :raises ValueError: naming the folder or file that lacks what a picture needs
    """
    if not os.path.isdir(run_dir):
        raise ValueError(f"{run_dir}: no such run folder")
    refuse_links(run_dir)  # the plots folder, metrics.csv, agent.zip: never read or written through a link
    out = out or os.path.join(run_dir, "plots")
    os.makedirs(out, exist_ok=True)
    for picture in PICTURES:
        if os.path.islink(os.path.join(out, picture)):
            raise ValueError(f"{os.path.join(out, picture)} is a symbolic link; sb3-hacl does not write through links")
    name = os.path.basename(os.path.normpath(run_dir))
    written = []
    metrics = os.path.join(run_dir, "metrics.csv")
    if os.path.exists(metrics):
        path = os.path.join(out, "curves.png")
        plot_curves(read_metrics(metrics), path, title=f"{name}: learning curves")
        written.append(path)
    learner, metadata, source = _learner_of(run_dir, trust)
    graph, targets = learner.graph, learner.targets
    rates = targets.target_success_rates()
    path = os.path.join(out, "targets.png")
    tried = f"{len(rates)} of {len(targets)} targets attempted" if rates else "no attempts recorded in this file"
    plot_target_success(
        graph,
        rates,
        path,
        targets=targets.targets,
        background=_background(metadata),
        title=f"{name}: {graph.n_macros} macro-states, {len(targets)} targets; {tried}",
    )
    written.append(path)
    if targets.history:
        path = os.path.join(out, "curriculum.png")
        end = metadata.get("frames")
        title = f"{name}: curriculum ({len(targets.history)} stages; {os.path.basename(source)})"
        plot_curriculum(targets.history, path, title=title, end_frames=end if isinstance(end, int) else None)
        written.append(path)
    return written


def plot_command(args: Any) -> int:
    paths = plot_run(args.run_dir, args.out, trust=args.trust)
    print(json.dumps({"run": args.run_dir, "written": paths}, indent=1))
    return 0
