"""The paper's claims (shared/PAPER-NOTES.md, last paragraph) checked on an evaluation, by paired differences."""

from __future__ import annotations

from baselines import ALL_CONTROLLERS
from uwmanip_gym.evaluation import Evaluation

__all__ = ["paper_claims"]

CONTROLLER_NAMES = tuple(ALL_CONTROLLERS)     # every other policy is an RL agent, with the claims of its targets


def paper_claims(ev: Evaluation) -> list[dict]:
    """The paper's claims (PAPER-NOTES.md) checked with paired differences over the seeds.

    A claim "a < b" holds when the 95% CI of the paired difference a - b lies below 0, fails when it lies
    above 0, and is inconclusive otherwise. Threshold claims compare the mean with the threshold."""
    pos, trk = "UWManip-Position-v0", "UWManip-Track-v0"
    out = []

    def paired(text, metric, a, b, env_id):
        if not (ev.select(a, env_id) and ev.select(b, env_id)):
            return
        p = ev.paired(metric, a, b, env_id)
        lo, hi = p["mean_diff"] - p["ci95"], p["mean_diff"] + p["ci95"]
        verdict = "holds" if hi < 0 else ("does not hold" if lo > 0 else "inconclusive")
        va = ev.summary([metric])
        means = {r["policy"]: r[metric] for r in va if r["env_id"] == env_id}
        out.append({"claim": text, "verdict": verdict, "evidence":
                    f"{metric}: {a} {means[a]:.4g} vs {b} {means[b]:.4g}; paired diff {p['mean_diff']:.3g} "
                    f"± {p['ci95']:.2g} (n = {p['n']})"})

    def threshold(text, metric, a, env_id, limit):
        if not ev.select(a, env_id):
            return
        mean = next(r[metric] for r in ev.summary([metric]) if r["env_id"] == env_id and r["policy"] == a)
        out.append({"claim": text, "verdict": "holds" if mean < limit else "does not hold",
                    "evidence": f"{metric}: {a} {mean:.4g} (threshold {limit})"})

    t = "TSMC+DOB"
    paired("positioning: TSMC+DOB settles faster than SMC", "settling_time", t, "SMC", pos)
    paired("positioning: TSMC+DOB settles faster than PID", "settling_time", t, "PID", pos)
    threshold("positioning: TSMC+DOB shows no oscillation (overshoot below 5%)", "overshoot", t, pos, 5.0)
    paired("positioning: SMC keeps a larger steady-state error than TSMC+DOB", "steady_state_error", t, "SMC", pos)
    paired("positioning: PID is more sluggish than TSMC+DOB (settling)", "settling_time", t, "PID", pos)
    paired("positioning: PID oscillates more than TSMC+DOB (overshoot)", "overshoot", t, "PID", pos)
    paired("tracking: TSMC+DOB stays closer to the path than PID", "task_rmse", t, "PID", trk)
    paired("tracking: TSMC+DOB stays closer to the path than SMC", "task_rmse", t, "SMC", trk)
    paired("tracking: TSMC+DOB needs less torque fluctuation than PID", "torque_fluctuation", t, "PID", trk)
    paired("tracking: TSMC+DOB needs less torque fluctuation than SMC", "torque_fluctuation", t, "SMC", trk)
    # the RL targets (docs/agents.md), for every shipped agent that ran
    for policy in ev.policies:
        if policy in CONTROLLER_NAMES:
            continue
        if "+res(" in policy:
            paired(f"tracking: {policy} beats TSMC+DOB alone (joint RMSE)", "joint_rmse", policy, t, trk)
            continue
        for base in ("PID", "SMC", t):
            paired(f"tracking: {policy} beats {base} (joint RMSE)", "joint_rmse", policy, base, trk)
        if "smooth" in policy:
            for base in ("SMC", t):
                paired(f"tracking: {policy} needs less torque fluctuation than {base}", "torque_fluctuation",
                       policy, base, trk)
        paired(f"positioning: {policy} settles faster than TSMC+DOB", "settling_time", policy, t, pos)
        threshold(f"positioning: {policy} overshoots less than 5%", "overshoot", policy, pos, 5.0)
    return out
