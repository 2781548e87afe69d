"""RL agents (Stable-Baselines3) for uwmanip-gym, and the ``uwmanip`` command line.

``agents.PRETRAINED`` lists the shipped agents by ``(env_id, name)``; ``agents.load_pretrained(env_id, name)``
returns one as a policy with ``predict`` and ``reset``; a shipped agent whose files are missing raises
``MissingAgentError``. Training: ``uwmanip train`` (agents/train.py).
"""

from agents.pretrained import PRETRAINED, SHIPPED_AGENTS, MissingAgentError, load_pretrained

__all__ = ["PRETRAINED", "SHIPPED_AGENTS", "MissingAgentError", "load_pretrained"]
