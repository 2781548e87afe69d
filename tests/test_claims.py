"""The claims `uwmanip compare` checks for the RL agents (uwmanip/claims.py): the targets of each kind of
agent, with verdicts from paired differences over the same seeds."""

import numpy as np

from uwmanip.claims import paper_claims
from uwmanip_gym.evaluation import METRICS, EpisodeResult, Evaluation

POS, TRK = "UWManip-Position-v0", "UWManip-Track-v0"


def _episodes(policy, env_id, **means):
    """Five seeds whose metrics scatter a little around the given means (other metrics 1.0)."""
    rng = np.random.default_rng(len(policy) + len(env_id))
    out = []
    for seed in range(5):
        metrics = {m: 1.0 for m in METRICS}
        metrics.update({k: v * (1 + 0.01 * rng.standard_normal()) for k, v in means.items()})
        out.append(EpisodeResult(policy, env_id, seed, metrics))
    return out


def _evaluation():
    eps = []
    for name, rmse, fluct in (("PID", 13.0, 0.18), ("SMC", 7.5, 0.8), ("TSMC+DOB", 2.6, 0.38),
                              ("PPO", 1.3, 9.0), ("PPO-smooth", 2.3, 0.34), ("PPO+res(TSMC+DOB)", 1.4, 0.5)):
        eps += _episodes(name, TRK, joint_rmse=rmse * 1e-3, torque_fluctuation=fluct)
    for name, settle, over in (("PID", 3.3, 60.0), ("SMC", 0.85, 176.0), ("TSMC+DOB", 0.95, 23.0),
                               ("PPO", 0.6, 3.0)):
        eps += _episodes(name, POS, settling_time=settle, overshoot=over)
    return Evaluation(eps)


def test_each_agent_meets_the_claims_of_its_kind():
    verdicts = {c["claim"]: c["verdict"] for c in paper_claims(_evaluation())}
    for base in ("PID", "SMC", "TSMC+DOB"):
        assert verdicts[f"tracking: PPO beats {base} (joint RMSE)"] == "holds"
    assert verdicts["tracking: PPO-smooth beats TSMC+DOB (joint RMSE)"] == "holds"
    assert verdicts["tracking: PPO-smooth needs less torque fluctuation than SMC"] == "holds"
    assert verdicts["tracking: PPO-smooth needs less torque fluctuation than TSMC+DOB"] == "holds"
    assert "tracking: PPO needs less torque fluctuation than SMC" not in verdicts     # no smoothness claim
    assert verdicts["tracking: PPO+res(TSMC+DOB) beats TSMC+DOB alone (joint RMSE)"] == "holds"
    assert "tracking: PPO+res(TSMC+DOB) beats PID (joint RMSE)" not in verdicts
    assert verdicts["positioning: PPO settles faster than TSMC+DOB"] == "holds"
    assert verdicts["positioning: PPO overshoots less than 5%"] == "holds"
    assert "positioning: PPO-smooth settles faster than TSMC+DOB" not in verdicts   # it did not run there


def test_a_claim_that_fails_says_so():
    eps = [e for e in _evaluation().episodes if not (e.policy == "PPO" and e.env_id == POS)]
    eps += _episodes("PPO", POS, settling_time=1.5, overshoot=8.0)
    verdicts = {c["claim"]: c["verdict"] for c in paper_claims(Evaluation(eps))}
    assert verdicts["positioning: PPO settles faster than TSMC+DOB"] == "does not hold"
    assert verdicts["positioning: PPO overshoots less than 5%"] == "does not hold"
