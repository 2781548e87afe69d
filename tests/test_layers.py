"""The layers of docs/contributing.md as import-linter checks them (pyproject.toml, [tool.importlinter]): the repo
keeps every contract, and each contract breaks on the violation it is there for (on a small tree of the same
four packages, so the test shows the contracts can fail)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
LINT = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
pytestmark = pytest.mark.skipif(LINT is None, reason="import-linter is not installed (the dev extra)")


def _config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]


def _lint(cwd: Path, config: Path | None = None) -> subprocess.CompletedProcess:
    args = [LINT, "--no-cache", "--no-logo"] + ([str(config)] if config else [])
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(cwd)})


def test_the_repo_keeps_every_contract():
    result = _lint(ROOT)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert "broken" not in result.stdout.lower().replace("0 broken", "")


def test_the_contracts_cover_the_layers_the_guide_names():
    contracts = {c["type"]: c for c in _config()["contracts"]}
    assert contracts["layers"]["layers"] == ["uwmanip", "agents", "baselines", "uwmanip_gym"]
    forbidden = {tuple(c["source_modules"]): set(c["forbidden_modules"]) for c in _config()["contracts"]
                 if c["type"] == "forbidden"}
    assert {"stable_baselines3", "torch", "ray"} <= forbidden[("baselines",)]
    assert {"stable_baselines3", "torch", "ray"} <= forbidden[("uwmanip_gym",)]
    assert set(contracts["acyclic_siblings"]["ancestors"]) == {"uwmanip", "agents", "baselines", "uwmanip_gym"}


VIOLATIONS = {
    "the env imports an agent": ({"uwmanip_gym/env.py": "import agents.policy\n"}, "layers"),
    "the env imports a controller": ({"uwmanip_gym/env.py": "from baselines import pid\n"}, "layers"),
    "a controller imports the comparison": ({"baselines/pid.py": "import uwmanip.compare\n"}, "layers"),
    "a controller imports torch inside a function": (
        {"baselines/pid.py": "def f():\n    import torch\n"}, "the controllers import no RL"),
    # the controllers import the env: they break theirs too (import-linter follows indirect imports)
    "the env imports SB3": ({"uwmanip_gym/env.py": "import stable_baselines3\n"},
                            ("the controllers import no RL", "the env imports no RL")),
    "two agent modules import each other": (
        {"agents/policy.py": "from agents import actor\n", "agents/actor.py": "from agents import policy\n"},
        "no import cycle"),
}


@pytest.mark.parametrize("name", VIOLATIONS)
def test_each_contract_breaks_on_its_violation(tmp_path, name):
    files, contract = VIOLATIONS[name]
    tree = {"uwmanip_gym/__init__.py": "", "uwmanip_gym/env.py": "import numpy\n", "baselines/__init__.py": "",
            "baselines/pid.py": "from uwmanip_gym import env\n", "agents/__init__.py": "",
            "agents/policy.py": "from baselines import pid\n", "agents/actor.py": "", "uwmanip/__init__.py": "",
            "uwmanip/compare.py": "import agents.policy\nimport baselines.pid\n", "agents/compare.py": "",
            "agents/cli.py": "", "uwmanip/cli.py": ""}
    # the deprecated aliases the layers contract ignores must exist in the tree
    tree["agents/compare.py"] = "import uwmanip.compare\n"
    tree["agents/cli.py"] = "import uwmanip.cli\n"
    clean = dict(tree)
    tree.update(files)
    for where, content in (("clean", clean), ("broken", tree)):
        base = tmp_path / where
        for rel, text in content.items():
            (base / rel).parent.mkdir(parents=True, exist_ok=True)
            (base / rel).write_text(text)
        config = base / "importlinter.toml"
        lines = ["[tool.importlinter]", 'root_packages = ["uwmanip", "agents", "baselines", "uwmanip_gym"]',
                 "include_external_packages = true"]
        for c in _config()["contracts"]:
            lines.append("[[tool.importlinter.contracts]]")
            lines += [f"{k} = {_toml(v)}" for k, v in c.items()]
        config.write_text("\n".join(lines) + "\n")
        result = _lint(base, config)
        if where == "clean":
            assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
        else:
            assert result.returncode != 0, result.stdout[-3000:]
            broken = [line for line in result.stdout.splitlines() if " BROKEN" in line]
            expected = (contract,) if isinstance(contract, str) else contract
            assert len(broken) == len(expected), result.stdout[-3000:]
            assert all(line.startswith(prefix) for line, prefix in zip(broken, expected)), result.stdout[-3000:]


def _toml(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'
