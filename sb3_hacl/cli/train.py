"""What ``sb3-hacl train`` does: a run folder, its checkpoints, its resume and its summary."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, KVWriter, Logger, TensorBoardOutputFormat

from sb3_hacl.checkpoint import HACLCheckpointCallback
from sb3_hacl.cli.run_folder import FolderLocked, RunFolder, cut_metrics, new_run_id
from sb3_hacl.cli.smoke import SMOKE_EPISODES, SMOKE_VARIABLE, smoke_count, smoke_steps, smoke_task
from sb3_hacl.config import HACLConfig, ablation_overrides, apply_ablation
from sb3_hacl.delta import task_background
from sb3_hacl.envs.user_wrappers import parse_wrapper
from sb3_hacl.evaluation import SolvedCallback, evaluate_agent, is_solved
from sb3_hacl.hacl import HACL
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.plotting import plot_state_graph
from sb3_hacl.presets import AUTO_PRESET, get_preset


def parse_overrides(pairs: list[str]) -> dict[str, Any]:
    """``["key=value", ...]`` with JSON values (a bare word stays a string)."""
    overrides: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise SystemExit(f"sb3-hacl: --set expects KEY=VALUE, got {pair!r}")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    return overrides


TRAIN_ARGS_FILE = "train_args.json"
CHECKPOINT_FILE = "checkpoint.zip"


#: the flags a resumed run may change; the others are the run's own
RUNTIME_FLAGS = frozenset(
    {"timesteps", "threads", "vec_env", "checkpoint_freq", "no_progress_bar", "trust", "resume", "device", "tensorboard_log"}
)
#: what train_args.json does not keep
NOT_SAVED = ("given", "overwrite", "debug")


def train_command(args: argparse.Namespace) -> int:
    if args.resume and getattr(args, "overwrite", False):
        raise SystemExit("sb3-hacl: --resume and --overwrite exclude each other")
    if args.resume:
        changed = sorted(getattr(args, "given", set()) - RUNTIME_FLAGS)
        if changed:
            flags = ", ".join("--" + name.replace("_", "-") for name in changed)
            raise SystemExit(
                f"sb3-hacl: --resume {args.resume}: {flags} cannot change on resume (the run keeps its own); "
                "drop them, or start a new run in another --out"
            )
    out = args.resume or args.out or os.path.join("runs", f"{args.env.replace('/', '_')}-{args.algo}-{args.seed}")
    try:
        with RunFolder(out) as folder:
            if args.resume:
                args = _resumed_args(args)
            else:
                existing = folder.holds_a_run()
                if existing and not getattr(args, "overwrite", False):
                    if CHECKPOINT_FILE not in existing:
                        raise SystemExit(
                            f"sb3-hacl: --out {out} holds another run ({', '.join(existing)}) that has no "
                            f"{CHECKPOINT_FILE}, so it cannot be resumed; pass --overwrite to replace it"
                        )
                    raise SystemExit(
                        f"sb3-hacl: --out {out} holds another run ({', '.join(existing)}); "
                        f"pass --resume {out} to continue it, or --overwrite to replace it"
                    )
                folder.clear()
            return _train(args, out)
    except FolderLocked as error:
        raise SystemExit(f"sb3-hacl: {error}") from None


def _train(args: argparse.Namespace, out: str) -> int:
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    preset = args.preset or AUTO_PRESET
    config = _config_of(args)
    checkpoint = os.path.join(out, CHECKPOINT_FILE)
    solved_state: dict[str, Any] = {}
    if args.resume:
        agent, extra = _resume(args, checkpoint)
        solved_state = extra.get("solved", {})
        learner = agent.learner
        print(
            f"resumed from {checkpoint} at {agent.frames} frames: {learner.graph.n_macros} macro-states, "
            f"targets {learner.targets.targets}, stage {learner.targets.stage}, state {learner.fingerprint()}"
        )
        cut_metrics(out, int(agent.model.num_timesteps))
    else:
        agent = HACL(
            args.env,
            algo=args.algo,
            config=config,
            n_envs=args.n_envs,
            vec_env=args.vec_env,
            seed=args.seed,
            algo_kwargs=getattr(args, "algo_kwargs", None) or None,
            env_kwargs=getattr(args, "env_kwargs", None) or None,
            env_wrappers=[parse_wrapper(text) for text in getattr(args, "wrapper", [])],
            tensorboard_log=getattr(args, "tensorboard_log", None),
            device=getattr(args, "device", "auto"),
        )
        if agent.auto is not None:
            print(agent.auto.describe())
        args.run_id = new_run_id()
        saved = {key: value for key, value in vars(args).items() if key not in NOT_SAVED}
        atomic_write_text(os.path.join(out, TRAIN_ARGS_FILE), json.dumps(saved, indent=1) + "\n")
        _seed_within_budget(agent, args.timesteps)
    formats: list[KVWriter] = [CSVOutputFormat(os.path.join(out, "metrics.csv")), HumanOutputFormat(sys.stdout)]
    tensorboard = agent.init_args.get("tensorboard_log")
    if tensorboard:  # the logger set here replaces SB3's, so its TensorBoard writer is added by hand
        run_name = f"{os.path.basename(os.path.normpath(out))}_{getattr(args, 'run_id', None) or 'run'}"
        formats.append(TensorBoardOutputFormat(os.path.join(tensorboard, run_name)))
    agent.model.set_logger(Logger(out, formats))
    solved = SolvedCallback(
        agent.callback,
        agent.make_task(),
        check_freq=args.check_freq,
        stop_on_solve=args.stop_on_solve,
        rule=getattr(args, "rule", "stays-solved"),
    )
    solved.load_state_dict(solved_state)
    callbacks: list[BaseCallback] = [solved]
    run_id = getattr(args, "run_id", None)
    if args.checkpoint_freq:
        callbacks.append(
            HACLCheckpointCallback(
                agent, checkpoint, args.checkpoint_freq, extra=lambda: {"solved": solved.state_dict(), "run_id": run_id}
            )
        )
    start = time.time()
    total = args.timesteps
    smoke = smoke_steps()
    if smoke is not None and agent.frames + smoke < total:
        total = agent.frames + smoke
        print(f"{SMOKE_VARIABLE}: a smoke run, training to {total} frames instead of --timesteps {args.timesteps}")
    agent.learn(total, callback=CallbackList(callbacks), progress_bar=not args.no_progress_bar)
    wall = time.time() - start
    agent.save(os.path.join(out, "agent.zip"))
    graph = agent.learner.graph
    background = task_background(agent.make_task())
    plot_state_graph(
        graph,
        os.path.join(out, "graph.png"),
        targets=agent.learner.targets.targets,
        background=background,
        title=f"{args.env}: {graph.n_macros} macro-states, {len(agent.learner.targets)} targets after {agent.frames} frames",
    )
    policy = agent.policy()
    make_task = smoke_task(agent.make_task)
    result = is_solved(policy, make_task())
    episodes = smoke_count(args.eval_episodes, SMOKE_EPISODES, "evaluation episodes")
    evaluation = evaluate_agent(policy, make_task, episodes=episodes, seed=args.seed)
    summary = {
        "env": args.env,
        "algo": args.algo,
        "seed": args.seed,
        "preset": preset,
        "ablation": args.ablation,
        "config": agent.config.to_dict(),
        "auto": agent.auto_record,
        "frames": agent.frames,
        "seed_frames": agent.learner.seed_frames,
        "wall_seconds": round(wall, 1),
        "rule": solved_rule(solved),
        "solved_at_frames": solved.solved_at,
        "first_optimal_frames": solved.first_optimal,
        "lost_solves": solved.lost,
        "optimal_at_end": None if result is None else result.optimal,
        "curriculum": [record.__dict__ for record in agent.learner.targets.history],
        "evaluation": evaluation,
    }
    atomic_write_text(os.path.join(out, "summary.json"), json.dumps(summary, indent=1, default=float) + "\n")
    agent.close()
    print(
        f"frames {agent.frames} ({agent.learner.seed_frames} seeding), {wall:.0f} s; "
        f"optimal: {summary['optimal_at_end']} (solved at {solved.solved_at} frames by the {summary['rule']} rule, "
        f"first optimal at {solved.first_optimal}); "
        f"success rate {evaluation['success_rate']:.2f}, return {evaluation['mean_return']:.3f}; saved to {out}/"
    )
    return 0


def _resume(args: argparse.Namespace, checkpoint: str) -> tuple[HACL, dict[str, Any]]:
    """The checkpointed run, checked against ``train_args.json``: same run id, same task, a budget left."""
    overrides: dict[str, Any] = {"vec_env": args.vec_env}
    for flag in ("device", "tensorboard_log"):  # given again now: the user's word, not the file's
        if flag in getattr(args, "given", set()):
            overrides[flag] = getattr(args, flag)
    agent, extra = HACL.load_checkpoint(checkpoint, trust=args.trust, **overrides)
    try:
        expected, found = getattr(args, "run_id", None), extra.get("run_id")
        if expected != found:
            raise SystemExit(
                f"sb3-hacl: --resume {args.out}: {TRAIN_ARGS_FILE} belongs to run {expected}, "
                f"{CHECKPOINT_FILE} to run {found}: they come from different runs; resume neither, start anew"
            )
        differing = _config_differences(agent.config, args)
        if differing:
            raise SystemExit(
                f"sb3-hacl: --resume {args.out}: {TRAIN_ARGS_FILE}'s preset and --set give {differing}, "
                f"but {CHECKPOINT_FILE}'s run has {_config_values(agent.config, differing)}; "
                f"{TRAIN_ARGS_FILE} was edited (or the preset changed since the run began): put it back, or start a new run"
            )
        saved = agent.init_args
        for name in ("env", "algo", "seed", "n_envs"):
            if saved.get(name) != getattr(args, name):
                raise SystemExit(
                    f"sb3-hacl: --resume {args.out}: {CHECKPOINT_FILE} is a run with {name}={saved.get(name)!r}, "
                    f"{TRAIN_ARGS_FILE} says {getattr(args, name)!r}"
                )
        if args.timesteps <= agent.frames:
            if "timesteps" in getattr(args, "given", set()):
                raise SystemExit(
                    f"sb3-hacl: --resume {args.out}: the run has done {agent.frames} frames, and --timesteps "
                    f"{args.timesteps} is not more; pass a larger --timesteps to train on"
                )
            if os.path.exists(os.path.join(args.out, "summary.json")):
                raise SystemExit(
                    f"sb3-hacl: --resume {args.out}: the run is finished ({agent.frames} frames of its "
                    f"--timesteps {args.timesteps}, summary.json written); pass a larger --timesteps to train on"
                )
            # killed after its last checkpoint but before its agent and summary: finish it
            print(f"the run had trained to its budget ({agent.frames} frames); saving and evaluating it")
    except BaseException:
        agent.close()
        raise
    return agent, extra


def _config_differences(config: Any, args: argparse.Namespace) -> dict[str, Any]:
    """
    The fields where the config ``train_args.json`` describes (preset, --set, ablation) differs
    from ``config``; under ``auto``, the fields the user set (the others were chosen from the env).
    """
    described = _config_of(args)
    fields = (
        {key: value for key, value in described.items() if key != "preset"}
        if isinstance(described, dict)
        else described.to_dict()
    )
    actual = config.to_dict()
    return {key: value for key, value in fields.items() if actual.get(key) != value}


def _config_values(config: Any, fields: dict[str, Any]) -> dict[str, Any]:
    actual = config.to_dict()
    return {key: actual.get(key) for key in fields}


def _config_of(args: argparse.Namespace) -> Any:
    """
    The HACL config the arguments describe: the preset (``auto`` by default), ``--set``,
    ``--ablation``; under ``auto`` the dict ``{"preset": "auto", field: value}`` of the fields set,
    which ``HACL`` completes from the env.
    """
    preset = args.preset or AUTO_PRESET
    overrides = parse_overrides(args.set)
    if preset == AUTO_PRESET:
        fields = {**overrides, **ablation_overrides(args.ablation)}
        HACLConfig._check_known(fields)
        return {"preset": AUTO_PRESET, **fields}
    return apply_ablation(get_preset(preset).replace(**overrides), args.ablation)


def _seed_within_budget(agent: HACL, timesteps: int) -> None:
    """Seed the graph now; refuse a budget the seeding uses up (it would save an untrained agent)."""
    agent.seed_graph()
    if agent.frames >= timesteps:
        seeding = agent.frames
        agent.close()
        raise SystemExit(
            f"sb3-hacl: --timesteps {timesteps} is used up by the graph seeding alone ({seeding} frames, "
            f"seed_episodes={agent.config.seed_episodes}); pass a larger --timesteps, or fewer walks "
            "with --set seed_episodes=N"
        )


def solved_rule(solved: SolvedCallback) -> str:
    return "stays-solved" if solved.stays_solved else "first-optimal"


def _resumed_args(args: argparse.Namespace) -> argparse.Namespace:
    """The interrupted run's arguments; ``--timesteps`` and the runtime options may change."""
    folder = args.resume
    path = os.path.join(folder, TRAIN_ARGS_FILE)
    if not os.path.exists(path) or not os.path.exists(os.path.join(folder, CHECKPOINT_FILE)):
        raise SystemExit(f"sb3-hacl: --resume {folder}: no {TRAIN_ARGS_FILE} and {CHECKPOINT_FILE} there")
    saved = _read_train_args(path)
    for runtime in ("timesteps", "threads", "vec_env", "checkpoint_freq"):
        if getattr(args, runtime) is not None:
            saved[runtime] = getattr(args, runtime)
    for runtime in ("device", "tensorboard_log"):  # given again now: this command's value, not the file's
        if runtime in getattr(args, "given", set()):
            saved[runtime] = getattr(args, runtime)
    saved["no_progress_bar"] = saved.get("no_progress_bar", False) or args.no_progress_bar
    saved.update(out=folder, resume=folder, trust=args.trust, given=getattr(args, "given", set()))
    return argparse.Namespace(**saved)


#: what train_args.json must hold, and of which type (the other keys are optional)
_TRAIN_ARGS_TYPES: dict[str, tuple[type, ...]] = {
    "env": (str,),
    "algo": (str,),
    "seed": (int,),
    "n_envs": (int,),
    "timesteps": (int,),
    "set": (list,),
    "ablation": (str,),
    "preset": (str, type(None)),
    "check_freq": (int,),
    "eval_episodes": (int,),
    "stop_on_solve": (bool,),
}


def _read_train_args(path: str) -> dict[str, Any]:
    """``train_args.json``, checked: a JSON object with the run's arguments, each of its type."""
    from sb3_hacl.io_utils import loads_json

    with open(path, "rb") as stream:
        data = stream.read(1 << 20)
    saved = loads_json(data, path)
    if not isinstance(saved, dict):
        raise ValueError(f"{path} must be a JSON object of the run's arguments, got {type(saved).__name__}")
    for key, kinds in _TRAIN_ARGS_TYPES.items():
        if key not in saved:
            raise ValueError(f"{path} lacks {key!r}: it is not a whole {TRAIN_ARGS_FILE}; start a new run")
        value = saved[key]
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            raise ValueError(f"{path}: {key} must be a {' or '.join(kind.__name__ for kind in kinds)}, got {value!r}")
    unknown = sorted(set(saved) - _train_flags() - {"run_id"})
    if unknown:
        raise ValueError(f"{path} has unknown entries {unknown}")
    return saved


def _train_flags() -> frozenset[str]:
    """The names ``train_args.json`` may hold: the train command's options."""
    from sb3_hacl.cli import build_parser

    parser = build_parser()
    sub = next(action for action in parser._actions if isinstance(action, argparse._SubParsersAction)).choices["train"]
    return frozenset(action.dest for action in sub._actions if action.dest != "help") | {"command", "debug"}
