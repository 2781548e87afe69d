"""Render the clip of each env id's page on the documentation site (docs/figures/envs/<env id>.gif).

    python scripts/env_clips.py                      # every registered env id
    python scripts/env_clips.py --env UWManip-Track-v0 [--policy TSMC+DOB] [--seed 0] [--fps 5] [--size 320]

One episode per id, as the env renders it (``render_mode="rgb_array"``), with a controller of
``baselines.CONTROLLERS`` (TSMC+DOB unless ``--policy`` says otherwise); an env the controller cannot be built for
(``from_env`` raises, e.g. another robot's env before its controllers exist) is shown under zero torque, and the
clip says so. The frames go through scripts/make_gif.py's writer. docs/figures/envs/clips.json records, per id,
the file, the policy, the seed and the frame count, which the site's env pages print under the clip
(docs/_ext/uwdocs/envpages.py); entries of ids no longer registered are removed, with their files. Rendering
takes about 0.2 s a frame, so the site does not render at build time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import uwmanip_gym  # noqa: F401  (registers the envs)
from uwmanip_gym import registry

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_gif import write_gif  # noqa: E402

FOLDER = Path(__file__).resolve().parents[1] / "docs" / "figures" / "envs"
MANIFEST = FOLDER / "clips.json"
ZERO = "zero torque"


def episode_frames(env_id: str, policy_name: str, seed: int, fps: float) -> tuple[list[np.ndarray], str]:
    """The frames of one episode of ``env_id``, ``fps`` per simulated second, and the policy that ran it."""
    from baselines import CONTROLLERS

    env = gym.make(env_id, render_mode="rgb_array")
    try:
        try:
            policy = CONTROLLERS[policy_name].from_env(env)
            shown = policy_name
        except Exception as exc:             # another robot's env: no controller for it yet
            print(f"{env_id}: {policy_name} cannot run on it ({type(exc).__name__}: {exc}); zero torque instead",
                  file=sys.stderr)
            policy, shown = None, ZERO
        obs, _ = env.reset(seed=seed)
        dt = getattr(env.unwrapped, "dt", 0.01)
        every = max(1, round(1.0 / (fps * dt)))
        frames, k = [env.render()], 0
        while True:
            if policy is None:
                action = np.zeros(env.action_space.shape, env.action_space.dtype)
            else:
                action, _ = policy.predict(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            k += 1
            if terminated or truncated or k % every == 0:
                frames.append(env.render())
            if terminated or truncated:
                break
    finally:
        env.close()
    return frames, shown


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="+", default=None, help="env ids (default: every registered id)")
    parser.add_argument("--policy", default="TSMC+DOB",
                        help="a controller of baselines.CONTROLLERS (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    parser.add_argument("--fps", type=float, default=5.0, help="frames per simulated second (default: 5)")
    parser.add_argument("--size", type=int, default=320, help="width in pixels (default: 320)")
    args = parser.parse_args(argv)
    ids = registry.env_ids()
    wanted = list(ids) if args.env is None else args.env
    unknown = [i for i in wanted if i not in ids]
    if unknown:
        parser.error(f"unknown env ids {unknown}; registered: {list(ids)}")
    if not (0.5 <= args.fps <= 25 and 64 <= args.size <= 960 and args.seed >= 0):
        parser.error("need 0.5 <= --fps <= 25, 64 <= --size <= 960 and --seed >= 0")
    FOLDER.mkdir(parents=True, exist_ok=True)
    manifest = json.loads(MANIFEST.read_text()) if MANIFEST.is_file() else {}
    for stale in [i for i in manifest if i not in ids]:
        (FOLDER / manifest.pop(stale)["file"]).unlink(missing_ok=True)
    failed = []
    for env_id in wanted:
        try:
            frames, shown = episode_frames(env_id, args.policy, args.seed, args.fps)
        except Exception as exc:             # e.g. an env that does not render: say which, go on with the others
            print(f"{env_id}: no clip ({type(exc).__name__}: {exc})", file=sys.stderr)
            failed.append(env_id)
            continue
        file = f"{env_id}.gif"
        write_gif(frames, FOLDER / file, args.fps, args.size)
        manifest[env_id] = {"file": file, "policy": shown, "seed": args.seed, "frames": len(frames),
                            "fps": args.fps, "size": args.size}
        print(f"wrote {FOLDER / file}: {len(frames)} frames, {(FOLDER / file).stat().st_size / 1e3:.0f} kB")
    tmp = MANIFEST.with_name(f".{MANIFEST.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(dict(sorted(manifest.items())), indent=1) + "\n")
    os.replace(tmp, MANIFEST)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
