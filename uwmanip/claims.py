"""The claims of the registry's tasks (uwmanip_gym/registry.py: the paper's claims, shared/PAPER-NOTES.md, and
the RL targets, docs/agents.md) checked on an evaluation, by paired differences over the seeds."""

from __future__ import annotations

from baselines import ALL_CONTROLLERS
from uwmanip_gym import registry
from uwmanip_gym.evaluation import Evaluation

__all__ = ["paper_claims"]

CONTROLLER_NAMES = tuple(ALL_CONTROLLERS)     # every other policy is an RL agent, with the claims of its targets


def _agent_kind(policy: str) -> set[str]:
    """Which agent claims (registry.Claim.agents) apply to the agent shown as ``policy``."""
    if "+res(" in policy:
        return {"residual"}
    return {"plain", "smooth"} if "smooth" in policy else {"plain"}


def paper_claims(ev: Evaluation) -> list[dict]:
    """Every claim of the tasks in ``ev`` that can be checked on it: the controllers' first (in the registry's
    order of tasks and claims), then each agent's (in the order the agents ran).

    A claim "a < b" holds when the 95% CI of the paired difference a - b lies below 0, fails when it lies
    above 0, and is inconclusive otherwise. Threshold claims compare the mean with the threshold. A claim whose
    policies did not both run on its task is left out."""
    out: list[dict] = []
    means: dict[str, dict] = {}

    def mean(metric: str, policy: str, env_id: str) -> float:
        if metric not in means:
            means[metric] = {(r["env_id"], r["policy"]): r[metric] for r in ev.summary([metric])}
        return means[metric][(env_id, policy)]

    def check(claim: registry.Claim, env_id: str, agent: str | None = None) -> None:
        better = claim.better.replace(registry.AGENT, agent or "")
        text = claim.text.replace(registry.AGENT, agent or "")
        if not ev.select(better, env_id):
            return
        if claim.limit is not None:
            m = mean(claim.metric, better, env_id)
            out.append({"claim": text, "verdict": "holds" if m < claim.limit else "does not hold",
                        "evidence": f"{claim.metric}: {better} {m:.4g} (threshold {claim.limit})"})
            return
        worse = claim.worse.replace(registry.AGENT, agent or "")
        if not ev.select(worse, env_id):
            return
        p = ev.paired(claim.metric, better, worse, env_id)
        lo, hi = p["mean_diff"] - p["ci95"], p["mean_diff"] + p["ci95"]
        verdict = "holds" if hi < 0 else ("does not hold" if lo > 0 else "inconclusive")
        out.append({"claim": text, "verdict": verdict, "evidence":
                    f"{claim.metric}: {better} {mean(claim.metric, better, env_id):.4g} vs {worse} "
                    f"{mean(claim.metric, worse, env_id):.4g}; paired diff {p['mean_diff']:.3g} ± {p['ci95']:.2g} "
                    f"(n = {p['n']})"})

    entries = [t for t in registry.TASKS if t.env_id in ev.env_ids]
    for entry in entries:
        for claim in entry.claims:
            if claim.agents is None:
                check(claim, entry.env_id)
    for policy in ev.policies:
        if policy in CONTROLLER_NAMES:
            continue
        kinds = _agent_kind(policy)
        for entry in entries:
            for claim in entry.claims:
                if claim.agents in kinds:
                    check(claim, entry.env_id, policy)
    return out
