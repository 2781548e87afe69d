"""Where PPO's training time goes: collecting rollouts against updating the networks, beside the raw simulator.

    python benchmarks/bench_learner.py [--timesteps 131072] [--configs all]

For each PPO learner configuration (arms x rollout length, mini-batch, epochs; the plain agents' recipe of
agents/hyperparams/ppo.yml otherwise), one training run on the tracking task on one torch and one numba thread
(as a sweep trial runs): the training steps per second, and the share of the wall time spent in SB3's
``collect_rollouts`` (the env, the wrappers, the policy's forward passes) and in ``train`` (the gradient updates),
measured by timing those two methods. Beside it the native vector env with as many arms stepping zero actions:
how far the learner is from the simulator's speed. One run per configuration, ratios within the run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

CONFIGS = {
    "16x256 b512 e10": dict(n_envs=16, n_steps=256, batch_size=512, n_epochs=10),
    "16x256 b512 e3": dict(n_envs=16, n_steps=256, batch_size=512, n_epochs=3),
    "64x64 b1024 e5": dict(n_envs=64, n_steps=64, batch_size=1024, n_epochs=5),
    "64x64 b4096 e10": dict(n_envs=64, n_steps=64, batch_size=4096, n_epochs=10),
}
ENV_ID = "UWManip-Track-v0"


def raw_rate(n: int, steps: int = 2000) -> float:
    from uwmanip_gym.envs import UWManipVectorEnv

    venv = UWManipVectorEnv(n)
    venv.reset(seed=0)
    zeros = np.zeros((n, 3))
    venv.step(zeros)
    t = time.perf_counter()
    for _ in range(steps):
        venv.step(zeros)
    return n * steps / (time.perf_counter() - t)


def timed_training(config: dict, timesteps: int) -> dict[str, float]:
    import yaml
    from stable_baselines3 import PPO

    from agents.config import HYPERPARAMS_DIR
    from agents.train import train

    spent = {"collect_rollouts": 0.0, "train": 0.0}
    originals = {name: getattr(PPO, name) for name in spent}

    def timer(name):
        def wrapped(self, *args, **kwargs):
            t = time.perf_counter()
            try:
                return originals[name](self, *args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - t
        return wrapped

    entry = yaml.safe_load((HYPERPARAMS_DIR / "ppo.yml").read_text())[ENV_ID]
    entry.update(config)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "ppo.yml")
        with open(path, "w") as f:
            yaml.safe_dump({ENV_ID: entry}, f)
        for name in spent:
            setattr(PPO, name, timer(name))
        try:
            t = time.perf_counter()
            train("ppo", ENV_ID, timesteps=timesteps, hyperparams=path, runs_dir=tmp, progress=False,
                  eval_every=10 ** 12, eval_seeds=[900], command="bench_learner")
            wall = time.perf_counter() - t
        finally:
            for name, fn in originals.items():
                setattr(PPO, name, fn)
    return {"wall": wall, **spent}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timesteps", type=int, default=131072)
    parser.add_argument("--configs", nargs="*", default=list(CONFIGS), choices=list(CONFIGS))
    args = parser.parse_args()
    import numba
    import torch

    torch.set_num_threads(1)
    numba.set_num_threads(1)
    print(f"# PPO learner against the simulator ({ENV_ID}, {args.timesteps} steps per run, 1 thread)\n")
    print("| configuration | training steps/s | in collect_rollouts | in train (updates) | raw env, same arms, "
          "steps/s | learner / raw env |")
    print("|---|---|---|---|---|---|")
    for name in args.configs:
        cfg = CONFIGS[name]
        r = timed_training(cfg, args.timesteps)
        learn = r["collect_rollouts"] + r["train"]
        rate = args.timesteps / learn
        raw = raw_rate(cfg["n_envs"])
        print(f"| {name} | {rate:,.0f} | {100 * r['collect_rollouts'] / learn:.0f}% | {100 * r['train'] / learn:.0f}% "
              f"| {raw:,.0f} | {100 * rate / raw:.1f}% |")


if __name__ == "__main__":
    main()
