"""The argument check the baselines add to :mod:`uav_pursuit_env.checks`: one of a set of names."""

from __future__ import annotations

from collections.abc import Collection
from typing import Any


def choice(name: str, value: Any, choices: Collection[Any]) -> Any:
    """``value`` if it is one of ``choices``, else a ``ValueError`` naming ``name`` and the choices."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {sorted(choices)}, got {value!r}")
    return value
