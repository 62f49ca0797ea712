"""What an agent is handed of the env's reset info (docs/design.md, the fairness boundary)."""

from __future__ import annotations

from typing import Any

__all__ = ["AGENT_INFO_KEYS", "PRIVILEGED_INFO_KEYS", "agent_reset_info"]

#: the reset-info entries handed to an agent
AGENT_INFO_KEYS = ("map_prior", "robot")
#: the reset-info entries handed only to privileged agents (the oracle)
PRIVILEGED_INFO_KEYS = ("future_bodies",)


def agent_reset_info(info: dict[str, Any], agent: Any = None) -> dict[str, Any]:
    """What an agent may see of the env's reset info (docs/design.md, the fairness boundary):
    ``map_prior`` and ``robot``, nothing else; and ``future_bodies`` (the privileged
    channel) for an ``agent`` whose class declares ``privileged = True``, never otherwise."""
    keys = AGENT_INFO_KEYS + (PRIVILEGED_INFO_KEYS if getattr(agent, "privileged", False) else ())
    return {key: info[key] for key in keys if key in info}
