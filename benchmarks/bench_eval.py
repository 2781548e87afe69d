"""Speed of the evaluation: the batched path against the raw vector env and against the per-episode path.

    python benchmarks/bench_eval.py             # about three minutes (the per-episode paths are most of it)
    python benchmarks/bench_eval.py --quick     # no `uwmanip compare` runs
    python benchmarks/bench_eval.py --memory    # also the peak memory of `uwmanip compare --seeds 1000`
    python benchmarks/bench_eval.py --against bbb3a62   # also that revision side by side (about 5 more minutes)

Measured side by side in one run, on the tracking task with the "paper" disturbances:
* the raw throughput of the native vector env with N = 30 sub-envs stepping zero actions over full episodes;
* ``evaluate`` of TSMC+DOB on the same 30 seeds, batched (one vector env, the controller called once per step on
  the batch, its arithmetic included) and per episode (``batched=False``, the single env, one episode at a time);
* ``uwmanip compare`` with its defaults (both tasks, 30 seeds, every controller and shipped agent, figures), as
  a whole command, batched and with ``--per-episode``;
* the robustness sweep of notebooks/03_robustness.ipynb on its former grid (4 groups x 6 scales x 10 seeds, the
  controllers and two agents), both ways, each in a fresh process (imports included, as a notebook build has them);
* with ``--memory``: the peak resident memory of ``uwmanip compare --seeds 1000`` (both tasks, no figures);
* with ``--against REV``: ``uwmanip compare`` with the defaults of git revision REV (checked out into a temporary
  worktree, run with this interpreter and its packages; its numba cache warmed by a first run), against this
  code's ``compare`` on the same policies (alternating, the best of two each), per episode against this code's
  defaults, and REV's robustness sweep against this code's.
Every rate and time is the best of a few repeats; the ratios are taken within the run. Each command runs in a
fresh process: its wall time includes the imports, numba's cache loads and (for this code) the figure workers,
which use a second core while the command evaluates.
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
from baselines import TSMCDOB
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


_RUN = ("import resource, sys; from uwmanip.cli import main; rc = main(sys.argv[1:]); "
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


def _best_of(repeats: int, args: list[str], **kwargs) -> tuple[float, float]:
    """The shortest wall time and reported evaluation time of `repeats` runs of a command."""
    runs = [command_seconds(args, **kwargs)[:2] for _ in range(repeats)]
    return min(r[0] for r in runs), min(r[1] for r in runs)


def against_revision(rev: str, tmp: str, res: dict, repeats: int = 2) -> None:
    """`uwmanip compare` (defaults) and the robustness sweep of git revision rev against this code on the same
    policies; each command the best of `repeats` runs, alternating old and new."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tree = os.path.join(tmp, "rev")
    subprocess.run(["git", "-C", root, "worktree", "add", "--detach", tree, rev], check=True, capture_output=True)
    try:
        old: dict = {}
        common = ["compare", "--no-progress", "--out"]
        command_seconds(common + [f"{tmp}/old0"], source=tree)                  # compiles its kernels once
        command_seconds(common + [f"{tmp}/old1"], source=tree, stats=old)
        policies = compare_policies(f"{tmp}/old1")
        new: dict = {}
        command_seconds(common + [f"{tmp}/new1", "--policies", *policies], stats=new)
        res["rev_wall"] = res["rev_eval"] = res["same_wall"] = res["same_eval"] = float("inf")
        for i in range(repeats):
            wall, ev, _ = command_seconds(common + [f"{tmp}/old"], source=tree)
            res["rev_wall"], res["rev_eval"] = min(res["rev_wall"], wall), min(res["rev_eval"], ev)
            wall, ev, _ = command_seconds(common + [f"{tmp}/new", "--policies", *policies])
            res["same_wall"], res["same_eval"] = min(res["same_wall"], wall), min(res["same_eval"], ev)
        res["rev_episodes"], res["same_episodes"] = old.get("episodes"), new.get("episodes")
        res["rev_robustness_s"], rev_policies = robustness_seconds("per-episode", source=tree)
        print(f"\n| `uwmanip compare` at {rev} against this code, its policies ({', '.join(policies)}); best of "
              f"{repeats} | {rev} | this code | ratio |")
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
        if "robustness_batched_s" in res:
            print(f"| robustness sweep of notebook 03 (former grid, {', '.join(rev_policies)}), s | "
                  f"{res['rev_robustness_s']:.1f} | {res['robustness_batched_s']:.1f} | "
                  f"{res['rev_robustness_s'] / res['robustness_batched_s']:.1f}x |")
    finally:
        subprocess.run(["git", "-C", root, "worktree", "remove", "--force", tree], check=False, capture_output=True)


ROBUSTNESS_POLICIES = ("PID", "SMC", "TSMC+DOB", "PPO", "PPO+res(TSMC+DOB)")   # in this code and at bbb3a62

# The sweep of notebooks/03_robustness.ipynb on its former grid, as a script (run in a fresh process, of this
# code or of another revision): argv = mode ("batched" or "per-episode"), then the policies.
_ROBUSTNESS = """
import dataclasses, inspect, sys, time
t0 = time.perf_counter()
import uwmanip_gym
from uwmanip_gym import PROFILES
from uwmanip_gym.evaluation import evaluate
from baselines import CONTROLLERS
from agents.pretrained import PRETRAINED, display_name, load_pretrained
ENV = "UWManip-Track-v0"
mode, names = sys.argv[1], sys.argv[2:]
paper = PROFILES["paper"]
groups = {"ocean current": ("current_speed", "current_std", "current_vertical_std"),
          "parameter uncertainty": ("mass_uncertainty", "hydro_uncertainty", "payload_range", "payload_change_mass"),
          "sensor noise": ("q_noise_std", "qd_noise_std")}
def scaled(group, k):
    full = paper.scaled(k)
    return full if group == "all" else dataclasses.replace(paper, **{f: getattr(full, f) for f in groups[group]})
policies = {n: CONTROLLERS[n].from_env for n in names if n in CONTROLLERS}
for (env_id, algo) in PRETRAINED:
    if env_id == ENV and display_name(algo) in names:
        policies[display_name(algo)] = (lambda e, a=algo: load_pretrained(ENV, a, env=e))
kwargs = {"batched": False} if mode == "per-episode" else {}
if kwargs and "batched" not in inspect.signature(evaluate).parameters:
    kwargs = {}                                  # a revision before the batched path: per episode anyway
for group in list(groups) + ["all"]:
    for k in (0.0, 1.0, 2.0, 3.0, 4.0, 6.0):
        evaluate(policies, ENV, range(10), env_kwargs={"disturbance": scaled(group, k)}, keep_traces=False,
                 progress=False, **kwargs)
print("seconds", time.perf_counter() - t0)
print("policies", "|".join(policies))
"""


def robustness_seconds(mode: str, source: str | None = None) -> tuple[float, list[str]]:
    """Wall time of the robustness sweep (imports included) in a fresh process of this code or of the code in
    ``source``, with ROBUSTNESS_POLICIES; and the policies it ran (a revision may lack one)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    if source is not None:
        env["PYTHONPATH"] = source
    out = subprocess.run([sys.executable, "-c", _ROBUSTNESS, mode, *ROBUSTNESS_POLICIES], check=True, env=env,
                         capture_output=True, text=True, cwd=source).stdout
    seconds = float(re.search(r"seconds ([0-9.]+)", out).group(1))
    return seconds, re.search(r"policies (.*)", out).group(1).split("|")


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
            command_seconds(common + [f"{tmp}/a"], stats=counted)                 # warm: numba's cache
            res["compare_episodes"] = counted.get("episodes")
            res["compare_wall"], res["compare_eval"] = _best_of(2, common + [f"{tmp}/a"])
            res["compare_per_episode_wall"], res["compare_per_episode_eval"] = _best_of(
                2, common + [f"{tmp}/b", "--per-episode"])
            res["robustness_batched_s"], _ = robustness_seconds("batched")
            res["robustness_per_episode_s"], _ = robustness_seconds("per-episode")
            print("\n| `uwmanip compare` (defaults: both tasks, 30 seeds, all policies, figures) | batched | "
                  "--per-episode | ratio |")
            print("|---|---|---|---|")
            print(f"| whole command, s | {res['compare_wall']:.1f} | {res['compare_per_episode_wall']:.1f} | "
                  f"{res['compare_per_episode_wall'] / res['compare_wall']:.1f}x |")
            print(f"| evaluation it reports, s | {res['compare_eval']:.1f} | {res['compare_per_episode_eval']:.1f} | "
                  f"{res['compare_per_episode_eval'] / res['compare_eval']:.1f}x |")
            print(f"| robustness sweep of notebook 03 (former grid: 24 points x 10 seeds x "
                  f"{len(ROBUSTNESS_POLICIES)} policies, imports included), s | "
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
