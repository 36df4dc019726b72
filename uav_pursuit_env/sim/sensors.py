"""Sensors: seeker (range, azimuth, elevation) and GPS+IMU, with their noise processes.

Measurement functions
---------------------
Seeker (Eq. 2.9; noise added to the angles, docs/dissertation.md#eq-3-14) of a line of sight
``p = p_target - p_sensor``::

    r = |p|,   azimuth = atan2(p_y, p_x),   elevation = asin(p_z / r)

With ``p_sensor`` a fixed site (default the origin) this is the dissertation's literal Eq. 2.9, a
ground station; with ``p_sensor`` the chaser's position it is an onboard seeker
(docs/dissertation.md#measurement-geometry). GPS + IMU (Eq. 2.10) measures the full state, ``h(X) = X``.

Noise processes
---------------
All processes share the small interface of :class:`NoiseProcess`, vectorised over leading batch
axes. A process carries an explicit state array ``(..., state_dim)`` that the caller owns (so an
env stepping ``(B, N)`` arrays can reset single sub-envs by assigning into it); memoryless
processes have ``state_dim = 0`` and their state only records the batch shape::

    state = noise.initial_state(rng, (B, N))     # stationary start
    v     = noise.draw(rng, state, range=r)      # noise to add at the current sample
    state = noise.step(rng, state)               # advance one sampling period

* :class:`WhiteNoise` -- zero-mean Gaussian, independent between samples (Sections 2.6, 3.2).
* :class:`ColoredNoise` -- first-order shaping filter, Eq. 2.15 (Section 3.3), simulated exactly.
* :class:`RangeDependentVariance` -- white noise whose variance depends on range (Eqs. 3.37-3.38).

Sensors (:class:`Seeker`, :class:`GpsImu`) keep the measurement functions separate from the
noise: ``expected`` is noise-free, ``measure`` adds ``noise.draw``, ``R`` is the covariance a
filter should use, and ``initial_noise_state`` / ``advance_noise`` manage the noise state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ..checks import Choice, finite_tuple
from ..checks import vectors as _vectors
from ..compiled import helper, kernel
from .dynamics import MAX_SPEED
from .state import CHI, CONTROL_PERIOD, STATE_DIM, X, Z, mod_2pi, wrap, wrap_angle
from .streams import Draws, EpisodeDraws

#: Components of a seeker measurement.
RANGE, AZIMUTH, ELEVATION = range(3)
#: Which seeker components are angles (innovations wrapped to (-pi, pi]).
SEEKER_ANGLES = (AZIMUTH, ELEVATION)
SEEKER_DIM = 3

_DEG = np.pi / 180.0


def _frozen(values: list[float] | tuple[float, ...]) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.setflags(write=False)
    return arr


# -- thesis constants ------------------------------------------------------------------------
#: Table 3.2 (Section 3.2) seeker white-noise variances ``[m^2, rad^2, rad^2]``: sigma = 1 m,
#: 0.01 rad. docs/dissertation.md#table-3-2: the table's sigma^2 = 2e-4 rad^2 does not match its sigma =
#: 0.01 rad; the text's R_rk = diag(1, (0.57 pi/180)^2, (0.57 pi/180)^2) = 9.9e-5 rad^2 agrees
#: with sigma = 0.01 rad, so the variance taken here is 1e-4 rad^2 = (0.573 deg)^2.
SEEKER_WHITE_VARIANCE = _frozen([1.0, 1e-4, 1e-4])
#: Table 3.3 GPS+IMU white-noise variances ``[m^2 x3, (m/s)^2, rad^2, rad^2]``: sigma = 1 m,
#: 1 m/s, 0.01 rad (the same choice as :data:`SEEKER_WHITE_VARIANCE`; the text's R_k uses
#: (0.57 pi/180)^2).
GPS_IMU_WHITE_VARIANCE = _frozen([1.0, 1.0, 1.0, 1.0, 1e-4, 1e-4])

#: Table 3.4 (Section 3.3) stationary variances of the seeker's shaping filters ``z_rr, z_phi,
#: z_theta``: ``[4 m^2, (0.65 deg)^2, (0.65 deg)^2]`` (Q_rf = 2 diag of these, see ColoredNoise).
SEEKER_COLORED_VARIANCE = _frozen([4.0, (0.65 * _DEG) ** 2, (0.65 * _DEG) ** 2])
#: Table 3.5 stationary variances of the chaser's six shaping filters ``z_x .. z_chi``.
GPS_IMU_COLORED_VARIANCE = _frozen([2.0, 2.0, 2.0, 1.0, (0.65 * _DEG) ** 2, (0.65 * _DEG) ** 2])
#: Section 3.3's filter measurement covariance diagonals, R_rk = 0.75 diag(4, (0.65 deg)^2 x2)
#: and R_k = 0.75 diag(2, 2, 2, 1, (0.65 deg)^2 x2): a filter tuning, not a truth-model value.
SEEKER_COLORED_FILTER_R = _frozen(list(0.75 * SEEKER_COLORED_VARIANCE))
GPS_IMU_COLORED_FILTER_R = _frozen(list(0.75 * GPS_IMU_COLORED_VARIANCE))
#: Shaping-filter bandwidth B = 2 1/s of Section 2.7's example. Section 3.3 gives no values for
#: its b's (only "positive constants"), so this is the dissertation's only stated bandwidth.
EXAMPLE_BANDWIDTH = 2.0

#: Section 3.4 (Eqs. 3.37-3.38) range-variance parameters. The text gives a1 in "m^2" and a2 in
#: "m^2"; dimensionally a1 is a range (m) and a2 is dimensionless (a2 (r - a1)^2 is in m^2).
RANGE_VARIANCE_A0 = 1.0  # m^2, the "sweet spot" variance at r = a1
RANGE_VARIANCE_A1 = 1.0  # m
RANGE_VARIANCE_A2 = 0.0024  # dimensionless
#: alpha_phi = alpha_theta of Section 3.4's simulation, rad^2 per m^2 of sigma_r^2 (the text's
#: "(rad/m)^2"). With it the text's 0.62 deg^2 / 18.9 m^2 = 1.0e-5 checks out.
RANGE_VARIANCE_ALPHA = 1e-5
#: alpha of Fig. 3.36 (the illustration of Eqs. 3.37-3.38 over 0-100 m).
RANGE_VARIANCE_ALPHA_FIG_3_36 = 0.01


# -- seeker measurement function -------------------------------------------------------------
def seeker_h(line_of_sight: np.ndarray) -> np.ndarray:
    """Noise-free ``[range, azimuth, elevation]`` ``(..., 3)`` of a line of sight ``(..., 3)`` (Eq. 2.9).

    Azimuth is in (-pi, pi] (``atan2``, the four-quadrant reading of Eq. 2.9's ``tan^-1(y/x)``),
    elevation in [-pi/2, pi/2]. At ``p = 0`` the angles are undefined (NaN elevation).
    """
    p = _vectors("line_of_sight", line_of_sight, 3)
    r = np.linalg.norm(p, axis=-1)
    az = np.arctan2(p[..., 1], p[..., 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        el = np.arcsin(np.clip(p[..., 2] / r, -1.0, 1.0))
    return np.stack((r, az, el), axis=-1)


def seeker_h_inverse(measurement: np.ndarray) -> np.ndarray:
    """Line of sight ``(..., 3)`` of ``[range, azimuth, elevation]`` ``(..., 3)``: inverts :func:`seeker_h`."""
    m = _vectors("measurement", measurement, 3)
    r, az, el = m[..., RANGE], m[..., AZIMUTH], m[..., ELEVATION]
    ce = np.cos(el)
    return np.stack((r * ce * np.cos(az), r * ce * np.sin(az), r * np.sin(el)), axis=-1)


def seeker_jacobian(line_of_sight: np.ndarray) -> np.ndarray:
    """``d seeker_h / d p`` as ``(..., 3, 3)`` (H_r of Section 3.2, docs/dissertation.md#seeker-jacobian).

    Rows: ``p / r``; ``[-y, x, 0] / rho^2``; ``[-x z, -y z, rho^2] / (r^2 rho)`` with
    ``rho^2 = x^2 + y^2``. Singular on the z axis (``rho = 0``), where the azimuth is undefined.
    """
    p = _vectors("line_of_sight", line_of_sight, 3)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho2 = x * x + y * y
    rho = np.sqrt(rho2)
    r2 = rho2 + z * z
    r = np.sqrt(r2)
    jac = np.zeros(p.shape[:-1] + (3, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        jac[..., 0, 0], jac[..., 0, 1], jac[..., 0, 2] = x / r, y / r, z / r
        jac[..., 1, 0], jac[..., 1, 1] = -y / rho2, x / rho2
        jac[..., 2, 0] = -x * z / (r2 * rho)
        jac[..., 2, 1] = -y * z / (r2 * rho)
        jac[..., 2, 2] = rho / r2
    return jac


def fold_elevation(elevation: np.ndarray) -> np.ndarray:
    """Reflect elevations into [-pi/2, pi/2] at the poles (a triangle wave; in-range values unchanged).

    A noisy elevation ``pi/2 + e`` becomes ``pi/2 - e``. The azimuth is kept: the geometric
    alternative (the same direction on the sphere, ``(az + pi, pi - el)``) would make the azimuth
    innovation of a filter jump by pi near the pole, and clipping would pile probability mass on
    +-pi/2. Folding keeps the error no larger than the noise that caused it.
    """
    el = np.asarray(elevation, dtype=float)
    t = np.mod(el + np.pi / 2, 2.0 * np.pi)
    folded = np.where(t <= np.pi, t - np.pi / 2, 1.5 * np.pi - t)
    return np.where(np.abs(el) <= np.pi / 2, el, folded)


# -- validation helpers ----------------------------------------------------------------------
def _generator(rng: Draws | int) -> Draws:
    if isinstance(rng, (np.random.Generator, EpisodeDraws)):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng must be a numpy.random.Generator, an EpisodeDraws or an int seed, got {type(rng).__name__}")


def _shape_prefix(shape_prefix: tuple[int, ...] | int) -> tuple[int, ...]:
    shape = (shape_prefix,) if isinstance(shape_prefix, (int, np.integer)) else tuple(shape_prefix)
    if not all(isinstance(n, (int, np.integer)) and n >= 0 for n in shape):
        raise ValueError(f"shape_prefix must be a tuple of non-negative ints, got {shape_prefix!r}")
    return tuple(int(n) for n in shape)


def _parameter_vector(name: str, value: object, *, positive: bool) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {arr.shape}")
    bad = ~np.isfinite(arr) | ((arr <= 0.0) if positive else (arr < 0.0))
    if np.any(bad):
        kind = "positive" if positive else "non-negative"
        raise ValueError(f"{name} must be finite and {kind}, got {value!r}")
    arr.setflags(write=False)
    return arr


def _positive_scalar(name: str, value: object, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be a finite {kind} number, got {value!r}")
    return v


def _gaussian(rng: Draws, shape: tuple[int, ...], variance: np.ndarray) -> np.ndarray:
    return _generator(rng).standard_normal(shape) * np.sqrt(variance)


# -- noise processes -------------------------------------------------------------------------
class NoiseProcess(ABC):
    """Interface of a (possibly coloured) zero-mean Gaussian noise process with ``dim`` components.

    The state ``(..., state_dim)`` is owned by the caller; memoryless processes have
    ``state_dim = 0``, for which :meth:`initial_state` returns an empty-last-axis array that only
    carries the batch shape and :meth:`step` returns it unchanged.
    """

    @property
    @abstractmethod
    def dim(self) -> int:
        """Number of noise components ``k``."""

    @property
    def state_dim(self) -> int:
        """Length of the state's last axis (0 for memoryless processes)."""
        return 0

    def initial_state(self, rng: Draws | int, shape_prefix: tuple[int, ...] | int = ()) -> np.ndarray:
        """A state ``(*shape_prefix, state_dim)`` drawn from the stationary distribution."""
        _generator(rng)
        return np.zeros(_shape_prefix(shape_prefix) + (0,))

    def step(self, rng: Draws | int, state: np.ndarray) -> np.ndarray:
        """The state one sampling period later (a new array)."""
        return self._check_state(state).copy()

    @abstractmethod
    def draw(self, rng: Draws | int, state: np.ndarray, range: np.ndarray | None = None) -> np.ndarray:
        """The noise ``(..., k)`` to add at the current sample; ``range`` is used by range-dependent noise."""

    def draw_scaled(self, rng: Draws | int, state: np.ndarray,
                    range: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`draw` as a product ``(values (..., k), scale (k,))`` for compiled consumers
        (:mod:`.kernels`), drawing the same random numbers: white noise returns its standard normals
        and standard deviations; the default is ``(draw(...), ones)``."""
        return self.draw(rng, state, range), np.ones(self.dim)

    @abstractmethod
    def marginal_variance(self, range: np.ndarray | None = None) -> np.ndarray:
        """Variance ``(..., k)`` of one sample (stationary variance for coloured noise)."""

    def _check_state(self, state: np.ndarray) -> np.ndarray:
        return _vectors("state", state, self.state_dim)


@dataclass(frozen=True, eq=False)
class WhiteNoise(NoiseProcess):
    """Zero-mean Gaussian white noise with diagonal covariance ``diag(variance)`` (Section 2.6).

    ``variance`` is a ``(k,)`` sequence of non-negative numbers (zero switches a component off).
    """

    variance: np.ndarray
    _std: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        variance = _parameter_vector("variance", self.variance, positive=False)
        object.__setattr__(self, "variance", variance)
        object.__setattr__(self, "_std", np.sqrt(variance))

    @property
    def dim(self) -> int:
        return self.variance.size

    def sample(self, rng: Draws | int, shape_prefix: tuple[int, ...] | int = ()) -> np.ndarray:
        """Independent draws ``(*shape_prefix, k)``."""
        return _gaussian(rng, _shape_prefix(shape_prefix) + (self.dim,), self.variance)

    def draw(self, rng: Draws | int, state: np.ndarray, range: np.ndarray | None = None) -> np.ndarray:
        normals, std = self.draw_scaled(rng, state, range)
        return normals * std

    def draw_scaled(self, rng: Draws | int, state: np.ndarray,
                    range: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        return _generator(rng).standard_normal(self._check_state(state).shape[:-1] + (self.dim,)), self._std

    def marginal_variance(self, range: np.ndarray | None = None) -> np.ndarray:
        return self.variance.copy()


@dataclass(frozen=True, eq=False)
class RangeDependentVariance(NoiseProcess):
    """White seeker noise whose variance grows with range (Section 3.4, Eqs. 3.37-3.38)::

        sigma_r^2     = a2 (r - a1)^2 + a0                               (Eq. 3.37)
        sigma_phi^2   = alpha_phi   (a2 (r - a1)^2 + a0)                 (Eq. 3.38)
        sigma_theta^2 = alpha_theta (a2 (r - a1)^2 + a0)

    Units: ``a0`` m^2, ``a1`` m, ``a2`` dimensionless, ``alpha`` rad^2 per m^2 (the text writes
    "m^2" for a1 and a2 and "(rad/m)^2" for alpha). Defaults are Section 3.4's simulation values;
    Fig. 3.36 uses ``alpha = 0.01`` (:data:`RANGE_VARIANCE_ALPHA_FIG_3_36`).

    The variance is a minimum ``a0`` ("sweet spot") at ``r = a1``. The truth model evaluates it
    at the true range; a filter evaluates it (through :meth:`Seeker.R`) at its predicted range.
    The text's initial value "sigma_r^2 = 18.9 m^2 at |r0| = 86.6 m" is not reproduced by
    Eq. 3.37 with these parameters (18.59 m^2); see tests/test_sensors.py.
    """

    a0: float = RANGE_VARIANCE_A0
    a1: float = RANGE_VARIANCE_A1
    a2: float = RANGE_VARIANCE_A2
    alpha_phi: float = RANGE_VARIANCE_ALPHA
    alpha_theta: float = RANGE_VARIANCE_ALPHA

    def __post_init__(self) -> None:
        object.__setattr__(self, "a0", _positive_scalar("a0", self.a0))
        object.__setattr__(self, "a1", _positive_scalar("a1", self.a1, allow_zero=True))
        object.__setattr__(self, "a2", _positive_scalar("a2", self.a2, allow_zero=True))
        object.__setattr__(self, "alpha_phi", _positive_scalar("alpha_phi", self.alpha_phi))
        object.__setattr__(self, "alpha_theta", _positive_scalar("alpha_theta", self.alpha_theta))

    @property
    def dim(self) -> int:
        return SEEKER_DIM

    def variance(self, range: np.ndarray | float) -> np.ndarray:
        """``[sigma_r^2, sigma_phi^2, sigma_theta^2]`` ``(..., 3)`` at ``range`` ``(...)`` in metres."""
        r = np.asarray(range, dtype=float)
        if np.any(~np.isfinite(r)) or np.any(r < 0.0):
            raise ValueError(f"range must be finite and non-negative, got {range!r}")
        s2 = self.a2 * (r - self.a1) ** 2 + self.a0
        return np.stack((s2, self.alpha_phi * s2, self.alpha_theta * s2), axis=-1)

    def sample(self, rng: Draws | int, range: np.ndarray | float) -> np.ndarray:
        """Independent draws ``(..., 3)`` with the variance at ``range`` ``(...)``."""
        var = self.variance(range)
        return _gaussian(rng, var.shape, var)

    def draw(self, rng: Draws | int, state: np.ndarray, range: np.ndarray | None = None) -> np.ndarray:
        if range is None:
            raise ValueError("range is required by RangeDependentVariance")
        prefix = self._check_state(state).shape[:-1]
        var = self.variance(range)
        var = np.broadcast_to(var, np.broadcast_shapes(prefix + (1,), var.shape))
        return _gaussian(rng, var.shape, var)

    def marginal_variance(self, range: np.ndarray | None = None) -> np.ndarray:
        if range is None:
            raise ValueError("range is required by RangeDependentVariance")
        return self.variance(range)


@dataclass(frozen=True, eq=False)
class ColoredNoise(NoiseProcess):
    """Exponentially correlated noise from the first-order shaping filter of Eq. 2.15 (Section 3.3).

    Each component follows ``dx/dt = -B x + sqrt(B) w`` with white ``w`` of intensity ``A``
    (``R_ww(tau) = A delta(tau)``), whose stationary autocorrelation is
    ``R_xx(tau) = (A/2) e^{-B |tau|}`` (Section 2.6). This class is parametrised by the
    stationary variance ``sigma^2 = A/2``: Section 3.3 sets the shaping filters' white-noise
    intensity to ``Q_rf = 2 diag(sigma^2)`` (Table 3.4), i.e. ``A = 2 sigma^2``, so that the
    Table 3.4/3.5 values are the noise's variances. (The chaser's ``Q_f`` is printed without the
    factor 2; taken literally its stationary variance would be sigma^2/2. The target's form is
    used for both.) :attr:`white_intensity` gives ``A``.

    Simulation uses the exact discretisation over the sampling period ``dt`` (docs/dissertation.md#colored-noise)::

        x_{k+1} = e^{-B dt} x_k + sqrt(sigma^2 (1 - e^{-2 B dt})) n_k,   n_k ~ N(0, 1)

    rather than Section 2.6's ``x_{k+1} = e^{-BT} x_k + (1 - e^{-BT}) w_k / sqrt(B)`` for a
    piecewise-constant ``w_k``, whose variance depends on how ``w`` is band-limited and which
    matches the continuous model only as ``dt -> 0``. The state is the current noise value
    ``x_k`` ``(..., k)``; :meth:`initial_state` draws ``x_0 ~ N(0, sigma^2)`` (stationary start).

    Parameters
    ----------
    bandwidth:
        ``B`` in 1/s, ``(k,)`` positive (a scalar is broadcast to the length of ``variance``).
    variance:
        Stationary variance ``sigma^2``, ``(k,)`` non-negative.
    dt:
        Sampling period in seconds (default the control period T = 0.05 s).
    """

    bandwidth: np.ndarray
    variance: np.ndarray
    dt: float = CONTROL_PERIOD
    _phi: np.ndarray = field(init=False, repr=False)
    _qd: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        variance = _parameter_vector("variance", self.variance, positive=False)
        bandwidth = self.bandwidth
        if np.ndim(bandwidth) == 0:
            bandwidth = np.full(variance.shape, _positive_scalar("bandwidth", bandwidth))
        bandwidth = _parameter_vector("bandwidth", bandwidth, positive=True)
        if bandwidth.shape != variance.shape:
            raise ValueError(
                f"bandwidth must be a scalar or match variance's shape {variance.shape}, got {bandwidth.shape}"
            )
        dt = _positive_scalar("dt", self.dt)
        phi = np.exp(-bandwidth * dt)
        qd = variance * -np.expm1(-2.0 * bandwidth * dt)
        for name, value in (("bandwidth", bandwidth), ("variance", variance), ("dt", dt), ("_phi", phi), ("_qd", qd)):
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def dim(self) -> int:
        return self.variance.size

    @property
    def state_dim(self) -> int:
        return self.variance.size

    @property
    def white_intensity(self) -> np.ndarray:
        """Intensity ``A = 2 sigma^2`` ``(k,)`` of the driving white noise (the diagonal of Q_rf)."""
        return 2.0 * self.variance

    def initial_state(self, rng: Draws | int, shape_prefix: tuple[int, ...] | int = ()) -> np.ndarray:
        return _gaussian(rng, _shape_prefix(shape_prefix) + (self.dim,), self.variance)

    def step(self, rng: Draws | int, state: np.ndarray) -> np.ndarray:
        x = self._check_state(state)
        return self._phi * x + _gaussian(rng, x.shape, self._qd)

    def draw(self, rng: Draws | int, state: np.ndarray, range: np.ndarray | None = None) -> np.ndarray:
        return self._check_state(state).copy()

    def marginal_variance(self, range: np.ndarray | None = None) -> np.ndarray:
        return self.variance.copy()

    def autocorrelation(self, tau: np.ndarray | float) -> np.ndarray:
        """Stationary ``R_xx(tau) = sigma^2 e^{-B |tau|}`` ``(..., k)`` for lags ``tau`` ``(...)`` in seconds."""
        t = np.abs(np.asarray(tau, dtype=float))[..., None]
        return self.variance * np.exp(-self.bandwidth * t)

    def discrete_transition(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi, Qd)``, each ``(k, k)``: ``x_{k+1} = Phi x_k + n_k``, ``n_k ~ N(0, Qd)`` over ``dt``."""
        return np.diag(self._phi), np.diag(self._qd)

    def continuous_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F_rf, G_rf, Q_rf)``, each ``(k, k)``, of Section 3.3 (Eqs. 3.21-3.23, 3.29).

        ``F_rf = diag(-B)``, ``G_rf = diag(sqrt(B))`` (the text's vartheta_rf) and
        ``Q_rf = 2 diag(sigma^2)``, for an augmented EKF's continuous covariance propagation.
        """
        return np.diag(-self.bandwidth), np.diag(np.sqrt(self.bandwidth)), np.diag(self.white_intensity)


# -- sensors ---------------------------------------------------------------------------------
class _NoisySensor:
    """Shared noise handling of the sensors: the noise model, its state, and the filter's R."""

    dim: int

    def __init__(self, noise: NoiseProcess) -> None:
        if not isinstance(noise, NoiseProcess):
            raise TypeError(f"noise must be a NoiseProcess, got {type(noise).__name__}")
        if noise.dim != self.dim:
            raise ValueError(f"noise must have {self.dim} components for {type(self).__name__}, got {noise.dim}")
        self.noise = noise

    def initial_noise_state(
        self, rng: Draws | int, shape_prefix: tuple[int, ...] | int = ()
    ) -> np.ndarray:
        """The noise state ``(*shape_prefix, noise.state_dim)`` at the start of an episode."""
        return self.noise.initial_state(rng, shape_prefix)

    def advance_noise(self, rng: Draws | int, noise_state: np.ndarray) -> np.ndarray:
        """The noise state one sampling period later (call once per measurement period)."""
        return self.noise.step(rng, noise_state)

    def R(self, range: np.ndarray | None = None) -> np.ndarray:
        """Measurement covariance ``(..., dim, dim)`` for a filter: ``diag(noise.marginal_variance(range))``.

        For coloured noise this is the stationary covariance, i.e. what a filter that treats the
        noise as white would use; an augmented filter (Section 3.3) models the noise as states
        with :meth:`ColoredNoise.continuous_model` / :meth:`ColoredNoise.discrete_transition`.
        """
        var = self.noise.marginal_variance(range)
        if range is not None:
            var = np.broadcast_to(var, np.shape(range) + (self.dim,))
        return var[..., :, None] * np.eye(self.dim)

    def _add_noise(
        self,
        rng: Draws | int,
        clean: np.ndarray,
        noise_state: np.ndarray | None,
        range: np.ndarray | None,
    ) -> np.ndarray:
        if noise_state is None:
            if self.noise.state_dim:
                raise ValueError(
                    "noise_state is required for a stateful noise process: pass the array from "
                    "initial_noise_state() and advance it with advance_noise() each period"
                )
            noise_state = np.zeros(clean.shape[:-1] + (0,))
        return clean + self.noise.draw(rng, noise_state, range)


class SeekerMode(Choice):
    """Where the seeker sits: on the chaser (line of sight ``p_target - p_chaser``,
    docs/dissertation.md#measurement-geometry) or at a fixed ground site (``p_target - site``, Eq. 2.9
    literally). Members equal and print as their values (:class:`~uav_pursuit_env.checks.Choice`)."""

    ONBOARD = "onboard"
    GROUND = "ground"


class Seeker(_NoisySensor):
    """Range / azimuth / elevation sensor (Eqs. 2.8-2.9).

    Parameters
    ----------
    mode:
        A :class:`SeekerMode` or its value: ``"onboard"``: line of sight ``p_target - p_chaser`` (a
        seeker on the chaser); ``"ground"``: ``p_target - site`` (Eq. 2.9 literally, with ``site`` at
        the origin).
    site:
        Ground site position ``(3,)``, used in ground mode only.
    noise:
        A 3-component :class:`NoiseProcess` added to ``[r, azimuth, elevation]``; default white
        noise with Table 3.2's variances (:data:`SEEKER_WHITE_VARIANCE`).

    Measured angles are normalised: azimuth wrapped to (-pi, pi], elevation reflected into
    [-pi/2, pi/2] by :func:`fold_elevation`. The range is left additive (it can go negative only
    within a few sigma of zero range), matching the filter's additive Gaussian model.
    """

    dim = SEEKER_DIM

    def __init__(
        self,
        mode: SeekerMode | str = SeekerMode.ONBOARD,
        site: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        noise: NoiseProcess | None = None,
    ) -> None:
        mode = SeekerMode.parse("mode", mode)
        site_arr = np.array(site, dtype=float)
        if site_arr.shape != (3,) or not np.all(np.isfinite(site_arr)):
            raise ValueError(f"site must be three finite numbers, got {site!r}")
        site_arr.setflags(write=False)
        super().__init__(WhiteNoise(SEEKER_WHITE_VARIANCE) if noise is None else noise)
        self.mode = mode
        self.site = site_arr

    def __repr__(self) -> str:
        return f"Seeker(mode={self.mode.value!r}, site={tuple(self.site)}, noise={self.noise!r})"

    def line_of_sight(self, target_state: np.ndarray, chaser_state: np.ndarray | None = None) -> np.ndarray:
        """``p_target - p_sensor`` ``(..., 3)`` for states ``(..., 6)`` (batch axes broadcast)."""
        target = _vectors("target_state", target_state, STATE_DIM)
        if self.mode is SeekerMode.GROUND:
            return target[..., X : Z + 1] - self.site
        if chaser_state is None:
            raise ValueError("chaser_state is required by an onboard seeker")
        chaser = _vectors("chaser_state", chaser_state, STATE_DIM)
        return target[..., X : Z + 1] - chaser[..., X : Z + 1]

    def expected(self, target_state: np.ndarray, chaser_state: np.ndarray | None = None) -> np.ndarray:
        """Noise-free ``[range, azimuth, elevation]`` ``(..., 3)``."""
        return seeker_h(self.line_of_sight(target_state, chaser_state))

    def jacobian(self, target_state: np.ndarray, chaser_state: np.ndarray | None = None) -> np.ndarray:
        """``d expected / d target_state`` ``(..., 3, 6)``: ``[seeker_jacobian(los), 0]`` (H_rk, Section 3.2).

        The derivative with respect to an onboard chaser's state is the negative of the first
        three columns.
        """
        h_p = seeker_jacobian(self.line_of_sight(target_state, chaser_state))
        jac = np.zeros(h_p.shape[:-1] + (STATE_DIM,))
        jac[..., :, X : Z + 1] = h_p
        return jac

    def measure(
        self,
        target_state: np.ndarray,
        chaser_state: np.ndarray | None,
        rng: Draws | int,
        noise_state: np.ndarray | None = None,
    ) -> np.ndarray:
        """Noisy ``[range, azimuth, elevation]`` ``(..., 3)`` (Eq. 2.8: ``h_r(X_r) + v_r``).

        ``chaser_state`` may be ``None`` in ground mode. ``noise_state`` is the noise process's
        state (required for :class:`ColoredNoise`, whose current value it holds); measuring does
        not advance it -- call :meth:`advance_noise` once per period. Range-dependent noise is
        evaluated at the true range.
        """
        clean = self.expected(target_state, chaser_state)
        z = self._add_noise(rng, clean, noise_state, clean[..., RANGE])
        z[..., AZIMUTH] = wrap_angle(z[..., AZIMUTH])
        z[..., ELEVATION] = fold_elevation(z[..., ELEVATION])
        return z


class GpsImu(_NoisySensor):
    """Full-state GPS + IMU (+ air-speed) measurement ``h(X) = X`` of Eq. 2.10, ``H = I_6``.

    ``noise`` is a 6-component :class:`NoiseProcess`; default white noise with Table 3.3's
    variances (:data:`GPS_IMU_WHITE_VARIANCE`). The measured course chi is wrapped to (-pi, pi].
    """

    dim = STATE_DIM

    def __init__(self, noise: NoiseProcess | None = None) -> None:
        super().__init__(WhiteNoise(GPS_IMU_WHITE_VARIANCE) if noise is None else noise)

    def __repr__(self) -> str:
        return f"GpsImu(noise={self.noise!r})"

    def expected(self, state: np.ndarray) -> np.ndarray:
        """Noise-free measurement ``(..., 6)``: a copy of ``state``."""
        return _vectors("state", state, STATE_DIM).copy()

    def jacobian(self, state: np.ndarray) -> np.ndarray:
        """``H = I_6`` broadcast to ``(..., 6, 6)``."""
        s = _vectors("state", state, STATE_DIM)
        return np.broadcast_to(np.eye(STATE_DIM), s.shape[:-1] + (STATE_DIM, STATE_DIM)).copy()

    def measure(
        self, state: np.ndarray, rng: Draws | int, noise_state: np.ndarray | None = None
    ) -> np.ndarray:
        """Noisy state measurement ``(..., 6)`` (Eq. 2.10); ``noise_state`` as for :meth:`Seeker.measure`."""
        z = self._add_noise(rng, self.expected(state), noise_state, None)
        z[..., CHI] = wrap_angle(z[..., CHI])
        return z


# -- configuration ---------------------------------------------------------------------------
class NoiseKind(Choice):
    """A sensor's noise process (:class:`NoiseConfig`): white (:class:`WhiteNoise`, Sec. 3.2),
    colored (a first-order shaping filter, :class:`ColoredNoise`, Eq. 2.15, Sec. 3.3) or white with
    a range-dependent variance (:class:`RangeDependentVariance`, Eqs. 3.37-3.38, Sec. 3.4; seeker
    only). Members equal and print as their values (:class:`~uav_pursuit_env.checks.Choice`)."""

    WHITE = "white"
    COLORED = "colored"
    RANGE = "range"


#: The noise kinds of a GPS+IMU unit (its noise does not depend on a range).
GPS_NOISE_KINDS = (NoiseKind.WHITE, NoiseKind.COLORED)

#: The largest noise variances a configuration may set, by what the noise is on: a position or a
#: range (m^2) up to a sigma of 1,000 km; a speed ((m/s)^2) up to a sigma of MAX_SPEED; an angle
#: (rad^2) up to a sigma of pi, beyond which (half a turn) its noise carries no information. Far
#: beyond them the filters' covariances lose all conditioning (their updates fail).
MAX_POSITION_VARIANCE = 1e12
MAX_SPEED_VARIANCE = MAX_SPEED**2
MAX_ANGLE_VARIANCE = float(np.pi**2)
#: Bounds of Eqs. 3.37-3.38's ``(a0, a1, a2, alpha_phi, alpha_theta)``: the sweet spot's variance a
#: position variance, its range within 1,000 km, the growth ``a2`` at most 1 (the range's sigma grows
#: at most as fast as the range) and the angles' ``alpha`` at most 1 rad^2 per m^2 (an angle sigma of
#: a radian at the dissertation's 1 m^2 sweet spot).
RANGE_COEFFICIENT_BOUNDS = (MAX_POSITION_VARIANCE, 1e6, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor and process noise.

    seeker: a :class:`NoiseKind` or its value, ``"white"`` (Sec. 3.2), ``"colored"`` (first-order
    shaping filter, Eq. 2.15, Sec. 3.3) or ``"range"`` (range-dependent variance, Eqs. 3.37-3.38,
    Sec. 3.4).
    seeker_variance: stationary variances of [range (m^2), azimuth, elevation (rad^2)].
    seeker_bandwidth: shaping-filter bandwidths B (1/s) for colored seeker noise.
    range_coefficients: ``(a0, a1, a2, alpha_phi, alpha_theta)`` of Eqs. 3.37-3.38.
    gps: ``"white"`` or ``"colored"`` (:data:`GPS_NOISE_KINDS`); gps_variance of [x, y, z, v, gamma,
    chi]; gps_bandwidth.
    process_variance: continuous-time densities on the truth's [v, gamma, chi] channels (Eq. 3.19's
    Q, per second), applied to target and chasers; zeros for a deterministic truth.
    Variances (and densities) are bounded by what they are on (:data:`MAX_POSITION_VARIANCE`,
    :data:`MAX_SPEED_VARIANCE`, :data:`MAX_ANGLE_VARIANCE`, :data:`RANGE_COEFFICIENT_BOUNDS`).
    """

    seeker: NoiseKind = NoiseKind.WHITE
    seeker_variance: tuple[float, float, float] = tuple(SEEKER_WHITE_VARIANCE)
    seeker_bandwidth: tuple[float, float, float] = (2.0, 2.0, 2.0)
    range_coefficients: tuple[float, float, float, float, float] = (1.0, 1.0, 0.0024, 1e-5, 1e-5)
    gps: NoiseKind = NoiseKind.WHITE
    gps_variance: tuple[float, ...] = tuple(GPS_IMU_WHITE_VARIANCE)
    gps_bandwidth: tuple[float, ...] = (2.0,) * 6
    process_variance: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "seeker", NoiseKind.parse("noise.seeker", self.seeker))
        object.__setattr__(self, "gps", NoiseKind.parse("noise.gps", self.gps, GPS_NOISE_KINDS))
        position, speed, angle = MAX_POSITION_VARIANCE, MAX_SPEED_VARIANCE, MAX_ANGLE_VARIANCE
        for name, bounds in (("seeker_variance", (position, angle, angle)), ("seeker_bandwidth", (np.inf,) * 3),
                             ("range_coefficients", RANGE_COEFFICIENT_BOUNDS),
                             ("gps_variance", (position,) * 3 + (speed, angle, angle)),
                             ("gps_bandwidth", (np.inf,) * 6), ("process_variance", (speed, angle, angle))):
            values = finite_tuple(getattr(self, name), len(bounds), f"noise.{name}")
            if min(values) < 0 or (name.endswith("bandwidth") and min(values) <= 0):
                raise ValueError(f"noise.{name} must be {'positive' if 'band' in name else 'non-negative'}, got {values!r}")
            if any(value > bound for value, bound in zip(values, bounds)):
                raise ValueError(f"noise.{name} must be at most {bounds!r} component by component, got {values!r}")
            object.__setattr__(self, name, values)
        a0, _, _, alpha_phi, alpha_theta = self.range_coefficients
        if min(a0, alpha_phi, alpha_theta) <= 0:
            raise ValueError(f"noise.range_coefficients: a0, alpha_phi and alpha_theta must be positive, got "
                             f"{self.range_coefficients!r}")

    def seeker_noise(self, dt: float) -> NoiseProcess:
        """The seeker's noise process (Sections 3.2, 3.3, 3.4)."""
        if self.seeker is NoiseKind.COLORED:
            return ColoredNoise(self.seeker_bandwidth, self.seeker_variance, dt)
        if self.seeker is NoiseKind.RANGE:
            return RangeDependentVariance(*self.range_coefficients)
        return WhiteNoise(self.seeker_variance)

    def gps_noise(self, dt: float) -> NoiseProcess:
        """The GPS+IMU noise process (Sections 3.2, 3.3)."""
        if self.gps is NoiseKind.COLORED:
            return ColoredNoise(self.gps_bandwidth, self.gps_variance, dt)
        return WhiteNoise(self.gps_variance)


# -- the sensors of a batch of episodes ------------------------------------------------------
class SensorSuite:
    """Every chaser's seeker and GPS+IMU unit in ``batch`` episodes: their noise states and the
    latest readings ``gps`` ``(B, N, 6)`` and ``seeker`` ``(B, N, 3)`` (range, azimuth, elevation).

    Random numbers come from the caller's draws (:mod:`.streams`), GPS noise first, then seeker
    noise, in one place (:meth:`measure`), whichever path the kernels take; the noise states are
    drawn at :meth:`reset`."""

    def __init__(self, seeker: Seeker, gps: GpsImu, batch: int, n: int) -> None:
        self.seeker_unit, self.gps_unit = seeker, gps
        self.n = n
        self.seeker_noise = np.zeros((batch, n, seeker.noise.state_dim))
        self.gps_noise = np.zeros((batch, n, gps.noise.state_dim))
        self.gps = np.zeros((batch, n, STATE_DIM))
        self.seeker = np.zeros((batch, n, 3))

    def reset(self, idx: np.ndarray, rng: Draws) -> None:
        """Draw the noise states of episodes ``idx`` from their stationary distributions."""
        m = len(idx)
        self.seeker_noise[idx] = self.seeker_unit.initial_noise_state(rng, (m, self.n))
        self.gps_noise[idx] = self.gps_unit.initial_noise_state(rng, (m, self.n))

    def advance(self, idx: np.ndarray, rng: Draws) -> None:
        """Move the colored-noise states of episodes ``idx`` one period on (white noise has none)."""
        if len(idx) == 0:
            return
        if self.seeker_noise.shape[-1]:  # a noise state to move on (colored noise)
            self.seeker_noise[idx] = self.seeker_unit.advance_noise(rng, self.seeker_noise[idx])
        if self.gps_noise.shape[-1]:
            self.gps_noise[idx] = self.gps_unit.advance_noise(rng, self.gps_noise[idx])

    def measure(self, idx: np.ndarray, rng: Draws, target: np.ndarray, chasers: np.ndarray) -> None:
        """Readings of episodes ``idx`` (sorted and unique, as ``np.flatnonzero`` gives them) of the
        true ``target`` ``(m, 6)`` and ``chasers`` ``(m, N, 6)`` with the current noise states (Eqs.
        2.8-2.10); range-dependent seeker noise (Eqs. 3.37-3.38) takes its variance at the true range.
        Where ``idx`` is every episode the readings are written in place, with no gather or scatter."""
        m = len(idx)
        if m == 0:
            return
        every = m == self.gps.shape[0]
        seeker = self.seeker_unit
        gps_values, gps_scale = self.gps_unit.noise.draw_scaled(rng, self.gps_noise if every else self.gps_noise[idx])
        geometry = np.empty((m, self.n, 4))
        seeker_geometry(target, chasers, seeker.site, seeker.mode is SeekerMode.ONBOARD, geometry)
        true_range = geometry[..., 0]
        seeker_values, seeker_scale = seeker.noise.draw_scaled(rng, self.seeker_noise if every else self.seeker_noise[idx],
                                                               range=true_range)
        gps, readings = (self.gps, self.seeker) if every else (np.empty_like(chasers), np.empty((m, self.n, 3)))
        measure(chasers, np.ascontiguousarray(gps_values), gps_scale, np.ascontiguousarray(true_range),
                np.arctan2(geometry[..., 1], geometry[..., 2]), np.arcsin(geometry[..., 3]),
                np.ascontiguousarray(seeker_values), seeker_scale, gps, readings)
        if not every:
            self.gps[idx] = gps
            self.seeker[idx] = readings


# -- kernels: the readings of a batch ---------------------------------------------------------
def _seeker_geometry_reference(target: np.ndarray, chasers: np.ndarray, site: np.ndarray, onboard: bool,
                               out: np.ndarray) -> None:
    p = target[:, None, :3] - (chasers[..., :3] if onboard else site)
    r = np.sqrt(p[..., 0] * p[..., 0] + p[..., 1] * p[..., 1] + p[..., 2] * p[..., 2])
    out[..., 0], out[..., 1], out[..., 2] = r, p[..., 1], p[..., 0]
    out[..., 3] = np.clip(p[..., 2] / r, -1.0, 1.0)


@kernel(_seeker_geometry_reference)
def seeker_geometry(target: np.ndarray, chasers: np.ndarray, site: np.ndarray, onboard: bool,
                    out: np.ndarray) -> None:
    """The parts of :func:`seeker_h` (Eq. 2.9) before its angles, for every chaser: ``out``
    ``(B, N, 4)`` = ``[r, p_y, p_x, clip(p_z / r, -1, 1)]`` of the line of sight ``p`` = target
    ``(B, 6)`` position minus the chaser's ``(B, N, 6)`` (``onboard``) or minus ``site`` (ground).

    The caller takes ``azimuth = np.arctan2(out[..., 1], out[..., 2])`` and ``elevation =
    np.arcsin(out[..., 3])`` with NumPy on both paths: NumPy's SIMD ``arctan2`` / ``arcsin`` and
    libm's differ in the last bit.
    """
    B, N = chasers.shape[0], chasers.shape[1]
    for b in range(B):
        for i in range(N):
            if onboard:
                x = target[b, 0] - chasers[b, i, 0]
                y = target[b, 1] - chasers[b, i, 1]
                z = target[b, 2] - chasers[b, i, 2]
            else:
                x, y, z = target[b, 0] - site[0], target[b, 1] - site[1], target[b, 2] - site[2]
            r = np.sqrt(x * x + y * y + z * z)
            s = z / r
            out[b, i, 0], out[b, i, 1], out[b, i, 2] = r, y, x
            out[b, i, 3] = -1.0 if s < -1.0 else (1.0 if s > 1.0 else s)


@helper
def _fold(el: float) -> float:
    """:func:`fold_elevation` of one angle: reflect into [-pi/2, pi/2]."""
    if abs(el) <= 0.5 * np.pi:
        return el
    t = mod_2pi(el + np.pi / 2)
    return t - np.pi / 2 if t <= np.pi else 1.5 * np.pi - t


def _measure_reference(chasers: np.ndarray, gps_values: np.ndarray, gps_scale: np.ndarray, true_range: np.ndarray,
                       azimuth: np.ndarray, elevation: np.ndarray, seeker_values: np.ndarray,
                       seeker_scale: np.ndarray, gps: np.ndarray, seeker: np.ndarray) -> None:
    gps[...] = chasers + gps_values * gps_scale
    gps[..., CHI] = wrap_angle(gps[..., CHI])
    noise = seeker_values * seeker_scale
    seeker[..., RANGE] = true_range + noise[..., RANGE]
    seeker[..., AZIMUTH] = wrap_angle(azimuth + noise[..., AZIMUTH])
    seeker[..., ELEVATION] = fold_elevation(elevation + noise[..., ELEVATION])


@kernel(_measure_reference)
def measure(chasers: np.ndarray, gps_values: np.ndarray, gps_scale: np.ndarray, true_range: np.ndarray,
            azimuth: np.ndarray, elevation: np.ndarray, seeker_values: np.ndarray, seeker_scale: np.ndarray,
            gps: np.ndarray, seeker: np.ndarray) -> None:
    """Noisy sensor readings, the noise given as ``values * scale`` (:meth:`NoiseProcess.draw_scaled`):
    :meth:`GpsImu.measure` (Eq. 2.10) of chasers ``(B, N, 6)`` plus ``gps_values`` ``(B, N, 6)`` times
    ``gps_scale`` ``(6,)`` into ``gps``, chi wrapped; :meth:`Seeker.measure` (Eq. 2.8) -- the noise-free
    ``[true_range, azimuth, elevation]`` (each ``(B, N)``, Eq. 2.9) plus ``seeker_values`` ``(B, N, 3)``
    times ``seeker_scale`` ``(3,)``, the azimuth wrapped and the elevation folded
    (:func:`fold_elevation`) -- into ``seeker``.
    """
    B, N = chasers.shape[0], chasers.shape[1]
    for b in range(B):
        for i in range(N):
            for j in range(6):
                gps[b, i, j] = chasers[b, i, j] + gps_values[b, i, j] * gps_scale[j]
            gps[b, i, 5] = wrap(gps[b, i, 5])
            seeker[b, i, 0] = true_range[b, i] + seeker_values[b, i, 0] * seeker_scale[0]
            seeker[b, i, 1] = wrap(azimuth[b, i] + seeker_values[b, i, 1] * seeker_scale[1])
            seeker[b, i, 2] = _fold(elevation[b, i] + seeker_values[b, i, 2] * seeker_scale[2])
