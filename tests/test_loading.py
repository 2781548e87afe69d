"""Loading agents and resuming runs reads no pickle, checks every field of the files it reads, and says what is
wrong with a broken or foreign file (in which file, what to do) instead of a traceback or NaN actions later."""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import uwmanip_gym  # noqa: E402,F401  (registers the envs)
from uwmanip import cli  # noqa: E402
from agents.actor import ACTOR_FILE, MLPActor, file_sha256  # noqa: E402
from agents.config import load_config  # noqa: E402
from agents.policy import ActorModel, AgentPolicy, InferenceModel  # noqa: E402
from agents.pretrained import PRETRAINED  # noqa: E402
from tests.agent_checks import SHORT, TRACK, train_tiny_ppo  # noqa: E402

PLAIN = PRETRAINED[(TRACK, "ppo")]                       # task-scaled features, 24 inputs, no statistics
RESIDUAL = PRETRAINED[(TRACK, "ppo-residual-tsmc+dob")]  # error features, 21 inputs, obs_rms.npz
# the shipped agents' policy.json in the format before the pipeline (residual, features, clip_obs, ...)
BEFORE_PIPELINE = Path(__file__).resolve().parent / "data" / "policy_v0"


class _Planted:
    """A pickle whose loading writes a marker file: the proof that some loader ran it."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').write('the pickle ran')",)


def _planted(marker: Path) -> bytes:
    return pickle.dumps(_Planted(marker))


def _rewrite_zip(path: Path, change) -> None:
    """Rewrite a model.zip with change(data) applied to its data record (other members copied as they are)."""
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    data = json.loads(members["data"])
    change(data)
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as z:
        for name, blob in members.items():
            z.writestr(name, blob)


def _plant_in_model(path: Path, field: str, marker: Path) -> None:
    def change(data):
        record = data[field] if isinstance(data.get(field), dict) else {":type:": "<class 'object'>"}
        data[field] = {**record, ":serialized:": base64.b64encode(_planted(marker)).decode()}

    _rewrite_zip(path, change)


def _copy_agent(src: Path, dst: Path, before_pipeline: bool = False) -> Path:
    """A copy of an agent folder; ``before_pipeline``: with its policy.json of the format before the pipeline."""
    shutil.copytree(src, dst)
    if before_pipeline:
        shutil.copyfile(BEFORE_PIPELINE / f"{src.name}.json", dst / "policy.json")
    return dst


def _refresh_actor(folder: Path) -> None:
    """actor.npz re-stamped with the current model.zip's SHA-256 (as someone planting a file could do)."""
    actor = MLPActor.load(folder / ACTOR_FILE)
    from dataclasses import replace

    replace(actor, source_sha256=file_sha256(folder / "model.zip")).save(folder / ACTOR_FILE)


def _observations(env_id: str = TRACK, n: int = 6) -> np.ndarray:
    env = gym.make(env_id)
    return np.stack([env.reset(seed=s)[0] for s in range(n)])


# ==== item 8: no pickle runs =========================================================================================
@pytest.mark.parametrize("field", ["policy_class", "observation_space", "action_space", "lr_schedule",
                                   "clip_range", "ep_info_buffer"])
@pytest.mark.parametrize("actor", ["missing", "stale"])
def test_loading_an_agent_never_runs_a_pickle_planted_in_model_zip(tmp_path, field, actor):
    """With actor.npz missing or stale the network comes from model.zip: rebuilt from its JSON record and its
    weights, the planted pickle is never run, and the agent acts exactly as the shipped one."""
    folder = _copy_agent(PLAIN, tmp_path / "agent")
    marker = tmp_path / "marker"
    _plant_in_model(folder / "model.zip", field, marker)
    if actor == "missing":
        (folder / ACTOR_FILE).unlink()
    env = gym.make(TRACK)
    with pytest.warns(RuntimeWarning, match="was not taken from") if actor == "stale" else _no_warning():
        agent = AgentPolicy.load(folder, env=env)
    assert not marker.exists(), "loading the agent ran a pickle planted in model.zip"
    assert isinstance(agent.model, InferenceModel)
    obs = _observations()
    shipped = AgentPolicy.load(PLAIN, env=env)
    np.testing.assert_array_equal(agent.predict(obs)[0], shipped.predict(obs)[0])
    assert not marker.exists()


class _no_warning:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.mark.parametrize("field", ["policy_class", "observation_space", "clip_range"])
def test_trainable_and_stochastic_loads_never_run_a_planted_pickle(tmp_path, field):
    """load(trainable=True) rebuilds the whole PPO from the record, and a stochastic action (torch, with a
    fresh actor.npz) builds the network from it: neither runs the planted pickle."""
    import torch as th

    folder = _copy_agent(PLAIN, tmp_path / "agent")
    marker = tmp_path / "marker"
    _plant_in_model(folder / "model.zip", field, marker)
    _refresh_actor(folder)
    env = gym.make(TRACK)
    obs = _observations()
    agent = AgentPolicy.load(folder, env=env)
    assert isinstance(agent.model, ActorModel)
    th.manual_seed(0)
    a = agent.predict(obs, deterministic=False)[0]
    assert not marker.exists(), "a stochastic action ran a pickle planted in model.zip"
    th.manual_seed(0)
    np.testing.assert_array_equal(a, AgentPolicy.load(PLAIN, env=env).predict(obs, deterministic=False)[0])
    full = AgentPolicy.load(folder, env=env, trainable=True)
    assert not marker.exists(), "load(trainable=True) ran a pickle planted in model.zip"
    from stable_baselines3 import PPO

    assert isinstance(full.model, PPO) and full.model.num_timesteps == 1003520
    assert full.model.clip_range(1.0) == pytest.approx(0.2) and full.model.n_steps == 256
    np.testing.assert_array_equal(full.predict(obs)[0], agent.predict(obs)[0])


def test_an_off_policy_agent_loads_whole_with_the_train_freq_policy_json_records(tmp_path):
    """SAC's model.zip holds train_freq only as a pickle: AgentPolicy.save records it, and a whole (trainable)
    load without that record is refused with what to do, while loading for acting still works."""
    from stable_baselines3 import SAC

    from agents.features import FeatureMap, TaskScaledFeaturesWrapper

    env = gym.make(TRACK, **SHORT)
    model = SAC("MlpPolicy", TaskScaledFeaturesWrapper(gym.make(TRACK, **SHORT)), seed=0, device="cpu",
                train_freq=(3, "step"), learning_starts=7, policy_kwargs={"net_arch": [8]})
    AgentPolicy(model, env=env, features=FeatureMap("task_scaled")).save(tmp_path / "a", "sac")
    assert json.loads((tmp_path / "a" / "policy.json").read_text())["train_freq"] == [3, "step"]
    full = AgentPolicy.load(tmp_path / "a", env=env, trainable=True).model
    assert isinstance(full, SAC) and full.train_freq.frequency == 3 and full.learning_starts == 7
    _edit_meta(tmp_path / "a", train_freq=_DROP)
    with pytest.raises(ValueError, match="train_freq is stored only as a pickle.*trainable=False"):
        AgentPolicy.load(tmp_path / "a", env=env, trainable=True)
    assert isinstance(AgentPolicy.load(tmp_path / "a", env=env).model, ActorModel)


def test_a_policy_class_outside_the_allow_list_is_refused(tmp_path):
    folder = _copy_agent(PLAIN, tmp_path / "agent")
    (folder / ACTOR_FILE).unlink()

    def change(data):
        data["policy_class"]["__module__"] = "evil.module"

    _rewrite_zip(folder / "model.zip", change)
    with pytest.raises(ValueError, match=r"model.zip.*policy class evil.module.ActorCriticPolicy is not one"):
        AgentPolicy.load(folder, env=gym.make(TRACK))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A 512-step PPO run (VecNormalize of the rewards), its checkpoint as `uwmanip train` saves it."""
    return train_tiny_ppo(tmp_path_factory.mktemp("tiny"))


def _run_copy(run: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "runs" / run.name
    shutil.copytree(run, dst)
    return dst


def test_the_checkpoint_holds_no_pickle_resume_reads(tiny_run):
    ck = tiny_run / "checkpoint"
    assert (ck / "vecnormalize.npz").is_file() and not (ck / "vecnormalize.pkl").exists()
    with np.load(ck / "vecnormalize.npz", allow_pickle=False) as z:
        assert bool(z["norm_reward"]) and not bool(z["norm_obs"]) and float(z["ret_count"]) > 512


def test_resume_never_runs_a_pickle_planted_in_the_checkpoint(tiny_run, tmp_path):
    """A pickle in checkpoint/model.zip is never read (the model is built from config.yml and takes the file's
    weights); an old-format vecnormalize.pkl is refused, not unpickled."""
    from agents.train import train

    run = _run_copy(tiny_run, tmp_path)
    marker = tmp_path / "marker"
    _plant_in_model(run / "checkpoint" / "model.zip", "policy_class", marker)
    _plant_in_model(run / "checkpoint" / "model.zip", "lr_schedule", marker)
    train(resume=run, timesteps=768, progress=False, command="resume")
    assert not marker.exists(), "resume ran a pickle planted in checkpoint/model.zip"
    assert json.loads((run / "run.json").read_text())["timesteps"] == 768

    (run / "checkpoint" / "vecnormalize.npz").unlink()
    (run / "checkpoint" / "vecnormalize.pkl").write_bytes(_planted(marker))
    with pytest.raises(ValueError, match="vecnormalize.pkl is a pickle written by an older uwmanip version; "
                                         "--resume no longer unpickles"):
        train(resume=run, timesteps=1024, progress=False, command="resume")
    assert not marker.exists(), "resume ran a pickle planted in checkpoint/vecnormalize.pkl"


# ==== item 10: a model.zip of another agent ==========================================================================
@pytest.mark.parametrize("copied", [("model.zip",), ("model.zip", ACTOR_FILE)], ids=["model", "model-and-actor"])
def test_a_model_of_another_agent_is_refused_with_what_is_wrong(tmp_path, copied):
    """The residual agent's model.zip (21 inputs) in the plain agent's folder (task-scaled features of the full
    observation: 24): said as such, never as advice to make the env encoder-only."""
    import warnings

    folder = _copy_agent(PLAIN, tmp_path / "agent")
    for name in copied:
        shutil.copyfile(RESIDUAL / name, folder / name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)        # the stale actor.npz of the first case
        with pytest.raises(ValueError, match=r"takes inputs of size 21, but its settings give 24.*not this "
                                             r"agent's") as err:
            AgentPolicy.load(folder, env=gym.make(TRACK))
    assert "encoder_only=True" not in str(err.value) and str(folder) in str(err.value)


def test_the_layout_is_read_from_policy_json_and_checked_against_the_network(tmp_path):
    """An agent trained on encoder-only observations records it; the advice to make the env encoder-only comes
    only from that record, and a record that does not fit the network is refused."""
    from stable_baselines3 import PPO

    from agents.features import FeatureMap, TaskScaledFeaturesWrapper

    enc = gym.make(TRACK, encoder_only=True, **SHORT)
    model = PPO("MlpPolicy", TaskScaledFeaturesWrapper(gym.make(TRACK, encoder_only=True, **SHORT)), seed=0,
                device="cpu", policy_kwargs={"net_arch": [8]})
    AgentPolicy(model, env=enc, features=FeatureMap("task_scaled")).save(tmp_path / "a", "ppo")
    meta = json.loads((tmp_path / "a" / "policy.json").read_text())
    assert meta["encoder_only"] is True
    with pytest.raises(ValueError, match="make the env with encoder_only=True"):
        AgentPolicy.load(tmp_path / "a", env=gym.make(TRACK))
    assert AgentPolicy.load(tmp_path / "a", env=enc).expected_layout.encoder_only
    (tmp_path / "a" / "policy.json").write_text(json.dumps({**meta, "encoder_only": False}))
    with pytest.raises(ValueError, match="takes inputs of size 21, but its settings give 24"):
        AgentPolicy.load(tmp_path / "a", env=gym.make(TRACK))


# ==== item 11: every field checked at load ===========================================================================
def _edit_meta(folder: Path, **changes) -> None:
    meta = json.loads((folder / "policy.json").read_text())
    for key, value in changes.items():
        if value is _DROP:
            meta.pop(key)
        else:
            meta[key] = value
    (folder / "policy.json").write_text(json.dumps(meta))


_DROP = object()


@pytest.mark.parametrize("changes, message", [
    ({"clip_obs": -1}, "clip_obs must be a number > 0"),
    ({"clip_obs": "abc"}, "clip_obs must be a number > 0"),
    ({"epsilon": "abc"}, "epsilon must be a number > 0"),
    ({"epsilon": -1e-8}, "epsilon must be a number > 0"),
    ({"residual": ["TSMC+DOB", "0.1"]}, "residual scale must be a number > 0"),
    ({"residual": ["TSMC+DOB"]}, r"residual must be null or \[controller name, scale\]"),
    ({"residual": ["LQR", 0.1]}, "residual controller must be one of"),
    ({"clip_obs": _DROP}, r"lacks \['clip_obs'\]"),
    ({"algo": _DROP}, r"lacks \['algo'\]"),
    ({"algo": "a2c"}, "algo must be one of"),
    ({"features": "yes"}, "features must be true, false or a mapping"),
    ({"features": {"kind": "task_scaled", "e_fine": "abc"}}, "feature e_fine must be a number > 0"),
    ({"frame_stack": 0}, "frame_stack must be an integer"),
    ({"observer": {"alpha": 2.0, "gain": 1}}, "observer must be null or"),
    ({"normalized_obs": "yes"}, "normalized_obs must be true or false"),
    ({"encoder_only": "no"}, "encoder_only must be true or false"),
], ids=lambda v: str(v) if not isinstance(v, dict) else "-".join(f"{k}={v[k] if v[k] is not _DROP else 'missing'}"
                                                                for k in v))
def test_every_policy_json_field_of_the_format_before_the_pipeline_is_checked_at_load(tmp_path, changes, message):
    folder = _copy_agent(RESIDUAL, tmp_path / "agent", before_pipeline=True)
    AgentPolicy.load(folder, env=gym.make(TRACK))                    # as it is, it loads
    _edit_meta(folder, **changes)
    with pytest.raises(ValueError, match=message) as err:
        AgentPolicy.load(folder, env=gym.make(TRACK))
    assert "policy.json" in str(err.value)


_RESIDUAL_STAGES = [{"stage": "residual", "controller": "TSMC+DOB", "scale": 0.1},
                    {"stage": "features", "kind": "errors"},
                    {"stage": "normalize", "clip_obs": 10.0, "epsilon": 1e-08}]


def _with(index: int, **changes) -> list[dict]:
    stages = [dict(s) for s in _RESIDUAL_STAGES]
    stages[index].update(changes)
    return stages


@pytest.mark.parametrize("changes, message", [
    ({"pipeline": _with(2, clip_obs=-1)}, "clip_obs must be a number > 0"),
    ({"pipeline": _with(2, epsilon="abc")}, "epsilon must be a number > 0"),
    ({"pipeline": _with(2, clip=5)}, r"normalize: unknown settings \['clip'\]"),
    ({"pipeline": _with(0, scale="0.1")}, "residual scale must be a number > 0"),
    ({"pipeline": _with(0, controller="LQR")}, "residual controller must be one of"),
    ({"pipeline": _with(1, kind="yes")}, "feature kind must be one of"),
    ({"pipeline": _with(1, kind="task_scaled", e_fine="abc")}, "feature e_fine must be a number > 0"),
    ({"pipeline": _with(1, e_fine=0.02)}, "the error features have no scales"),
    ({"pipeline": _RESIDUAL_STAGES + [{"stage": "frame_stack", "frames": 0}]}, "frame_stack must be an integer"),
    ({"pipeline": _RESIDUAL_STAGES[:2] + [{"stage": "low_pass", "alpha": 0.3}]}, "filters a plain agent's action"),
    ({"pipeline": [_RESIDUAL_STAGES[1], {"stage": "observer", "gain": 1}]}, r"observer: unknown settings \['gain'\]"),
    ({"pipeline": _RESIDUAL_STAGES + [{"stage": "vision"}]}, "each stage must be"),
    ({"pipeline": _RESIDUAL_STAGES[::-1]}, "must come once each, in the order"),
    ({"pipeline": {"stage": "features"}}, "pipeline must be a list"),
    ({"pipeline": _DROP}, r"lacks \['pipeline'\]"),
    ({"clip_obs": 10.0}, r"both pipeline and the keys \['clip_obs'\]"),
    ({"normalized_obs": False}, "normalized_obs is false, but the pipeline has the normalize stage"),
    ({"encoder_only": "no"}, "encoder_only must be true or false"),
    ({"n_joints": 9}, "n_joints must be an integer from 1 to 8"),
    ({"n_joints": True}, "n_joints must be an integer from 1 to 8"),
], ids=lambda v: str(v) if not isinstance(v, dict) else "-".join(f"{k}={v[k] if v[k] is not _DROP else 'missing'}"
                                                                for k in v))
def test_every_field_of_the_pipeline_is_checked_at_load(tmp_path, changes, message):
    folder = _copy_agent(RESIDUAL, tmp_path / "agent")
    assert json.loads((folder / "policy.json").read_text())["pipeline"] == _RESIDUAL_STAGES
    _edit_meta(folder, **changes)
    with pytest.raises(ValueError, match=message) as err:
        AgentPolicy.load(folder, env=gym.make(TRACK))
    assert "policy.json" in str(err.value)


def test_an_agent_loads_only_onto_the_joint_count_it_was_trained_for(tmp_path):
    """policy.json's n_joints (absent: the paper arm's 3) is the layout the network is checked against."""
    folder = _copy_agent(RESIDUAL, tmp_path / "agent")
    _edit_meta(folder, n_joints=4)
    with pytest.raises(ValueError, match="network takes inputs of size"):
        AgentPolicy.load(folder, env=gym.make(TRACK))


@pytest.mark.parametrize("arrays, message", [
    ({"mean": np.zeros(21), "var": -np.ones(21)}, "var must be >= 0"),
    ({"mean": np.zeros(21)}, "mean and var"),
    ({"mean": np.full(21, np.nan), "var": np.ones(21)}, "finite floats"),
    ({"mean": np.zeros(20), "var": np.ones(20)}, r"shape \(20,\).*another agent's"),
    ({"mean": np.zeros((21, 1)), "var": np.ones((21, 1))}, "1-D"),
], ids=["negative-var", "no-var", "nan", "size", "2-d"])
def test_the_observation_statistics_are_checked_at_load(tmp_path, arrays, message):
    folder = _copy_agent(RESIDUAL, tmp_path / "agent")
    np.savez(folder / "obs_rms.npz", **arrays)
    with pytest.raises(ValueError, match=message):
        AgentPolicy.load(folder, env=gym.make(TRACK))


def _actor_arrays(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / ACTOR_FILE) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("change", [
    {"activations": np.asarray("tanh")},
    {"squash": np.asarray("no")},
    {"W0": np.ones(3)},
    {"source_sha256": np.asarray(1.0)},
    {"action_low": np.full(3, -np.inf, dtype=np.float32)},
    {"format": np.asarray([1, 1])},
], ids=["0-d-activations", "string-squash", "1-d-weights", "numeric-sha", "infinite-bounds", "format"])
def test_a_malformed_actor_file_falls_back_to_torch_with_a_warning(tmp_path, change):
    """Whatever is wrong in actor.npz, loading says so (a RuntimeWarning naming the file) and acts through the
    network of model.zip, exactly as the shipped agent."""
    folder = _copy_agent(PLAIN, tmp_path / "agent")
    arrays = {**_actor_arrays(folder), **change}
    np.savez(folder / ACTOR_FILE, **arrays)
    with pytest.raises(ValueError, match="not a readable actor file"):
        MLPActor.load(folder / ACTOR_FILE)
    with pytest.warns(RuntimeWarning, match="not a readable actor file"):
        agent = AgentPolicy.load(folder, env=gym.make(TRACK))
    assert isinstance(agent.model, InferenceModel)
    obs = _observations()
    np.testing.assert_array_equal(agent.predict(obs)[0],
                                  AgentPolicy.load(PLAIN, env=gym.make(TRACK)).predict(obs)[0])


def test_a_broken_exported_folder_does_not_break_the_list_of_agents(tmp_path):
    from agents.pretrained import SHIPPED_AGENTS, PretrainedAgents

    root = tmp_path / "pretrained"
    root.mkdir()
    (root / "broken").mkdir()
    (root / "broken" / "policy.json").write_text("{not json")
    (root / "nameless").mkdir()
    (root / "nameless" / "policy.json").write_text(json.dumps({"algo": "ppo"}))
    with pytest.warns(RuntimeWarning, match="is ignored"):
        agents = PretrainedAgents(root, SHIPPED_AGENTS)
    assert list(agents) == list(SHIPPED_AGENTS.values())


def test_export_refuses_an_agent_whose_policy_json_would_not_load(tmp_path, monkeypatch):
    import agents.pretrained
    from agents.export import export_policy

    root = tmp_path / "pretrained"
    root.mkdir()
    monkeypatch.setattr(agents.pretrained, "PRETRAINED_DIR", root)
    src = _copy_agent(RESIDUAL, tmp_path / "best")
    _edit_meta(src, pipeline=_with(2, clip_obs=-1))
    with pytest.raises(ValueError, match="clip_obs must be a number > 0"):
        export_policy(src, "mine", {"env_id": TRACK, "name": "x"})
    assert list(root.iterdir()) == []


# ==== item 12: resume and config errors are messages ================================================================
def _resume_cli(run: Path, capsys, timesteps: int = 1024) -> str:
    assert cli.main(["train", "--resume", str(run), "--timesteps", str(timesteps), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("uwmanip train: resume")
    return err


def test_resume_with_a_checkpoint_of_another_algorithm_says_so(tiny_run, tmp_path, capsys):
    from stable_baselines3 import SAC

    from agents.features import TaskScaledFeaturesWrapper

    run = _run_copy(tiny_run, tmp_path)
    SAC("MlpPolicy", TaskScaledFeaturesWrapper(gym.make(TRACK, **SHORT)), device="cpu",
        policy_kwargs={"net_arch": [16, 16]}).save(run / "checkpoint" / "model.zip")
    before = (run / "run.json").read_text()
    assert "holds a SAC model, not the PPO model" in _resume_cli(run, capsys)
    assert (run / "run.json").read_text() == before, "a refused resume leaves the run as it was"


def test_resume_with_a_network_that_does_not_fit_the_config_says_so(tiny_run, tmp_path, capsys):
    """Found only when the weights are loaded into the run's model: still a message, and the run untouched."""
    from stable_baselines3 import PPO

    from agents.features import TaskScaledFeaturesWrapper

    run = _run_copy(tiny_run, tmp_path)
    PPO("MlpPolicy", TaskScaledFeaturesWrapper(gym.make(TRACK, **SHORT)), device="cpu",
        policy_kwargs={"net_arch": [8]}).save(run / "checkpoint" / "model.zip")
    before = (run / "run.json").read_text()
    assert "weights do not fit this PPO model" in _resume_cli(run, capsys)
    assert (run / "run.json").read_text() == before


@pytest.mark.parametrize("damage, message", [
    (lambda ck: (ck / "model.zip").write_bytes((ck / "model.zip").read_bytes()[:2000]),
     "model.zip is not a readable SB3 model file"),
    (lambda ck: (ck / "vecnormalize.npz").write_bytes(b"garbage"), "vecnormalize.npz is not a readable"),
    (lambda ck: np.savez(ck / "vecnormalize.npz", format=1, norm_obs=False, norm_reward=True, clip_obs=10.0,
                         clip_reward=10.0, gamma=0.99, epsilon=1e-8, ret_mean=0.0, ret_var=-1.0, ret_count=5.0),
     "ret_var must be >= 0"),
    (lambda ck: (ck / "vecnormalize.npz").unlink(), "lacks vecnormalize.npz"),
], ids=["truncated-model", "corrupt-statistics", "negative-variance", "missing-statistics"])
def test_resume_from_a_damaged_checkpoint_says_which_file(tiny_run, tmp_path, capsys, damage, message):
    from agents.train import plan_run

    run = _run_copy(tiny_run, tmp_path)
    damage(run / "checkpoint")
    assert message in _resume_cli(run, capsys)
    with pytest.raises(ValueError, match=message):
        plan_run(resume=run, timesteps=1024)


@pytest.mark.parametrize("key, value, message", [
    ("seed", "zero", "seed must be an integer >= 0"),
    ("algo", "a2c", "algo must be one of"),
    ("validation_seeds", [], "validation_seeds must be a non-empty list"),
    ("eval_history", [{"return": 1.0}], "eval_history must be a list of evaluations"),
    ("residual", ["TSMC+DOB", "0.1"], "residual must be null or"),
])
def test_resume_checks_run_json(tiny_run, tmp_path, key, value, message):
    from agents.train import plan_run

    run = _run_copy(tiny_run, tmp_path)
    meta = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**meta, key: value}))
    with pytest.raises(ValueError, match=message):
        plan_run(resume=run, timesteps=1024)


@pytest.mark.parametrize("algo, line, message", [
    ("ppo", "n_envs: -1", "n_envs must be an integer >= 1, got -1"),
    ("ppo", "n_envs: true", "n_envs must be an integer >= 1, got True"),
    ("ppo", "n_steps: 0", "n_steps must be an integer >= 1"),
    ("ppo", "batch_size: 1", "batch_size must be an integer >= 2"),
    ("ppo", "gamma: 2", r"gamma must be a number in \(0.0, 1.0\]"),
    ("ppo", "learning_rate: -0.001", "learning_rate must be a number > 0"),
    ("ppo", "clip_range: 0", "clip_range must be a number > 0"),
    ("ppo", "policy: CnnPolicy", "policy must be one of"),
    ("ppo", "normalize: \"dict(clip_obs=-1)\"", "normalize: clip_obs must be a number > 0"),
    ("ppo", "normalize: \"dict(norm_ob=True)\"", r"normalize: unknown keys \['norm_ob'\]"),
    ("ppo", "policy_kwargs: \"dict(net_arch=[0])\"", "net_arch must be a list of layer sizes"),
    ("sac", "buffer_size: 0", "buffer_size must be an integer >= 1"),
    ("sac", "tau: 0", "tau must be a number in"),
    ("sac", "ent_coef: auto_x", "ent_coef must be"),
    ("sac", "gradient_steps: 0", "gradient_steps must be an integer >= 1 or -1"),
    ("td3", "policy_delay: 0", "policy_delay must be an integer >= 1"),
    ("td3", "noise_type: ornstein", "noise_type must be null or 'normal'"),
])
def test_load_config_refuses_nonsense_values(tmp_path, algo, line, message):
    path = tmp_path / "c.yml"
    path.write_text(f"{TRACK}:\n  n_timesteps: 1000\n  {line}\n")
    with pytest.raises(ValueError, match=message) as err:
        load_config(algo, TRACK, path)
    assert str(path) in str(err.value)


def test_load_config_accepts_the_edge_values(tmp_path):
    path = tmp_path / "c.yml"
    path.write_text(f"{TRACK}:\n  n_timesteps: 1\n  n_envs: 1\n  gamma: 1.0\n  gradient_steps: -1\n"
                    "  ent_coef: auto_0.1\n  learning_starts: 0\n")
    cfg = load_config("sac", TRACK, path)
    assert cfg.gradient_steps == -1 and cfg.ent_coef == "auto_0.1"
