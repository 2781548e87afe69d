"""Render one tracking episode of TSMC+DOB as the GIF in the README (docs/figures/track.gif).

    python scripts/make_gif.py [--out docs/figures/track.gif] [--fps 6] [--size 360] [--seed 0]

The env renders itself (``render_mode="rgb_array"``); the frames are thinned to ``fps``, scaled down and written
with Pillow (a dependency of matplotlib), so no video extra is needed. For videos of any policy use
Gymnasium's ``RecordVideo`` with the ``video`` extra (``pip install "uwmanip-gym[video]"``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import uwmanip_gym  # noqa: F401  (registers the envs)
from baselines import TSMCDOB

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "track.gif"


def frames(seed: int, fps: float) -> list[np.ndarray]:
    """The rendered frames of one "paper" tracking episode of TSMC+DOB, ``fps`` frames per simulated second."""
    env = gym.make("UWManip-Track-v0", render_mode="rgb_array")
    policy = TSMCDOB.from_env(env)
    obs, _ = env.reset(seed=seed)
    every = max(1, round(1.0 / (fps * env.unwrapped.dt)))
    out, k = [env.render()], 0
    while True:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        k += 1
        if terminated or truncated or k % every == 0:
            out.append(env.render())
        if terminated or truncated:
            break
    env.close()
    return out


def write_gif(images: list[np.ndarray], path: Path, fps: float, size: int) -> None:
    """Scale to ``size`` pixels wide, quantise to one shared palette and write atomically."""
    pics = [Image.fromarray(a).resize((size, round(size * a.shape[0] / a.shape[1])), Image.LANCZOS)
            for a in images]
    strip = Image.new("RGB", (pics[0].width, pics[0].height * 4))   # one palette from frames across the episode
    for i, k in enumerate(np.linspace(0, len(pics) - 1, 4).astype(int)):
        strip.paste(pics[k], (0, i * pics[0].height))
    palette = strip.quantize(colors=128, method=Image.Quantize.MAXCOVERAGE)
    pics = [p.quantize(palette=palette, dither=Image.Dither.NONE) for p in pics]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pics[0].save(tmp, format="GIF", save_all=True, append_images=pics[1:], duration=round(1000 / fps), loop=0,
                 optimize=True)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="GIF to write (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=6.0, help="frames per simulated second (default: 6)")
    parser.add_argument("--size", type=int, default=360, help="width in pixels (default: 360)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    args = parser.parse_args(argv)
    if args.out.suffix.lower() != ".gif":
        parser.error(f"--out must name a .gif file, got {args.out}")
    if args.out.exists() and args.out.read_bytes()[:4] != b"GIF8":
        parser.error(f"{args.out} exists and is not a GIF: refusing to overwrite it")
    if not (0.5 <= args.fps <= 25 and 64 <= args.size <= 960 and args.seed >= 0):
        parser.error("need 0.5 <= --fps <= 25, 64 <= --size <= 960 and --seed >= 0")
    if not args.out.parent.is_dir():
        parser.error(f"folder {args.out.parent} does not exist")
    images = frames(args.seed, args.fps)
    write_gif(images, args.out, args.fps, args.size)
    print(f"wrote {args.out}: {len(images)} frames, {args.out.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
