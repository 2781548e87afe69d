"""Tests of uwmanip_gym.evaluation: identical episodes across policies, metrics on synthetic traces with known
values, confidence intervals, paired comparisons, the exports and the policy/factory contract."""

from __future__ import annotations

import csv
import io
import json
import math

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym
from baselines import PID, SMC, TSMCDOB
from uwmanip_gym.evaluation import (METRICS, SETTLE_BAND, EpisodeResult, Evaluation, confidence_interval,
                                    episode_metrics, evaluate, run_episode)

POS, TRK = (uwmanip_gym.registry.by_name(name).env_id for name in ("position", "track"))   # the paper's tasks
LIMITS = np.array([20.0, 40.0, 10.0])


# ---- evaluate(): every policy meets the same episodes -----------------------------------------------------------
@pytest.fixture(scope="module")
def evaluation():
    instance = TSMCDOB.from_env(gym.make(TRK, disturbance="paper"))        # a policy object ...
    policies = {"PID": PID.from_env, "SMC": SMC.from_env, "TSMC+DOB": instance}   # ... and factories
    return evaluate(policies, TRK, seeds=[3, 4], env_kwargs={"disturbance": "paper"}, progress=False)


def test_evaluate_runs_every_policy_on_every_seed(evaluation):
    ev = evaluation
    assert ev.policies == ["PID", "SMC", "TSMC+DOB"]
    assert ev.env_ids == [TRK]
    assert len(ev.episodes) == 6
    for name in ev.policies:
        assert sorted(e.seed for e in ev.select(name, TRK)) == [3, 4]
    for e in ev.episodes:
        assert set(e.metrics) == set(METRICS)
        assert e.trace is not None and len(e.trace["t"]) == 701
        assert e.metrics["diverged"] == 0.0


def test_evaluate_gives_every_policy_the_same_exogenous_realisation(evaluation):
    ev = evaluation
    for seed in (3, 4):
        eps = [e for e in ev.episodes if e.seed == seed]
        ref = eps[0].trace["current"]
        assert np.abs(ref).max() > 0.05                         # a current is really there
        for e in eps[1:]:
            np.testing.assert_array_equal(e.trace["current"], ref)
            np.testing.assert_array_equal(e.trace["q_ref"], eps[0].trace["q_ref"])
        # ... while the policies' own behaviour differs
        assert not np.allclose(eps[0].trace["tau"], eps[1].trace["tau"])
    c3 = ev.select("PID", TRK)[0].trace["current"]
    c4 = ev.select("PID", TRK)[1].trace["current"]
    assert not np.allclose(c3, c4)                               # and the seeds differ


def test_evaluate_metrics_match_run_episode(evaluation):
    env = gym.make(TRK, disturbance="paper")
    tr = run_episode(env, PID.from_env(env), seed=4)
    expected = episode_metrics(tr)
    got = evaluation.values("joint_rmse", "PID", TRK)[4]
    assert got == pytest.approx(expected["joint_rmse"], rel=1e-12)
    assert evaluation.values("return", "PID", TRK)[4] == pytest.approx(float(np.sum(tr["reward"])), rel=1e-9)


def test_observer_error_only_for_policies_with_an_estimate(evaluation):
    for e in evaluation.episodes:
        if e.policy == "TSMC+DOB":
            assert math.isfinite(e.metrics["observer_error"]) and e.metrics["observer_error"] > 0
            assert "estimate" in e.trace
        else:
            assert math.isnan(e.metrics["observer_error"])


def test_evaluate_rejects_non_policies_and_accepts_make_env():
    with pytest.raises(TypeError):
        evaluate({"bad": 42}, POS, seeds=[0], progress=False)
    with pytest.raises(TypeError):
        evaluate({"bad": "PID"}, POS, seeds=[0], progress=False)
    made = []

    def make_env(env_id, **kwargs):
        made.append((env_id, kwargs))
        return gym.make(env_id, **kwargs)

    ev = evaluate({"SMC": SMC.from_env}, POS, seeds=[0], env_kwargs={"disturbance": "none"}, progress=False,
                  make_env=make_env, keep_traces=False)
    assert made == [(POS, {"disturbance": "none"})]
    assert ev.episodes[0].trace is None
    assert math.isfinite(ev.episodes[0].metrics["overshoot"])         # a set-point task


def test_factory_receives_the_env_it_controls():
    seen = []

    def factory(env):
        seen.append(env)
        return PID.from_env(env)

    evaluate({"PID": factory}, [POS, TRK], seeds=[0], env_kwargs={"disturbance": "none"}, progress=False,
             keep_traces=False)
    assert [e.unwrapped.task_kind for e in seen] == ["position", "track"]


# ---- episode_metrics on synthetic traces -----------------------------------------------------------------------
def fake_trace(e, T=2.0, dt=0.01, tau=None, setpoint=False, ee_offset=0.0, reward=-1.0):
    """A trace of n + 1 rows with joint error e(t) (callable or constant (3,)) and torque tau (rows 1..n)."""
    t = np.round(np.arange(0.0, T + dt / 2, dt), 10)
    n = len(t)
    err = np.array([e(tk) for tk in t]) if callable(e) else np.broadcast_to(np.asarray(e, float), (n, 3)).copy()
    q_ref = np.tile([0.3, -0.2, 1.0], (n, 1))
    ee_ref = np.tile([0.5, 0.1, 0.7], (n, 1))
    if tau is None:
        tau = np.zeros((n, 3))
    return {
        "t": t, "q_ref": q_ref, "q": q_ref - err, "qd": np.zeros((n, 3)),
        "ee_ref": ee_ref, "ee_pos": ee_ref + np.array([ee_offset, 0.0, 0.0]),
        "tau": np.asarray(tau, float), "tau_dis": np.zeros((n, 3)), "current": np.zeros((n, 3)),
        "reward": np.full(n - 1, reward), "diverged": np.array(False), "torque_limits": LIMITS,
        "setpoint": np.array(setpoint),
    }


def test_metrics_of_a_constant_error():
    e, T = 0.05, 2.0
    tr = fake_trace([e, -e, e], T=T, ee_offset=0.03, reward=-0.5)
    m = episode_metrics(tr)
    assert m["joint_rmse"] == pytest.approx(e, rel=1e-9)
    assert m["iae"] == pytest.approx(3 * e * T, rel=1e-9)
    assert m["itae"] == pytest.approx(3 * e * T ** 2 / 2, rel=0.01)      # Riemann sum of 3 e t dt
    assert m["steady_state_error"] == pytest.approx(math.sqrt(3) * e, rel=1e-9)
    assert m["max_error"] == pytest.approx(e, rel=1e-9)
    assert m["task_rmse"] == pytest.approx(0.03, rel=1e-9)
    assert m["settling_time"] == pytest.approx(T)                        # never inside the 0.02 rad band
    assert math.isnan(m["overshoot"])                                    # not a set-point task
    assert m["return"] == pytest.approx(-0.5 * (len(tr["t"]) - 1))
    assert m["diverged"] == 0.0
    assert math.isnan(m["observer_error"])


def test_zero_error_settles_at_once():
    m = episode_metrics(fake_trace(np.zeros(3)))
    assert m["settling_time"] == 0.0
    assert m["joint_rmse"] == 0.0 and m["iae"] == 0.0


def test_settling_time_of_an_exponential_decay():
    e0, rate, dt = 0.5, 1.0, 0.01
    tr = fake_trace(lambda t: [e0 * math.exp(-rate * t), 0.0, -0.5 * e0 * math.exp(-rate * t)], T=5.0, dt=dt)
    m = episode_metrics(tr)
    t_in = math.log(e0 / SETTLE_BAND) / rate          # 3.2189 s: first sample strictly inside the band at 3.22 s
    assert m["settling_time"] == pytest.approx(math.ceil(t_in / dt) * dt, abs=1e-9)
    assert m["max_error"] == pytest.approx(e0 * math.exp(-0.5), rel=1e-6)


def test_settling_time_counts_a_late_excursion():
    tr = fake_trace(lambda t: [0.1 if 1.0 <= t < 1.5 else 0.0, 0.0, 0.0], T=3.0)
    assert episode_metrics(tr)["settling_time"] == pytest.approx(1.5, abs=1e-9)


def _overshoot_profile(e0, past, t):
    """e0 at t = 0, linearly to -past*sign(e0) at t = 1, linearly back to 0 at t = 2, then 0."""
    s = np.sign(e0)
    if t <= 1.0:
        return e0 + (-past * s - e0) * t
    if t <= 2.0:
        return -past * s * (2.0 - t)
    return 0.0


def test_overshoot_of_a_set_point_trace():
    tr = fake_trace(lambda t: [_overshoot_profile(1.0, 0.2, t), _overshoot_profile(-0.5, 0.05, t), 0.0],
                    T=3.0, setpoint=True)
    m = episode_metrics(tr)
    assert m["overshoot"] == pytest.approx(20.0, rel=1e-6)        # joint 1: 0.2 past a 1.0 move; joint 2: 10%
    mono = fake_trace(lambda t: [max(0.0, 1.0 - t), -max(0.0, 0.5 - t), 0.0], T=3.0, setpoint=True)
    assert episode_metrics(mono)["overshoot"] == 0.0


def test_torque_metrics():
    n = 201
    tau = np.zeros((n, 3))
    tau[1:, 0] = np.where(np.arange(1, n) % 2 == 0, 5.0, -5.0)    # alternating +-5 N m: |diff| = 10 every step
    tau[1:, 1] = 40.0                                             # at its limit
    tau[1:, 2] = -10.0                                            # at its (negative) limit
    tau[0] = [999.0, 999.0, 999.0]                                # row 0 is the reset, nothing was commanded
    m = episode_metrics(fake_trace(np.zeros(3), tau=tau))
    assert m["torque_fluctuation"] == pytest.approx(10.0 / 3.0, rel=1e-9)
    assert m["saturation_ratio"] == pytest.approx(2.0 / 3.0, rel=1e-9)
    assert m["torque_rms"] == pytest.approx(math.sqrt((25 + 1600 + 100) / 3), rel=1e-9)


def test_observer_error_of_a_synthetic_estimate():
    tr = fake_trace(np.zeros(3))
    n = len(tr["t"])
    tr["tau_dis"] = np.tile([1.0, -2.0, 0.5], (n, 1))
    tr["estimate"] = tr["tau_dis"][:-1] + np.array([0.3, -0.3, 0.3])
    assert episode_metrics(tr)["observer_error"] == pytest.approx(0.3, rel=1e-9)


def test_diverged_flag_is_reported():
    tr = fake_trace(np.zeros(3))
    tr["diverged"] = np.array(True)
    assert episode_metrics(tr)["diverged"] == 1.0


# ---- confidence intervals --------------------------------------------------------------------------------------
T975_9 = 2.2621571627409915          # Student t, 97.5% quantile, 9 degrees of freedom
T975_35 = 2.0301079282503425         # 35 degrees of freedom (between the tabulated 30 and 40)


def test_confidence_interval_of_ten_values():
    x = np.arange(1.0, 11.0)
    mean, half = confidence_interval(x)
    assert mean == pytest.approx(5.5)
    assert half == pytest.approx(T975_9 * np.std(x, ddof=1) / math.sqrt(10), rel=1e-4)
    assert half == pytest.approx(2.16585, rel=1e-4)


def test_confidence_interval_between_tabulated_degrees_of_freedom():
    x = np.random.default_rng(0).normal(size=36)
    _, half = confidence_interval(x)
    assert half == pytest.approx(T975_35 * np.std(x, ddof=1) / 6.0, rel=2e-3)
    _, big = confidence_interval(np.random.default_rng(1).normal(size=1000))
    assert big == pytest.approx(1.962 * 1.0 / math.sqrt(1000), rel=0.1)


def test_confidence_interval_ignores_nan_and_handles_small_samples():
    x = np.arange(1.0, 11.0)
    assert confidence_interval(np.concatenate([x, [math.nan, math.inf]])) == pytest.approx(confidence_interval(x))
    mean, half = confidence_interval([2.5, math.nan])
    assert mean == 2.5 and math.isnan(half)
    mean, half = confidence_interval([math.nan, math.nan])
    assert math.isnan(mean) and math.isnan(half)
    mean, half = confidence_interval([])
    assert math.isnan(mean) and math.isnan(half)
    assert confidence_interval([4.0, 4.0, 4.0]) == (4.0, 0.0)


# ---- results: paired comparisons and exports --------------------------------------------------------------------
def synthetic_evaluation() -> Evaluation:
    def metrics(**kw):
        m = {k: 0.0 for k in METRICS}
        m["overshoot"] = math.nan
        m.update(kw)
        return m

    a = [1.0, 2.0, 3.0, 4.0, 5.0]
    b = [2.0, 2.5, 2.0, 6.0, 7.0, 9.0]            # seed 5 only for B
    eps = [EpisodeResult("A", TRK, s, metrics(joint_rmse=v)) for s, v in enumerate(a)]
    eps += [EpisodeResult("B", TRK, s, metrics(joint_rmse=v)) for s, v in enumerate(b)]
    eps += [EpisodeResult("A", POS, 0, metrics(joint_rmse=0.1, overshoot=3.0))]
    return Evaluation(eps)


def test_paired_differences():
    ev = synthetic_evaluation()
    p = ev.paired("joint_rmse", "A", "B", TRK)
    d = np.array([-1.0, -0.5, 1.0, -2.0, -2.0])
    assert p["n"] == 5
    assert p["mean_diff"] == pytest.approx(d.mean())
    assert p["ci95"] == pytest.approx(2.776 * d.std(ddof=1) / math.sqrt(5), rel=1e-3)
    assert p["a_better_share"] == pytest.approx(0.8)
    q = ev.paired("joint_rmse", "B", "A", TRK)
    assert q["mean_diff"] == pytest.approx(-d.mean())
    assert q["a_better_share"] == pytest.approx(0.2)
    assert (p["a"], p["b"], p["env_id"], p["metric"]) == ("A", "B", TRK, "joint_rmse")
    none = ev.paired("joint_rmse", "A", "B", POS)                   # B never ran the positioning task
    assert none["n"] == 0 and math.isnan(none["a_better_share"])


def test_summary_rows():
    ev = synthetic_evaluation()
    rows = ev.summary(["joint_rmse", "overshoot"])
    assert [(r["env_id"], r["policy"], r["episodes"]) for r in rows] == [(TRK, "A", 5), (TRK, "B", 6), (POS, "A", 1)]
    assert rows[0]["joint_rmse"] == pytest.approx(3.0)
    assert rows[1]["joint_rmse"] == pytest.approx(np.mean([2.0, 2.5, 2.0, 6.0, 7.0, 9.0]))
    assert math.isnan(rows[0]["overshoot"])
    assert rows[2]["overshoot"] == 3.0 and math.isnan(rows[2]["overshoot_ci95"])


def test_table_is_a_markdown_table():
    ev = synthetic_evaluation()
    text = ev.table(["joint_rmse", "overshoot"])
    lines = text.splitlines()
    assert len(lines) == 2 + 3
    widths = {line.count("|") for line in lines}
    assert widths == {5}                                  # env, policy, 2 metrics: 4 cells, 5 bars
    assert "joint_rmse [rad]" in lines[0] and "overshoot [%]" in lines[0]
    assert set(lines[1].replace("|", "").replace("-", "")) == set()
    row_a = [c.strip() for c in lines[2].strip("|").split("|")]
    assert row_a[:2] == [TRK, "A"]
    assert row_a[2].startswith("3") and "±" in row_a[2]
    assert row_a[3] == "n/a"
    assert "±" not in lines[4].split("|")[3]               # one episode: no interval
    assert ev.table().count("\n") == 1 + len(ev.summary())      # default metrics: one line per row


def test_to_csv_is_parseable(tmp_path):
    ev = synthetic_evaluation()
    path = tmp_path / "episodes.csv"
    ev.to_csv(path)
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    assert len(rows) == len(ev.episodes)
    assert list(rows[0]) == ["env_id", "policy", "seed"] + list(METRICS)
    assert [float(r["joint_rmse"]) for r in rows[:5]] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert {r["policy"] for r in rows} == {"A", "B"}
    assert math.isnan(float(rows[0]["overshoot"]))


def test_to_json_is_parseable(tmp_path):
    ev = synthetic_evaluation()
    path = tmp_path / "results.json"
    ev.to_json(path, settings={"seeds": [0, 1]}, extra_number=np.float64(2.5))
    data = json.loads(path.read_text())
    assert set(data) >= {"metrics", "summary", "episodes", "settings", "extra_number"}
    assert data["settings"] == {"seeds": [0, 1]} and data["extra_number"] == 2.5
    assert data["metrics"]["joint_rmse"]["unit"] == "rad"
    assert len(data["episodes"]) == len(ev.episodes)
    assert data["episodes"][0]["joint_rmse"] == 1.0 and data["episodes"][0]["policy"] == "A"
    assert len(data["summary"]) == 3


def test_real_evaluation_exports(evaluation, tmp_path):
    evaluation.to_csv(tmp_path / "e.csv")
    evaluation.to_json(tmp_path / "e.json")
    rows = list(csv.DictReader(open(tmp_path / "e.csv")))
    assert len(rows) == 6
    data = json.loads((tmp_path / "e.json").read_text())
    assert {r["policy"] for r in data["summary"]} == {"PID", "SMC", "TSMC+DOB"}
    table = evaluation.table()
    assert table.count("\n") == 1 + 3


def test_an_env_id_or_an_episode_twice_is_refused():
    """Each would count twice in the summary (issue 19, item 9): evaluate() refuses a repeated env id as it
    refuses a repeated seed, and an Evaluation refuses an episode (policy, env id, seed) it already holds."""
    policies = {"PID": PID.from_env}
    with pytest.raises(ValueError, match="env ids must be distinct"):
        evaluate(policies, [TRK, TRK], [0], progress=False)
    eps = synthetic_evaluation().episodes
    with pytest.raises(ValueError, match=r"\('A', 'UWManip-Track-v0', 1\).*twice"):
        Evaluation(eps + [eps[1]])
    Evaluation(eps + [EpisodeResult("A", TRK, 99, eps[1].metrics)])           # another seed is fine
