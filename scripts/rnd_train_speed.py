"""
RND's training step on Montezuma-sized batches: the callback's ``_train`` (the predictor computes
only its ``update_proportion`` of each minibatch) against the masked form it replaced (the whole
minibatch through target and predictor, the dropped samples' errors multiplied by 0), alternating
in one process, one torch thread. The batch is what ``ppo-rnd`` trains on per rollout: 10 envs x
128 steps of one 80x80 frame, PPO's 4 epochs of 256.

    .venv/bin/python scripts/rnd_train_speed.py --repeats 3 --out docs/results/montezuma/rnd-train-speed.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch as th
from stable_baselines3.common.utils import get_system_info

from sb3_hacl.exploration import RNDCallback
from sb3_hacl.exploration.rnd import RNDNetworks
from sb3_hacl.io_utils import atomic_write_text


def _masked_train(rnd: RNDCallback, obs: th.Tensor, nxt: th.Tensor, returns: th.Tensor, n_epochs: int, batch: int) -> None:
    """The former step: every sample through target and predictor, the loss masked."""
    size = len(obs)
    for _ in range(n_epochs):
        order = th.randperm(size)
        for start in range(0, size, batch):
            index = order[start : start + batch]
            errors = rnd.networks.novelty(nxt[index])
            mask = (th.rand(len(index)) < rnd.update_proportion).float()
            predictor_loss = (errors * mask).sum() / mask.sum().clamp(min=1.0)
            value_loss = 0.5 * (rnd.networks.value(obs[index]) - returns[index]).pow(2).mean()
            rnd.optimizer.zero_grad()
            (predictor_loss + value_loss).backward()
            rnd.optimizer.step()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None)
    parser.add_argument("--note", default="", help="what else ran on the machine")
    args = parser.parse_args()
    th.set_num_threads(1)
    th.manual_seed(0)
    rnd = RNDCallback(n_epochs=4, batch_size=256)
    rnd.networks = RNDNetworks((1, 80, 80))
    rnd.optimizer = th.optim.Adam([*rnd.networks.predictor.parameters(), *rnd.networks.critic.parameters()], lr=1e-4)
    size = 10 * 128
    obs, nxt, returns = th.randn(size, 1, 80, 80), th.randn(size, 1, 80, 80), th.randn(size)
    times: dict[str, list[float]] = {"masked": [], "subset": []}
    for _ in range(args.repeats):
        start = time.perf_counter()
        _masked_train(rnd, obs, nxt, returns, 4, 256)
        times["masked"].append(time.perf_counter() - start)
        start = time.perf_counter()
        rnd._train(obs, nxt, returns)
        times["subset"].append(time.perf_counter() - start)
    ratios = [m / s for m, s in zip(times["masked"], times["subset"], strict=True)]
    result = {
        "seconds_per_rollout": times,
        "speedup_per_repeat": ratios,
        "speedup_median": float(np.median(ratios)),
        "batch": {"samples": size, "epochs": 4, "minibatch": 256, "update_proportion": rnd.update_proportion},
        "system": get_system_info(print_info=False)[0],
        "note": args.note,
        "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    print(json.dumps({k: result[k] for k in ("seconds_per_rollout", "speedup_median")}, indent=1))
    if args.out:
        atomic_write_text(args.out, json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
