"""The options of learners that can train residual policies, whose action corrects the scripted
controller's command (:mod:`uav_pursuit_env.envs.wrappers`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .options import option


@dataclass(frozen=True)
class ResidualOptions:
    """``--residual`` and ``--residual-scale``; a learner's options dataclass derives from it."""

    residual: bool = option(False, "residual RL: the action corrects the scripted policy's command "
                                   "(uav_pursuit_env.envs.wrappers)", flag=True)
    residual_scale: float | None = option(None, "scale of the residual correction (default: "
                                                "uav_pursuit_env.envs.wrappers.RESIDUAL_SCALE)", type=float)

    def __post_init__(self) -> None:
        if not self.residual and self.residual_scale is not None:
            raise ValueError("--residual-scale needs --residual")
        if self.residual_scale is not None and not (np.isfinite(self.residual_scale) and self.residual_scale > 0):
            raise ValueError(f"--residual-scale must be a finite positive number, got {self.residual_scale!r}")

    @property
    def scale(self) -> float | None:
        """The residual policy's correction scale, or None for a plain policy."""
        if not self.residual:
            return None
        from uav_pursuit_env.envs.wrappers import RESIDUAL_SCALE  # imports the vector envs: only when asked

        return float(RESIDUAL_SCALE if self.residual_scale is None else self.residual_scale)
