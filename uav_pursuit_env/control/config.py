"""The scripted controller's settings: :class:`ControllerConfig`, and the dissertation's gains of
each of its simulated cases (:data:`CONTROLLER_PRESETS`, by preset name).

A scenario describes the environment only; the gains a case of the dissertation flies with are
the policy's settings and live here. :func:`controller_for` gives a scenario's: the dissertation's
for its presets (and their variants, which keep the preset's name), the defaults otherwise.

Package-wide choice for the dissertation's gains (beyond the text,
docs/dissertation.md#sampled-data): the controller's bandwidths are the zero-order-hold
equivalents of the chaser's (:func:`~.backstepping.zoh_bandwidth`). With them the printed
Section 3.2-3.4 gain lambda = 50 is unstable at T = 0.05 s (lambda T = 2.5 > 2: the off-manifold
error is multiplied by -1.5 each period and the chaser flies off; measured: 611 m error at 20 s).
The thesis's law, which uses the raw c = 100, only realises the fraction ``(1 - exp(-c T)) / (c T)
= 0.199`` of every commanded rate, so its *effective* feedback gain per period is ``0.199 * 50 =
9.93``: the presets use ``lambda = 50 * zoh_bandwidth(100, T) / 100`` (:func:`thesis_lambda`),
which gives the same per-period contraction of the off-manifold error as the thesis's law, while
keeping the ZOH-exact feedforward. The printed 50 stays in :data:`THESIS_LAMBDA_PRINTED`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import finite_tuple, real
from ..scenarios.config import MAX_POSITION, Scenario
from ..scenarios.thesis import THESIS_FAST_AUTOPILOT
from ..sim.sensors import NoiseKind
from ..sim.state import CONTROL_PERIOD
from .backstepping import closing_speed, zoh_bandwidth


@dataclass(frozen=True)
class ControllerConfig:
    """Gains of the reference (scripted) controller, Table 3.1 / Section 4.3 notation.

    ``alpha`` position-loop gains (Eq. 4.7), ``lam`` off-manifold gains (Eq. 4.10), ``epsilon`` the
    guard of Eq. 3.10. ``feedforward`` is ``"estimate"`` (the distributed target-velocity estimate,
    this package's default) or ``"thesis"`` (Eq. 4.7 literally: only pinned agents feed the target
    velocity forward). ``literal_bias`` adds Eq. 4.4's ``b_i v_gr`` terms. ``standoff`` (m, 0:
    none) is the least distance a chaser keeps from its target estimate: a slot nearer the target
    than that moves out to ``standoff`` on the line of sight from the estimate to the chaser, so an
    onboard seeker is never flown onto its own estimate's error (:func:`seeker_standoff` sizes it,
    docs/dissertation.md#onboard-standoff). ``closing_speed`` (m/s, inf: unbounded) bounds the
    position feedback ``alpha e`` in norm (:func:`~.backstepping.bounded_feedback`), so a chaser
    far from its slot closes at that speed over the feed-forward instead of commanding what it
    cannot fly (docs/dissertation.md#bounded-feedback).
    """

    alpha: tuple[float, float, float] = (2.0, 2.0, 2.0)
    lam: tuple[float, float, float] = (5.0, 5.0, 5.0)
    epsilon: float = 1e-3
    feedforward: str = "estimate"
    literal_bias: bool = False
    standoff: float = 0.0
    closing_speed: float = float("inf")

    def __post_init__(self) -> None:
        for name in ("alpha", "lam"):
            values = finite_tuple(getattr(self, name), 3, f"controller.{name}")
            if min(values) <= 0:
                raise ValueError(f"controller.{name} must be positive, got {values!r}")
            object.__setattr__(self, name, values)
        if self.feedforward not in ("estimate", "thesis"):
            raise ValueError(f"controller.feedforward must be 'estimate' or 'thesis', got {self.feedforward!r}")
        epsilon = real("controller.epsilon", self.epsilon)
        if not (np.isfinite(epsilon) and epsilon > 0):
            raise ValueError(f"controller.epsilon must be a finite positive number, got {self.epsilon!r}")
        if not isinstance(self.literal_bias, (bool, np.bool_)):
            raise TypeError(f"controller.literal_bias must be a bool, got {type(self.literal_bias).__name__}")
        standoff = real("controller.standoff", self.standoff)
        if not (np.isfinite(standoff) and standoff >= 0):
            raise ValueError(f"controller.standoff must be a finite distance >= 0 (m), got {self.standoff!r}")
        object.__setattr__(self, "standoff", float(standoff))
        object.__setattr__(self, "closing_speed", closing_speed("controller.closing_speed", self.closing_speed))


#: Range standard deviations of the standoff an onboard seeker is flown at (:func:`seeker_standoff`).
STANDOFF_SIGMAS = 5.0


def seeker_standoff(scenario: Scenario, sigmas: float = STANDOFF_SIGMAS) -> float:
    """The least range ``r`` (m) at which the seeker's range noise is at most ``r / sigmas``: ``sigmas``
    range standard deviations, at the range itself for Section 3.4's range-dependent variance
    (Eq. 3.37: ``sigma_r^2(r) = a2 (r - a1)^2 + a0``). Below a few range sigmas a Gaussian filter's
    line of sight is along its own error and its range estimate biases short
    (docs/dissertation.md#onboard-standoff)."""
    sigmas = real("sigmas", sigmas)
    if not (np.isfinite(sigmas) and sigmas > 0):
        raise ValueError(f"sigmas must be a finite positive number, got {sigmas!r}")
    if scenario.noise.seeker is not NoiseKind.RANGE:
        return float(sigmas * np.sqrt(scenario.noise.seeker_variance[0]))
    variance = scenario.make_seeker().noise.variance

    def gap(r: float) -> float:  # negative below the standoff
        return r - sigmas * float(np.sqrt(variance(r)[0]))

    if gap(MAX_POSITION) <= 0:
        raise ValueError(f"no range is {sigmas:g} sigmas of this seeker's range noise (it grows as fast as the range)")
    from scipy.optimize import brentq  # here, not at the top: importing scipy.optimize takes about 0.2 s

    return float(brentq(gap, 0.0, MAX_POSITION, xtol=1e-9))


#: Section 3.2's printed off-manifold gain lambda (c = 100, T = 0.05 s); see the module docstring.
THESIS_LAMBDA_PRINTED = 50.0
#: Gains chosen for Section 3.1's turning paths (Figs. 3.13-3.14 print none): alpha = 3, lambda = 10.
#: With Table 3.1's alpha = 1, lambda = 2 the sampled-data residual on a 1 m/s^2 turn is 3.1 mm
#: (measured); 0.9 mm with these.
TURN_GAINS = (3.0, 10.0)


def thesis_lambda(printed: float = THESIS_LAMBDA_PRINTED, c: float = THESIS_FAST_AUTOPILOT[0],
                  dt: float = CONTROL_PERIOD) -> float:
    """The ZOH-compensated gain with the thesis law's per-period feedback: ``printed * c_zoh / c``.

    The thesis commands ``x + r / c`` with the raw bandwidth ``c``; held over ``dt`` that realises
    ``r (1 - exp(-c dt)) / (c dt)`` on average. The scripted policy commands ``x + r / c_zoh``
    (exact mean rate), so the same feedback per period needs ``lambda = printed * c_zoh / c``
    (9.93 for 50, c = 100, dt = 0.05 s). See the module docstring.
    """
    return float(printed * zoh_bandwidth(c, dt) / c)


def _gains(alpha: float, lam: float) -> ControllerConfig:
    return ControllerConfig(alpha=(alpha,) * 3, lam=(lam,) * 3)


#: The dissertation's controller gains of its simulated cases, by preset name: Table 3.1 (Section
#: 3.1, Case 1 alpha = 1, lambda = 2; Case 2 alpha = 2, lambda = 2), :data:`TURN_GAINS` for the
#: turning paths, Section 3.2's alpha = 1 with :func:`thesis_lambda` for the single-UAV
#: estimation cases, and Section 4.3's alpha = lambda = 5, the only cooperative gains in the text
#: (docs/dissertation.md#cooperative-gains), for Chapter 4.
CONTROLLER_PRESETS: dict[str, ControllerConfig] = {
    "thesis_3_1_case1": _gains(1.0, 2.0),
    "thesis_3_1_case2": _gains(2.0, 2.0),
    "thesis_3_1_straight": _gains(1.0, 2.0),
    "thesis_3_1_circle": _gains(*TURN_GAINS),
    "thesis_3_1_helix": _gains(*TURN_GAINS),
    **{name: _gains(1.0, thesis_lambda()) for name in
       ("thesis_3_2_white", "thesis_3_2_white_onboard", "thesis_3_3_colored", "thesis_3_4_range")},
    **{name: _gains(5.0, 5.0) for name in
       ("thesis_4_2_topology1", "thesis_4_2_topology2", "thesis_4_2_switching3", "thesis_4_2_switching4",
        "thesis_4_3_fixed", "thesis_4_3_switching")},
}


def controller_for(scenario: Scenario) -> ControllerConfig:
    """The controller a scenario flies with by default: its preset's (by name), else the defaults."""
    return CONTROLLER_PRESETS.get(scenario.name, ControllerConfig())
