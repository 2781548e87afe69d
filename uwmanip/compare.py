"""The paper's comparison as functions: what ``uwmanip compare`` runs and writes, callable from Python.

    from uwmanip.compare import run_comparison, write_comparison
    ev = run_comparison(seeds=range(10))     # both tasks: PID, SMC, TSMC+DOB, CTC, CTC+DOB and every shipped agent
    print(ev.table())                        # the table the command prints
    claims = write_comparison(ev, "results/mine", disturbance="paper")   # report.md, CSV, JSON

Every policy meets the same episodes (seeds, plants, currents, noise, payload events); a shipped agent runs only on
the task it was trained for. The tasks, their figures and the claims come from the registry
(uwmanip_gym/registry.py). The command line (uwmanip/cli.py) adds argument checks, progress, the figures (drawn
by worker processes, uwmanip/figures.py) and the printout. Shipped agents come from ``agents``, imported only
when they take part.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from uwmanip_gym import registry

__all__ = ["DEFAULT_CONTROLLERS", "DEFAULT_TASKS", "FIGURE_SEEDS", "PAIRED_METRICS", "TASK_IDS",
           "comparison_policies", "known_policies", "paired_differences", "run_comparison", "write_comparison"]

# the comparison's tasks by name (``--tasks``): the registry's entries, the paper arm's by their task name and every
# other robot's as "<robot>-<task>" ("alpha5-track"); the default runs those with ``compare`` (the paper's two)
TASK_IDS = {(t.name if t.robot == "paper-arm" else f"{t.robot}-{t.name}"): t.env_id for t in registry.TASKS}
DEFAULT_TASKS = tuple(name for name, env_id in TASK_IDS.items() if registry.task(env_id).compare)
PAIRED_METRICS = ("joint_rmse", "task_rmse", "settling_time", "overshoot", "steady_state_error",
                  "torque_fluctuation")
DEFAULT_CONTROLLERS = ("PID", "SMC", "TSMC+DOB", "CTC", "CTC+DOB")   # NMPC, NMPC+DOB, TSMC+DOB+eq: opt-in
FIGURE_SEEDS = 30           # traces are kept for the first this many seeds (so memory does not grow with seeds)


def known_policies() -> list[str]:
    """The names the comparison takes: every controller, then the shipped agents' display names (e.g. "PPO")."""
    from agents.pretrained import PRETRAINED, display_name
    from baselines import ALL_CONTROLLERS

    return list(ALL_CONTROLLERS) + sorted({display_name(name) for _, name in PRETRAINED})


def _agent_factory(env_id: str, name: str):
    from agents.pretrained import load_pretrained

    return lambda env: load_pretrained(env_id, name, env=env)


def comparison_policies(env_ids: Sequence[str], names: Iterable[str] | None = None,
                        with_agents: bool = True) -> dict[str, dict[str, Callable]]:
    """name -> policy factory, per env id: the controllers everywhere, each shipped agent on its own env only.

    ``names`` None means DEFAULT_CONTROLLERS plus (unless not ``with_agents``) every shipped agent; otherwise
    exactly the named controllers and agents (agents by display name, e.g. "PPO").

    Raises:
        ValueError: an unknown name, or an env id that none of the named policies runs on (a shipped agent runs
            only on its own task).
        ImportError: an MPC controller is named and CasADi is not installed (the ``mpc`` extra).
        agents.pretrained.MissingAgentError: a selected shipped agent's files are missing (checked here, before
            any episode runs, so that an incomplete installation never silently drops an agent).
    """
    from agents.pretrained import PRETRAINED, display_name
    from baselines import ALL_CONTROLLERS, MPC_CONTROLLERS

    names = None if names is None else list(names)
    known = known_policies()
    unknown = set(names or ()) - set(known)
    if unknown:
        raise ValueError(f"unknown policies {sorted(unknown)}; known: {known}")
    if set(names or ()) & set(MPC_CONTROLLERS):
        from baselines.nmpc import import_casadi

        import_casadi()
    out = {}
    for env_id in env_ids:
        wanted = DEFAULT_CONTROLLERS if names is None else names
        pol = {name: ALL_CONTROLLERS[name].from_env for name in wanted if name in ALL_CONTROLLERS}
        for (agent_env, agent) in PRETRAINED:
            shown = display_name(agent)
            if agent_env == env_id and ((names is None and with_agents) or (names is not None and shown in names)):
                PRETRAINED[(agent_env, agent)]         # raises MissingAgentError if the files are missing
                pol[shown] = _agent_factory(env_id, agent)
        out[env_id] = pol
    idle = [env_id for env_id in env_ids if not out[env_id]]
    if idle:
        raise ValueError(f"none of the policies {names} runs on {idle} (a shipped agent runs only on its own task: "
                         f"{sorted(PRETRAINED)})")
    return out


def run_comparison(tasks: Sequence[str] = DEFAULT_TASKS, policies: Iterable[str] | None = None,
                   seeds: Iterable[int] = range(30), disturbance: str | Any = "paper", with_agents: bool = True,
                   per_episode: bool = False, progress: bool = True, keep_traces: int = FIGURE_SEEDS,
                   on_task: Callable[[list, str], None] | None = None):
    """Run the comparison and return its :class:`uwmanip_gym.evaluation.Evaluation`.

    Args:
        tasks: names of TASK_IDS ("position", Table III; "track", Table IV; "alpha5-position", "alpha5-track"),
            in the order they run (each once, however often it is named).
        policies: the names to compare (:func:`comparison_policies`); None for the defaults.
        seeds: the episodes of every policy and task.
        disturbance: a profile name (``uwmanip_gym.PROFILES``) or a DisturbanceConfig.
        with_agents: with the default policies, include the shipped agents.
        per_episode: run each episode on its own in the single env (the reference path; same results).
        progress: a progress bar per (policy, task).
        keep_traces: keep the traces of the first this many seeds (what the figures draw).
        on_task: called with (the episodes so far, env id) after each task, e.g. to start its figures.
    """
    from uwmanip_gym.evaluation import Evaluation, evaluate

    unknown = [t for t in tasks if t not in TASK_IDS]
    if unknown or not tasks:
        raise ValueError(f"tasks must be some of {list(TASK_IDS)}, got {list(tasks)}")
    env_ids = [TASK_IDS[t] for t in dict.fromkeys(tasks)]   # a task named twice runs once, as a policy does
    per_env = comparison_policies(env_ids, policies, with_agents)
    seeds = list(seeds)
    episodes: list = []
    for env_id in env_ids:
        episodes += evaluate(per_env[env_id], env_id, seeds, env_kwargs={"disturbance": disturbance},
                             progress=progress, keep_traces=seeds[:keep_traces],
                             batched=False if per_episode else None).episodes
        if on_task is not None:
            on_task(episodes, env_id)
    return Evaluation(episodes)


def paired_differences(ev, reference: str = "TSMC+DOB") -> list[dict[str, float]]:
    """Every other policy against ``reference`` on each env where both ran, for each of PAIRED_METRICS (paired
    over the seeds: Evaluation.paired)."""
    rows = []
    for env_id in ev.env_ids:
        names = list(dict.fromkeys(e.policy for e in ev.select(env_id=env_id)))
        if reference in names:
            rows += [ev.paired(m, reference, other, env_id) for m in PAIRED_METRICS for other in names
                     if other != reference]
    return rows


def write_comparison(ev, out: str | Path, disturbance: str | Any, wall_time_s: float | None = None,
                     figures: Mapping[str, bytes] | None = None) -> list[dict]:
    """Write the comparison's files into ``out`` (created if needed) and return the paper's claims checked.
    ``disturbance`` is what the episodes ran under (the report and results.json state it).

    Files: report.md (the table, the claims and the figures), summary.csv, episodes.csv, paired.csv (against
    TSMC+DOB), results.json (all of it with the settings, and the figures written with their SHA-256), and
    ``figures`` (file name -> PNG bytes), each written atomically. The figures an earlier comparison recorded
    in ``out``'s results.json that this one does not write (``--no-figures``, a task left out) are removed,
    if they still hold what it wrote; no other file is.

    Raises:
        ValueError: a figure's name is not a plain ``.png`` file name.
    """
    from uwmanip.claims import paper_claims
    from uwmanip_gym.written_files import is_figure_name, recorded_files, remove_unchanged
    from uwmanip_gym.atomic import atomic_open, atomic_write_csv, atomic_write_text

    figures = dict(sorted((figures or {}).items()))   # in name order: the files say the same whatever came first
    bad = [name for name in figures if not is_figure_name(name)]
    if bad:
        raise ValueError(f"figure names must be plain .png file names (no folder), got {bad}")
    out = Path(out)
    seeds = sorted({e.seed for e in ev.episodes})
    paired = paired_differences(ev)
    claims = paper_claims(ev)
    out.mkdir(parents=True, exist_ok=True)
    earlier = recorded_files(out / "results.json")   # read before results.json is replaced
    written = {}
    for name, png in figures.items():
        with atomic_open(out / name, "wb") as f:
            f.write(png)
        written[name] = hashlib.sha256(png).hexdigest()
    remove_unchanged(out, {name: digest for name, digest in earlier.items() if name not in written})
    ev.to_csv(out / "episodes.csv")
    atomic_write_csv(out / "summary.csv", ev.summary())
    atomic_write_csv(out / "paired.csv", paired)
    settings = {"disturbance": disturbance if isinstance(disturbance, str) else repr(disturbance), "seeds": seeds,
                "tasks": ev.env_ids, "policies": ev.policies, "wall_time_s": wall_time_s}
    ev.to_json(out / "results.json", settings=settings, paired=paired, claims=claims, figures=written)
    lines = [f"# uwmanip compare: disturbance {settings['disturbance']!r}, seeds {seeds[0]}..{seeds[-1]} "
             f"({len(seeds)} episodes per policy and task)", "", "Mean ± 95% confidence interval over the seeds.",
             "", ev.table(), "", "## The paper's claims", "", "| claim | verdict | evidence |", "|---|---|---|"]
    lines += [f"| {c['claim']} | {c['verdict']} | {c['evidence']} |" for c in claims]
    if written:
        lines += ["", "## Figures", "", *(f"![{name}]({name})" for name in written)]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    return claims

