"""The target filters a chaser can run, by name: what ``EstimationConfig.target_filter`` and the
``target_filter`` arguments of :class:`~.filter_bank.NavigationFilters` and the scripted policy
choose from (:data:`TARGET_FILTERS`), as a scenario's ``target_program`` chooses from the target
programs.

* ``"cartesian"`` (the default) -- :class:`~.tracker.TargetTracker`, the package's filter
  (docs/dissertation.md#cartesian-target): it fuses its neighbours' estimates;
* ``"literal"`` -- :class:`~.literal.ThesisTargetFilter`, the dissertation's EKF (Eq. 3.16): it
  can use the target's input program (``known_target_input``, docs/dissertation.md#known-input).

A target filter holds ``(B, N)`` estimates of the target and offers :class:`TargetFilter`. A new
one is a class in a module of its own, an entry here and its name in
:data:`~uav_pursuit_env.scenarios.config.TARGET_FILTER_NAMES` (the scenario's vocabulary, which
sits below this layer; ``tests/test_estimation.py`` holds the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from ..scenarios.config import Scenario, check_target_filter
from .literal import ThesisTargetFilter
from .tracker import TargetTracker


class TargetFilter(Protocol):
    """What :class:`~.filter_bank.NavigationFilters` asks of a target filter of ``(B, N)`` chasers."""

    started: np.ndarray  # (B, N) which chasers hold an estimate
    state: np.ndarray  # (B, N, n)
    covariance: np.ndarray  # (B, N, n, n)

    @property
    def mean(self) -> np.ndarray:
        """``[p, v]`` ``(B, N, 6)``."""

    @property
    def mean_covariance(self) -> np.ndarray:
        """Covariance ``(B, N, 6, 6)`` of :attr:`mean`."""

    def kinematics(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Estimated target position, velocity and acceleration ``(B, N, 3)`` at times ``t`` ``(B,)``."""

    def reset(self, idx: np.ndarray) -> None:
        """Forget the estimates of episodes ``idx``."""

    def start(self, mask: np.ndarray, seeker: np.ndarray, own_state: np.ndarray, own_covariance: np.ndarray,
              own_velocity: np.ndarray, prior: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Start estimates where ``mask`` from the seeker readings and the chasers' own estimates, or a prior."""

    def predict(self, t: np.ndarray, own_transition: np.ndarray | None) -> None:
        """Propagate the running estimates over the period starting at ``t``."""

    def own_updated(self, gain_transition: np.ndarray, mask: np.ndarray) -> None:
        """The own filters took a measurement with error transition ``gain_transition`` where ``mask``."""

    def own_restarted(self, mask: np.ndarray) -> None:
        """The own filters restarted where ``mask``."""

    def update(self, seeker: np.ndarray, valid: np.ndarray, own_state: np.ndarray, own_covariance: np.ndarray,
               gate: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Fuse the readings where ``valid``; the NIS ``(B, N)`` and which readings the gate rejected."""


@dataclass(frozen=True)
class TargetFilterKind:
    """A registered target filter: ``build(scenario, batch_shape, own_dim, known_target_input)``
    makes it (``own_dim``: the own filters' state size, whose error a filter may consider),
    ``known_input`` whether it can use the target's input program, ``fuses`` whether it
    covariance-intersects its neighbours' estimates (:mod:`.fusion`)."""

    build: Callable[[Scenario, tuple[int, int], int, bool], TargetFilter]
    known_input: bool
    fuses: bool


#: The target filters by name (module docs).
TARGET_FILTERS: dict[str, TargetFilterKind] = {
    "cartesian": TargetFilterKind(lambda sc, shape, own_dim, _: TargetTracker(sc, shape, own_dim),
                                  known_input=False, fuses=True),
    "literal": TargetFilterKind(lambda sc, shape, _, known_input: ThesisTargetFilter(sc, shape, known_input),
                                known_input=True, fuses=False),
}


def target_filter_kind(name: str, known_target_input: bool = False) -> TargetFilterKind:
    """The target filter ``name`` of :data:`TARGET_FILTERS`; a ``ValueError`` if there is none, or if
    ``known_target_input`` is asked of one that cannot use it."""
    kind = TARGET_FILTERS[check_target_filter(name, "target_filter")]
    if known_target_input and not kind.known_input:
        usable = [n for n, k in TARGET_FILTERS.items() if k.known_input]
        raise ValueError(f"known_target_input is the dissertation's assumption (Eq. 3.16): target_filter={name!r} "
                         f"cannot use it (pass one of {usable})")
    return kind
