"""The trained agents shipped with the package, as self-contained policies.

Each folder of ``agents/pretrained/`` holds one agent (``model.zip``, the observation statistics and
``policy.json`` with the env id, the algorithm name, the exact training command and its wall time). ``PRETRAINED``
lists them by ``(env_id, algo)``; a residual agent's algo name contains "residual".
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["PRETRAINED", "PRETRAINED_DIR", "display_name", "load_pretrained"]

PRETRAINED_DIR = Path(__file__).parent / "pretrained"


def _scan() -> dict[tuple[str, str], Path]:
    found = {}
    for meta_file in sorted(PRETRAINED_DIR.glob("*/policy.json")):
        meta = json.loads(meta_file.read_text())
        found[(meta["env_id"], meta["name"])] = meta_file.parent
    return found


PRETRAINED: dict[tuple[str, str], Path] = _scan()


def display_name(algo: str) -> str:
    """"ppo" -> "PPO", "sac-residual-tsmc+dob" -> "SAC+res(TSMC+DOB)"."""
    if "-residual-" in algo:
        base, controller = algo.split("-residual-", 1)
        return f"{base.upper()}+res({controller.upper()})"
    return algo.upper()


def load_pretrained(env_id: str, algo: str, env=None):
    """The shipped agent for (env_id, algo) as an :class:`~agents.policy.AgentPolicy` with ``predict``/``reset``.

    Args:
        env_id: a registered uwmanip id.
        algo: the agent's algorithm name (a key of ``PRETRAINED`` with env_id).
        env: the env it will act in (its nominal model and layout build the residual controller and the
            features); default: ``gym.make(env_id)``.
    """
    key = (env_id, algo)
    if key not in PRETRAINED:
        raise KeyError(f"no shipped agent for {key}; available: {sorted(PRETRAINED)}")
    from agents.policy import AgentPolicy       # SB3 and torch are imported only when an agent is loaded

    if env is None:
        import gymnasium as gym

        import uwmanip_gym  # noqa: F401  (registers the envs)

        env = gym.make(env_id)
    return AgentPolicy.load(PRETRAINED[key], design=env)
