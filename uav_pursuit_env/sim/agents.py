"""Agent names: the chasers are ``chaser_0 .. chaser_{N-1}`` in every env, in index order."""

from __future__ import annotations

AGENT_PREFIX = "chaser_"


def agent_names(n: int) -> list[str]:
    """The names of ``n`` chasers, in index order."""
    return [f"{AGENT_PREFIX}{i}" for i in range(n)]
