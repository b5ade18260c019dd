"""
The CPU benchmark of Montezuma's Revenge: HACL+PPO against plain PPO, PPO with a count bonus on
HACL's cells, PPO with RND and random play over a fixed budget, recording the four key points of
the paper's Fig. 5 over training, as one JSON per run.

    python -m sb3_hacl_bench.montezuma run --method hacl --seed 0 --frames 1000000 --out DIR
    python -m sb3_hacl_bench.montezuma report DIR [DIR ...] --img docs/img
    python -m sb3_hacl_bench.montezuma study DIR/hacl/seed0.json --img study.png

Frames are agent steps (one ``env.step`` of ``ALE/MontezumaRevenge-v5``, i.e. 4 emulator frames);
every one is counted, HACL's graph seeding and RND's warm-up included, and no method takes hidden
steps (no no-op starts, no fire-on-reset, no step on life loss).

Methods:

- ``hacl``: preset ``montezuma``, PPO executor (:data:`~sb3_hacl.hacl.IMAGE_EXECUTOR_DEFAULTS`);
- ``ppo``: the same PPO on the executor's image without the subgoal (:class:`PlainExecutorView`);
- ``ppo-count``: that PPO with ``beta / sqrt(n(cell))`` over HACL's cells: room, x and y at the
  preset's ``delta``, and the key (:func:`~sb3_hacl.envs.montezuma.montezuma_position_with_key`);
- ``ppo-rnd``: that PPO with random network distillation on the frames (:class:`~sb3_hacl.exploration.RNDCallback`);
- ``random``: uniform random actions.

Runs are resumable (all but ``random``, which is cheap): with ``--checkpoint-every N`` a run
saves itself every ``N`` agent steps under ``DIR/<method>/seed<k>.ckpt/``, and the same command
run again after a kill continues from the last checkpoint. The model, HACL's whole run, the
count table, RND's networks and statistics and the curve so far are restored; the games that were
under way at the kill are lost, and the new piece starts new games. A checkpoint written with
other ``n_envs``, ``record_every`` or settings is refused (:func:`check_checkpoint_settings`).

The package, one module per job: :mod:`.methods` (the methods and their settings), :mod:`.curve`
(the key-point curve), :mod:`.checkpoint` (files and resumable checkpoints), :mod:`.run` (one run),
:mod:`.report` (the plot and table), :mod:`.cli` (the commands).
"""

from sb3_hacl_bench.montezuma.checkpoint import (
    CheckpointSettingsError,
    check_checkpoint_settings,
    checkpoint_dir,
    load_checkpoint,
    run_path,
)
from sb3_hacl_bench.montezuma.cli import main
from sb3_hacl_bench.montezuma.curve import WINDOW, KeyPointCurve
from sb3_hacl_bench.montezuma.methods import (
    ENV_ID,
    KEYED_POSITION,
    LABELS,
    METHODS,
    MONTEZUMA_SETTINGS,
    RUN_FORMAT,
    PlainExecutorView,
    make_ppo_env,
    method_params,
)
from sb3_hacl_bench.montezuma.report import (
    COLOURS,
    VARIANT_COLOURS,
    load_runs,
    method_spread,
    plot_runs,
    report_markdown,
    run_variant,
    variant_label,
)
from sb3_hacl_bench.montezuma.run import MontezumaRun, run_montezuma, save_checkpoint

__all__ = [
    "COLOURS",
    "ENV_ID",
    "KEYED_POSITION",
    "LABELS",
    "METHODS",
    "MONTEZUMA_SETTINGS",
    "RUN_FORMAT",
    "VARIANT_COLOURS",
    "WINDOW",
    "CheckpointSettingsError",
    "KeyPointCurve",
    "MontezumaRun",
    "PlainExecutorView",
    "check_checkpoint_settings",
    "checkpoint_dir",
    "load_checkpoint",
    "load_runs",
    "main",
    "make_ppo_env",
    "method_params",
    "method_spread",
    "plot_runs",
    "report_markdown",
    "run_montezuma",
    "run_path",
    "run_variant",
    "save_checkpoint",
    "variant_label",
]
