"""The package as installed, not the repo: shipped data files, one version string, numba's cache on a read-only
install, and the contracts of the policies (non-finite observations, the agents' observation layout)."""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import stat
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = Path(uwmanip_gym.__file__).resolve().parent


# ---- numba's cache on a read-only install ---------------------------------------------------------------------
def _read_only_runner() -> list[str]:
    """A command prefix under which permission bits hold: root ignores them unless CAP_DAC_OVERRIDE is dropped."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: cannot make a folder read-only for this process")
    return ["setpriv", "--bounding-set", "-dac_override"]


def _make_read_only(path: Path) -> None:
    for p in [path, *path.rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _make_writable(path: Path) -> None:
    for p in [path, *path.rglob("*")]:
        p.chmod(p.stat().st_mode | stat.S_IWUSR)


STEP_SCRIPT = """
import warnings
warnings.simplefilter("always")
import gymnasium as gym
import numpy as np
import uwmanip_gym
import uwmanip_gym.envs
assert uwmanip_gym.__file__.startswith({site!r}), uwmanip_gym.__file__
env = gym.make("UWManip-Track-v0")
env.reset(seed=0)
obs, reward, *_ = env.step(np.zeros(3, dtype=np.float32))
if {vector!r}:
    venv = gym.make_vec("UWManip-Track-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    venv.step(np.zeros((2, 3), dtype=np.float32))
print("stepped", float(reward))
"""


@pytest.fixture
def read_only_install(tmp_path):
    """A read-only copy of uwmanip_gym (as in a read-only site-packages), a read-only HOME and a writable TMPDIR."""
    site, home, tmp = tmp_path / "site", tmp_path / "home", tmp_path / "tmp"
    shutil.copytree(PACKAGE_DIR, site / "uwmanip_gym", ignore=shutil.ignore_patterns("__pycache__"))
    home.mkdir()
    tmp.mkdir()
    _make_read_only(site)
    _make_read_only(home)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_", "PYTHON"))}
    env.update(HOME=str(home), TMPDIR=str(tmp), PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1")
    yield site, tmp, env
    _make_writable(site)
    _make_writable(home)


def test_import_and_step_work_from_a_read_only_install_without_a_writable_home(read_only_install):
    site, tmp, env = read_only_install
    result = subprocess.run([*_read_only_runner(), sys.executable, "-c", STEP_SCRIPT.format(site=str(site),
                                                                                             vector=True)],
                            env=env, capture_output=True, text=True, timeout=300, cwd=tmp)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "stepped" in result.stdout
    warned = [line for line in result.stderr.splitlines() if "numba" in line and "cache" in line]
    assert len(warned) == 1, result.stderr[-3000:]
    # the compiled kernels were cached in a private folder under TMPDIR
    cache_dirs = [p for p in tmp.iterdir() if p.name.startswith("uwmanip-gym-numba-cache")]
    assert len(cache_dirs) == 1 and any(cache_dirs[0].rglob("*.nbi"))
    assert stat.S_IMODE(cache_dirs[0].stat().st_mode) == 0o700


def test_import_runs_uncached_when_no_folder_at_all_is_writable(read_only_install):
    """tempfile raises FileNotFoundError when no temporary folder is writable: the kernels then run uncached."""
    site, tmp, env = read_only_install
    script = ("import tempfile\n"
              "def _none(*a, **k):\n"
              "    raise FileNotFoundError('No usable temporary directory found')\n"
              "tempfile.gettempdir = tempfile.mkdtemp = _none\n"
              + STEP_SCRIPT.format(site=str(site), vector=False))        # the single env: compiled alone here
    result = subprocess.run([*_read_only_runner(), sys.executable, "-c", script], env=env, capture_output=True,
                            text=True, timeout=300, cwd=tmp)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "stepped" in result.stdout
    warned = [line for line in result.stderr.splitlines() if "numba" in line and "uncached" in line]
    assert len(warned) == 1, result.stderr[-3000:]
    assert not list(tmp.iterdir())


def test_a_user_set_numba_cache_dir_is_left_alone(read_only_install, tmp_path):
    site, tmp, env = read_only_install
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    script = ("import os, warnings\nwarnings.simplefilter('error')\nimport numba, uwmanip_gym\n"
              "print(os.environ['NUMBA_CACHE_DIR'], numba.config.CACHE_DIR)")
    result = subprocess.run([*_read_only_runner(), sys.executable, "-c", script], env=env, capture_output=True,
                            text=True, timeout=300, cwd=tmp)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.split() == [str(tmp_path / "mine")] * 2


@pytest.mark.parametrize("how", ["mode 0777", "symlink"])
def test_a_user_cache_folder_others_can_write_is_not_used(read_only_install, tmp_path, how):
    """numba loads the pickles of its cache: with the package's own folder read-only, a ~/.cache/numba that
    another user can write (or a link to elsewhere) is passed over for a private folder, as compiled NMPCs are."""
    site, tmp, env = read_only_install
    home = tmp_path / "home2"
    (home / ".cache").mkdir(parents=True)
    if how == "symlink":
        (tmp_path / "elsewhere").mkdir(mode=0o700)
        (home / ".cache" / "numba").symlink_to(tmp_path / "elsewhere")
    else:
        (home / ".cache" / "numba").mkdir()
        (home / ".cache" / "numba").chmod(0o777)
    env["HOME"] = str(home)
    script = ("import os, warnings\nwarnings.simplefilter('always')\nimport uwmanip_gym\n"
              "print(os.environ['NUMBA_CACHE_DIR'])")
    result = subprocess.run([*_read_only_runner(), sys.executable, "-c", script], env=env, capture_output=True,
                            text=True, timeout=300, cwd=tmp)
    assert result.returncode == 0, result.stderr[-3000:]
    assert Path(result.stdout.strip()).parent == tmp and "is not a private folder" in result.stderr


def test_a_normal_import_does_not_warn_about_the_cache():
    result = subprocess.run([sys.executable, "-W", "error", "-c", "import uwmanip_gym"], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]


# ---- the wheel and the sdist ship the data files ----------------------------------------------------------------
SOURCE_IGNORE = shutil.ignore_patterns(".git", ".venv", "venv", "build", "dist", "runs", "results", "__pycache__",
                                       "*.egg-info", ".pytest_cache", "*.pyc", ".ipynb_checkpoints")


def copy_source(dst: Path) -> Path:
    """A copy of the source tree without build products, venvs or runs (a build in the tree would leave build/)."""
    shutil.copytree(ROOT, dst, ignore=SOURCE_IGNORE)
    return dst


def build_wheel(src: Path, out: Path, python: str = sys.executable) -> Path:
    """``pip wheel --no-deps`` of src into out; the build backend comes from the running venv when it has one."""
    try:                                               # pyproject's build-system: setuptools>=68
        own_backend = int(importlib.metadata.version("setuptools").split(".")[0]) >= 68
    except (importlib.metadata.PackageNotFoundError, ValueError):
        own_backend = False
    isolation = ["--no-build-isolation"] if own_backend else []     # no index needed, and faster
    result = subprocess.run([python, "-m", "pip", "wheel", "--no-deps", *isolation, "-q", str(src), "-w", str(out)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    wheels = list(out.glob("uwmanip_gym-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def shipped_data_files() -> set[str]:
    """The data files the package must ship, as paths inside the wheel: every file of every agent in the
    manifest, and every hyperparameter file."""
    from agents.pretrained import SHIPPED_AGENTS, shipped_files

    files = {f"agents/pretrained/{name}/{f}" for name in SHIPPED_AGENTS for f in shipped_files(name)}
    files |= {str(p.relative_to(ROOT)) for p in (ROOT / "agents" / "hyperparams").rglob("*.yml")}
    return files


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("build")
    src = copy_source(tmp / "src")
    wheel = build_wheel(src, tmp / "dist")
    pytest.importorskip("setuptools", minversion="68")
    result = subprocess.run([sys.executable, "-c", "import sys; from setuptools import build_meta; "
                             "print(build_meta.build_sdist(sys.argv[1]))", str(tmp / "sdist")],
                            cwd=src, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    sdist = tmp / "sdist" / result.stdout.split()[-1]
    return wheel, sdist


def test_the_wheel_ships_the_agents_and_the_hyperparameters(built):
    wheel, _ = built
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = shipped_data_files() - names
    assert not missing, f"the wheel lacks {sorted(missing)}"
    assert "uwmanip_gym/py.typed" in names and "uwmanip/cli.py" in names
    assert not any(n.startswith("tests/") for n in names)


def test_the_sdist_ships_the_agents_and_the_hyperparameters(built):
    import tarfile

    _, sdist = built
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    missing = shipped_data_files() - names
    assert not missing, f"the sdist lacks {sorted(missing)}"


def test_the_manifest_lists_exactly_the_agent_folders():
    """A shipped agent is in SHIPPED_AGENTS (and so in the wheel); its policy.json names the same key."""
    from agents.pretrained import PRETRAINED_DIR, SHIPPED_AGENTS, shipped_files

    folders = {p.parent.name for p in PRETRAINED_DIR.glob("*/policy.json")}
    assert folders == set(SHIPPED_AGENTS)
    for name, key in SHIPPED_AGENTS.items():
        meta = json.loads((PRETRAINED_DIR / name / "policy.json").read_text())
        assert (meta["env_id"], meta["name"]) == key
        assert all((PRETRAINED_DIR / name / f).is_file() for f in shipped_files(name))
        # (agents exported before policy.json had "normalized_obs" were all trained on normalised observations)
        assert (PRETRAINED_DIR / name / "obs_rms.npz").is_file() == meta.get("normalized_obs", True)


# ---- a missing shipped agent is an error, never an omission -----------------------------------------------------
def _agents_tree(root: Path, drop: dict[str, list[str] | None]) -> Path:
    """A copy of agents/pretrained/ under root, without the files in drop (folder -> files; None: the folder)."""
    from agents.pretrained import PRETRAINED_DIR

    shutil.copytree(PRETRAINED_DIR, root)
    for folder, files in drop.items():
        if files is None:
            shutil.rmtree(root / folder)
        else:
            for f in files:
                (root / folder / f).unlink()
    return root


def test_pretrained_always_lists_the_shipped_agents(tmp_path):
    from agents import PRETRAINED, SHIPPED_AGENTS
    from agents.pretrained import PretrainedAgents

    assert list(PRETRAINED)[:len(SHIPPED_AGENTS)] == list(SHIPPED_AGENTS.values())
    broken = PretrainedAgents(tmp_path / "empty", SHIPPED_AGENTS)
    assert list(broken) == list(SHIPPED_AGENTS.values())
    assert all(key in broken for key in SHIPPED_AGENTS.values())


@pytest.mark.parametrize("folder, files", [("track_ppo", ["model.zip"]), ("track_ppo", ["policy.json"]),
                                           ("track_ppo_residual_tsmc_dob", ["obs_rms.npz", "policy.json"]),
                                           ("track_ppo", None)], ids=["model", "meta", "stats-and-meta", "folder"])
def test_a_missing_shipped_agent_file_is_a_clear_error(tmp_path, folder, files):
    from agents.pretrained import SHIPPED_AGENTS, MissingAgentError, PretrainedAgents

    agents = PretrainedAgents(_agents_tree(tmp_path / "pretrained", {folder: files}), SHIPPED_AGENTS)
    with pytest.raises(MissingAgentError, match="reinstall") as err:
        agents[SHIPPED_AGENTS[folder]]
    assert all(f in str(err.value) for f in files or ["folder"]) and folder in str(err.value)
    with pytest.raises(MissingAgentError):
        dict(agents.items())
    other = next(name for name in SHIPPED_AGENTS if name != folder)
    assert agents[SHIPPED_AGENTS[other]].name == other


def test_an_agent_acting_on_raw_features_ships_without_observation_statistics():
    """The task-scaled agents normalise nothing: they ship model.zip and policy.json only, and a shipped agent
    trained on normalised observations ships obs_rms.npz (checked against each policy.json)."""
    from agents.pretrained import PRETRAINED_DIR, SHIPPED_AGENTS, UNNORMALISED_AGENTS, shipped_files

    assert UNNORMALISED_AGENTS <= set(SHIPPED_AGENTS)
    for name in SHIPPED_AGENTS:
        meta = json.loads((PRETRAINED_DIR / name / "policy.json").read_text())
        normalised = meta.get("normalized_obs", True)      # older policy.json files: always normalised
        assert (name not in UNNORMALISED_AGENTS) == normalised
        assert ("obs_rms.npz" in shipped_files(name)) == normalised


def test_a_policy_json_that_names_another_agent_is_an_error(tmp_path):
    from agents.pretrained import SHIPPED_AGENTS, MissingAgentError, PretrainedAgents

    root = _agents_tree(tmp_path / "pretrained", {})
    meta_file = root / "track_ppo" / "policy.json"
    meta_file.write_text(json.dumps({**json.loads(meta_file.read_text()), "name": "sac"}))
    with pytest.raises(MissingAgentError, match="describes agent"):
        PretrainedAgents(root, SHIPPED_AGENTS)[SHIPPED_AGENTS["track_ppo"]]


def test_an_exported_agent_is_listed_after_the_shipped_ones(tmp_path):
    from agents.pretrained import SHIPPED_AGENTS, PretrainedAgents

    root = _agents_tree(tmp_path / "pretrained", {})
    shutil.copytree(root / "track_ppo", root / "my_sac")
    meta_file = root / "my_sac" / "policy.json"
    meta_file.write_text(json.dumps({**json.loads(meta_file.read_text()), "name": "sac"}))
    agents = PretrainedAgents(root, SHIPPED_AGENTS)
    assert list(agents)[-1] == ("UWManip-Track-v0", "sac") and agents[("UWManip-Track-v0", "sac")] == root / "my_sac"


@pytest.fixture
def install_without_agents(tmp_path):
    """agents and baselines as a wheel without its data files would install them (uwmanip_gym from the venv)."""
    site = tmp_path / "site"
    shutil.copytree(ROOT / "baselines", site / "baselines", ignore=SOURCE_IGNORE)
    shutil.copytree(ROOT / "agents", site / "agents", ignore=shutil.ignore_patterns("__pycache__", "pretrained"))
    env = dict(os.environ, PYTHONPATH=str(site))
    return site, env


def test_an_install_without_the_agent_files_fails_loudly(install_without_agents, tmp_path):
    site, env = install_without_agents
    script = ("import agents\n"
              f"assert agents.__file__.startswith({str(site)!r})\n"
              "print(sorted(agents.PRETRAINED))\n"
              "agents.load_pretrained('UWManip-Track-v0', 'ppo')\n")
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300,
                            cwd=tmp_path)
    assert result.returncode != 0
    assert "MissingAgentError" in result.stderr and "reinstall" in result.stderr, result.stderr[-3000:]
    assert "('UWManip-Track-v0', 'ppo')" in result.stdout


def test_compare_fails_loudly_instead_of_dropping_the_missing_agents(install_without_agents, tmp_path):
    site, env = install_without_agents
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "uwmanip.cli", "compare", "--seeds", "1", "--tasks", "track",
                             "--no-figures", "--no-progress", "--out", str(out)], env=env, capture_output=True,
                            text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 2, result.stdout[-3000:]
    assert "uwmanip compare:" in result.stderr and "reinstall" in result.stderr, result.stderr[-3000:]
    assert "Traceback" not in result.stderr
    assert not out.exists()


# ---- one version string -----------------------------------------------------------------------------------------
def test_the_version_has_one_source():
    import ast

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in pyproject["project"] and "version" in pyproject["project"]["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "uwmanip_gym.__version__"}
    # setuptools reads it without importing the package (and so numba) only from a literal assignment
    tree = ast.parse((ROOT / "uwmanip_gym" / "__init__.py").read_text())
    literal = [node.value.value for node in tree.body if isinstance(node, ast.Assign)
               and [getattr(t, "id", None) for t in node.targets] == ["__version__"]
               and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)]
    assert literal == [uwmanip_gym.__version__]
    assert importlib.metadata.version("uwmanip-gym") == uwmanip_gym.__version__


def test_the_wheel_carries_the_package_version(built):
    wheel, sdist = built
    assert wheel.name.startswith(f"uwmanip_gym-{uwmanip_gym.__version__}-")
    assert sdist.name == f"uwmanip_gym-{uwmanip_gym.__version__}.tar.gz"


# ---- policies: non-finite observations, the agents' observation layout ------------------------------------------
@pytest.fixture(scope="module")
def track_obs():
    env = gym.make("UWManip-Track-v0")
    obs, _ = env.reset(seed=0)
    return env, obs


def _controllers():
    from baselines import CONTROLLERS

    return sorted(CONTROLLERS)


@pytest.mark.parametrize("name", _controllers())
@pytest.mark.parametrize("field, value", [("q", np.nan), ("qd", np.nan), ("q_ref", np.inf), ("qdd_ref", -np.inf)])
def test_every_controller_refuses_a_non_finite_observation(track_obs, name, field, value):
    from baselines import CONTROLLERS

    env, obs = track_obs
    layout = env.unwrapped.obs_layout
    bad = obs.copy()
    bad[layout.slice(field).start] = value
    policy = CONTROLLERS[name].from_env(env)
    with pytest.raises(ValueError, match=f"finite.*{field}"):
        policy.predict(bad)
    with pytest.raises(ValueError, match=r"rows \[1\]"):
        policy.predict(np.stack([obs, bad]))
    action, _ = policy.predict(obs)                        # still usable, and a finite observation acts finitely
    assert np.all(np.isfinite(action))


@pytest.mark.parametrize("name", _controllers())
def test_every_controller_refuses_a_non_finite_encoder_only_observation(name):
    from baselines import CONTROLLERS

    env = gym.make("UWManip-Position-v0", encoder_only=True)
    obs, _ = env.reset(seed=0)
    obs[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        CONTROLLERS[name].from_env(env).predict(obs)


@pytest.mark.parametrize("algo", ["ppo", "ppo-residual-tsmc+dob"])
def test_a_shipped_agent_says_which_observation_layout_it_expects(algo):
    from agents import load_pretrained

    encoder_env = gym.make("UWManip-Track-v0", encoder_only=True)
    with pytest.raises(ValueError, match=r"\(15,\).*encoder_only=False.*\(12,\).*encoder_only=True"):
        load_pretrained("UWManip-Track-v0", algo, env=encoder_env)
    policy = load_pretrained("UWManip-Track-v0", algo)
    obs, _ = encoder_env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(15,\) or \(N, 15\).*encoder_only=False.*got shape \(12,\)"):
        policy.predict(obs)


def test_a_shipped_agent_refuses_a_non_finite_observation(track_obs):
    from agents import load_pretrained

    env, obs = track_obs
    policy = load_pretrained("UWManip-Track-v0", "ppo", env=env)
    bad = obs.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        policy.predict(bad)
    assert np.all(np.isfinite(policy.predict(obs)[0]))


def test_an_agent_saved_with_normalisation_refuses_to_load_without_its_statistics(tmp_path):
    """AgentPolicy.load used to skip a missing obs_rms.npz and act on unnormalised observations."""
    from stable_baselines3 import PPO

    from agents.features import ErrorFeaturesWrapper
    from agents.policy import AgentPolicy

    env = gym.make("UWManip-Track-v0")
    model = PPO("MlpPolicy", ErrorFeaturesWrapper(gym.make("UWManip-Track-v0")), seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})
    rms = (np.zeros(21, dtype=np.float32), np.ones(21, dtype=np.float32))
    AgentPolicy(model, rms, env=env, features=True).save(tmp_path / "p", "ppo")
    AgentPolicy(model, None, env=env, features=True).save(tmp_path / "raw", "ppo")
    assert AgentPolicy.load(tmp_path / "raw", env=env).obs_rms is None      # saved without: loads without
    (tmp_path / "p" / "obs_rms.npz").unlink()
    with pytest.raises(FileNotFoundError, match="obs_rms.npz.*normalised"):
        AgentPolicy.load(tmp_path / "p", env=env)
