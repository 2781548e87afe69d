"""Speed of the evaluation: the batched path against the raw vector env and against the per-episode path.

    python benchmarks/bench_eval.py             # about three minutes (the per-episode `uwmanip compare` is most)
    python benchmarks/bench_eval.py --quick     # no `uwmanip compare` runs
    python benchmarks/bench_eval.py --memory    # also the peak memory of `uwmanip compare --seeds 1000`
    python benchmarks/bench_eval.py --against bbb3a62   # also `uwmanip compare` of that revision, side by side

Measured side by side in one run, on the tracking task with the "paper" disturbances:
* the raw throughput of the native vector env with N = 30 sub-envs stepping zero actions over full episodes;
* ``evaluate`` of TSMC+DOB on the same 30 seeds, batched (one vector env, the controller called once per step on
  the batch, its arithmetic included) and per episode (``batched=False``, the single env, one episode at a time);
* ``uwmanip compare`` with its defaults (both tasks, 30 seeds, every controller and shipped agent, figures), as
  a whole command, batched and with ``--per-episode``;
* the robustness sweep of notebooks/03_robustness.ipynb on its former grid (4 groups x 6 scales x 10 seeds), both
  ways;
* with ``--memory``: the peak resident memory of ``uwmanip compare --seeds 1000`` (both tasks, no figures);
* with ``--against REV``: ``uwmanip compare`` with the defaults of git revision REV (checked out into a temporary
  worktree, run with this interpreter and its packages; its numba cache warmed by a first run), against this
  code's ``compare`` on the same policies, and per episode against this code's defaults.
Every rate is the best of a few repeats; the ratios are taken within the run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

import uwmanip_gym  # noqa: F401  (registers the envs)
from baselines import CONTROLLERS, TSMCDOB
from uwmanip_gym.evaluation import evaluate

ENV_ID = "UWManip-Track-v0"
SEEDS = list(range(30))


def raw_rate(n_seeds: int, repeats: int) -> float:
    """Env-steps/s of the vector env stepping zero actions through full episodes (reset included)."""
    venv = gym.make_vec(ENV_ID, num_envs=n_seeds, vectorization_mode="vector_entry_point")
    zeros = np.zeros((n_seeds, 3), dtype=np.float32)
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        venv.reset(seed=list(range(n_seeds)))
        steps = 0
        while True:
            _, _, term, trunc, _ = venv.step(zeros)
            steps += 1
            if np.all(term | trunc):
                break
        best = max(best, steps * n_seeds / (time.perf_counter() - t))
    venv.close()
    return best


def evaluate_rate(batched: bool | None, repeats: int) -> float:
    """Env-steps/s of evaluate() on TSMC+DOB over SEEDS (metrics included)."""
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        ev = evaluate({"TSMC+DOB": TSMCDOB.from_env}, ENV_ID, SEEDS, keep_traces=False, progress=False,
                      batched=batched)
        wall = time.perf_counter() - t
        steps = 700 * len(ev.episodes)                      # 7 s at 10 ms; TSMC+DOB never diverges here
        best = max(best, steps / wall)
    return best


_RUN = ("import resource, sys; from agents.cli import main; rc = main(sys.argv[1:]); "
        "print('peak_rss_kb', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)")


def command_seconds(args: list[str], source: str | None = None, stats: dict | None = None
                    ) -> tuple[float, float, float]:
    """Wall time of a `uwmanip` command in a fresh process, the evaluation time it reports, its peak RSS [MB];
    ``source``: run the code in that folder instead (first on the path); ``stats`` receives the episode count and
    the policies of the report."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    if source is not None:
        env["PYTHONPATH"] = source
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _RUN, *args], check=True, env=env, capture_output=True,
                         text=True, cwd=source).stdout
    wall = time.perf_counter() - t
    m = re.search(r"(\d+) episodes in ([0-9.]+) s", out)
    peak = re.search(r"peak_rss_kb (\d+)", out)
    if stats is not None and m:
        stats["episodes"] = int(m.group(1))
    return wall, float(m.group(2)) if m else float("nan"), int(peak.group(1)) / 1024 if peak else float("nan")


def compare_policies(out_dir: str) -> list[str]:
    """The policies a `uwmanip compare` run reported (its results.json)."""
    with open(os.path.join(out_dir, "results.json")) as f:
        return list(json.load(f)["settings"]["policies"])


def against_revision(rev: str, tmp: str, res: dict) -> None:
    """`uwmanip compare` (defaults) of git revision rev against this code on the same policies."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tree = os.path.join(tmp, "rev")
    subprocess.run(["git", "-C", root, "worktree", "add", "--detach", tree, rev], check=True, capture_output=True)
    try:
        old: dict = {}
        common = ["compare", "--no-progress", "--out"]
        command_seconds(common + [f"{tmp}/old0"], source=tree)                  # compiles its kernels once
        res["rev_wall"], res["rev_eval"], _ = command_seconds(common + [f"{tmp}/old"], source=tree, stats=old)
        policies = compare_policies(f"{tmp}/old")
        new: dict = {}
        res["same_wall"], res["same_eval"], _ = command_seconds(common + [f"{tmp}/new", "--policies", *policies],
                                                                stats=new)
        res["rev_episodes"], res["same_episodes"] = old.get("episodes"), new.get("episodes")
        print(f"\n| `uwmanip compare` at {rev} against this code, its policies ({', '.join(policies)}) | {rev} | "
              "this code | ratio |")
        print("|---|---|---|---|")
        print(f"| whole command, s ({res['rev_episodes']} vs {res['same_episodes']} episodes) | {res['rev_wall']:.1f} "
              f"| {res['same_wall']:.1f} | {res['rev_wall'] / res['same_wall']:.1f}x |")
        print(f"| evaluation it reports, s | {res['rev_eval']:.1f} | {res['same_eval']:.1f} | "
              f"{res['rev_eval'] / res['same_eval']:.1f}x |")
        if "compare_wall" in res and res.get("compare_episodes"):
            per_old = res["rev_wall"] / res["rev_episodes"]
            per_new = res["compare_wall"] / res["compare_episodes"]
            print(f"| whole command per episode, this code's defaults ({res['compare_episodes']} episodes), ms | "
                  f"{1e3 * per_old:.0f} | {1e3 * per_new:.0f} | {per_old / per_new:.1f}x |")
    finally:
        subprocess.run(["git", "-C", root, "worktree", "remove", "--force", tree], check=False, capture_output=True)


def robustness_seconds(batched: bool | None) -> float:
    """The sweep of the robustness notebook on its former grid (the controllers and the shipped Track agents)."""
    import dataclasses

    from agents import PRETRAINED, load_pretrained
    from agents.pretrained import display_name
    from uwmanip_gym import PROFILES

    paper = PROFILES["paper"]
    groups = {"ocean current": ("current_speed", "current_std", "current_vertical_std"),
              "parameter uncertainty": ("mass_uncertainty", "hydro_uncertainty", "payload_range",
                                        "payload_change_mass"),
              "sensor noise": ("q_noise_std", "qd_noise_std")}

    def scaled(group, k):
        full = paper.scaled(k)
        return full if group == "all" else dataclasses.replace(paper, **{f: getattr(full, f) for f in groups[group]})

    policies = {name: CONTROLLERS[name].from_env for name in ("PID", "SMC", "TSMC+DOB")}
    for (env_id, algo) in PRETRAINED:
        if env_id == ENV_ID:
            policies[display_name(algo)] = (lambda e, a=algo: load_pretrained(ENV_ID, a, env=e))
    t = time.perf_counter()
    for group in list(groups) + ["all"]:
        for k in (0.0, 1.0, 2.0, 3.0, 4.0, 6.0):
            evaluate(policies, ENV_ID, range(10), env_kwargs={"disturbance": scaled(group, k)}, keep_traces=False,
                     progress=False, batched=batched)
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="skip the `uwmanip compare` and notebook runs")
    parser.add_argument("--memory", action="store_true", help="also measure `uwmanip compare --seeds 1000`")
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    parser.add_argument("--against", default=None, metavar="REV",
                        help="also run `uwmanip compare` of this git revision side by side (e.g. bbb3a62)")
    args = parser.parse_args()
    repeats = 3
    evaluate_rate(None, 1)                                   # compile and warm up both paths once
    res: dict[str, float] = {"raw": raw_rate(len(SEEDS), repeats), "batched": evaluate_rate(None, repeats),
                             "per_episode": evaluate_rate(False, 2)}
    print(f"# uwmanip-gym evaluation speed ({ENV_ID}, 'paper' disturbances, TSMC+DOB on {len(SEEDS)} seeds; "
          f"{os.cpu_count()} cores)\n")
    print("| path | env-steps/s | of the raw vector env | against per-episode |")
    print("|---|---|---|---|")
    print(f"| raw vector env, N = {len(SEEDS)}, zero actions | {res['raw']:,.0f} | 100% | |")
    for key, label in (("batched", "evaluate, batched"), ("per_episode", "evaluate, per episode")):
        print(f"| {label} | {res[key]:,.0f} | {100 * res[key] / res['raw']:.0f}% | "
              f"{res[key] / res['per_episode']:.1f}x |")
    if not args.quick:
        with tempfile.TemporaryDirectory() as tmp:
            common = ["compare", "--no-progress", "--out"]
            counted: dict = {}
            res["compare_wall"], res["compare_eval"], _ = command_seconds(common + [f"{tmp}/a"], stats=counted)
            res["compare_episodes"] = counted.get("episodes")
            res["compare_per_episode_wall"], res["compare_per_episode_eval"], _ = command_seconds(
                common + [f"{tmp}/b", "--per-episode"])
            res["robustness_batched_s"] = robustness_seconds(None)
            res["robustness_per_episode_s"] = robustness_seconds(False)
            print("\n| `uwmanip compare` (defaults: both tasks, 30 seeds, all policies, figures) | batched | "
                  "--per-episode | ratio |")
            print("|---|---|---|---|")
            print(f"| whole command, s | {res['compare_wall']:.1f} | {res['compare_per_episode_wall']:.1f} | "
                  f"{res['compare_per_episode_wall'] / res['compare_wall']:.1f}x |")
            print(f"| evaluation it reports, s | {res['compare_eval']:.1f} | {res['compare_per_episode_eval']:.1f} | "
                  f"{res['compare_per_episode_eval'] / res['compare_eval']:.1f}x |")
            print(f"| robustness sweep of notebook 03 (former grid: 24 points x 10 seeds x 5 policies), s | "
                  f"{res['robustness_batched_s']:.1f} | {res['robustness_per_episode_s']:.1f} | "
                  f"{res['robustness_per_episode_s'] / res['robustness_batched_s']:.1f}x |")
            if args.memory:
                wall, _, peak = command_seconds(["compare", "--no-progress", "--no-figures", "--seeds", "1000",
                                                 "--out", f"{tmp}/c"])
                res["compare_1000_wall"], res["compare_1000_peak_mb"] = wall, peak
                print(f"\n`uwmanip compare --seeds 1000 --no-figures` (both tasks, all policies): "
                      f"{wall:.0f} s, peak resident memory {peak:,.0f} MB")
            if args.against:
                against_revision(args.against, tmp, res)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
