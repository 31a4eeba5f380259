"""The tables of a scenario: one frozen dataclass per concern, each checking its own fields.

``[plant]`` (:class:`Plant`), ``[gains]``, ``[observer]`` (with ``[observer.saturation]``),
``[reference]`` (with its segments), ``[disturbance]`` (sums of sinusoids),
``[simulation]`` (with the initial state and estimate), ``[certificate]``, and the optional
tables of the loop as built (``[implementation]``, ``[measurement]``, ``[actuators]``).
Every field carries its SI unit, its meaning and whether the value is the paper's or the
toolbox's choice in its ``metadata`` (:func:`field_spec`); the report prints them.

The whole :class:`lrctl.scenario.Scenario`, the strict TOML loader and :meth:`with_` live in
:mod:`lrctl.scenario`, which re-exports every name here.

Examples
--------
>>> from lrctl.sections import Plant
>>> Plant(m_Q=1.5, m_P=0.3, L=1.0, I_Q=0.03, I_P=0.01, g=9.81).J
1.51
>>> Plant(m_Q=-1.5, m_P=0.3, L=1.0, I_Q=0.03, I_P=0.01, g=9.81)
Traceback (most recent call last):
...
lrctl.exceptions.ConfigError: m_Q: -1.5 is not allowed; must be a finite number > 0 kg
"""

from __future__ import annotations

import dataclasses
import math
import unicodedata
from dataclasses import dataclass, field

import numpy as np

from .errors import show
from .exceptions import ConfigError

__all__ = [
    "PLATFORM_FORCES", "CARRIERS", "CARRIER_BANDWIDTH_RANGE", "CARRIER_RATIO_RANGE", "MASS_RANGE", "INERTIA_RANGE", "GAIN_RANGE", "EPS_RANGE",
    "DISTURBANCE_LIMIT", "SATURATION_RANGE", "POSE_LIMIT", "MAX_OUTPUT_SAMPLES", "MAX_CONTROL_SAMPLES",
    "BYTES_PER_SAMPLE", "MAX_SAMPLES_CERTIFICATE", "MAX_SEED", "MODES", "CHANNELS",
    "field_spec", "no_control_characters", "Plant", "Gains", "Saturation", "Observer",
    "Segment", "Reference", "Sinusoid", "Disturbance", "InitialState", "InitialEstimate",
    "Simulation", "Certificate", "Measurement", "Implementation", "Actuators",
]

PLATFORM_FORCES = ("applied", "commanded")
#: ``observer.carrier`` designs (:mod:`lrctl.closed_loop`) and the filter bandwidths allowed [rad/s].
CARRIERS = ("paper", "filter")
CARRIER_BANDWIDTH_RANGE = (1e-2, 1e4)
#: ``carrier_bandwidth_ratio`` c (omega = c/eps) tested. The EHGO's modes run at |p_i|/eps: below 0.01 the lag 2 sup|beta^c'| eps/c is O(eps) in name
#: only; above 10 the filter outruns the observer and feeds c^2/eps^2 times its peaking into u2. omega, derived from eps, needs no range of its own.
CARRIER_RATIO_RANGE = (1e-2, 10.0)
#: Magnitudes lrctl is tested on (see :func:`field_spec`), shared by fields of one kind.
MASS_RANGE = (1e-3, 1e3)
INERTIA_RANGE = (1e-6, 1e3)
GAIN_RANGE = (1e-3, 1e6)
EPS_RANGE = (1e-5, 10.0)
#: Disturbance amplitudes and offsets [m/s^2 or rad/s^2]; the default's are 1.
DISTURBANCE_LIMIT = 1e4
SATURATION_RANGE = (1e-6, 1e6)
#: Poses, velocities and estimates in the initial state and the reference [m, rad, per s].
POSE_LIMIT = 1e3
#: Upper bounds of the run's size, checked before any work starts.
MAX_OUTPUT_SAMPLES = 1_000_000
#: Control periods of a sampled-data run (``rate_hz * t_final``): its cost and its noise
#: table (four floats a period) grow with it, so it is capped before the run starts.
MAX_CONTROL_SAMPLES = 10_000_000
#: Memory of one output sample (ehgo: the state, ~45 logged signals, their table and CSV
#: text, the temporaries of the logging pass), an estimate [bytes].
BYTES_PER_SAMPLE = 2048
MAX_SAMPLES_CERTIFICATE = 1_000_000
MAX_SEED = 2**32 - 1
#: Upper limit of ``certificate.cross_term_solves`` (each solve takes seconds).
MAX_CROSS_TERM_SOLVES = 200
MODES = ("state", "ehgo", "nominal")
CHANNELS = ("x", "y", "alpha", "beta")


def field_spec(unit: str, doc: str, *, toolbox: bool = True, tested: tuple[float, float] | None = None) -> dict:
    """Field metadata: SI unit, one-line meaning, and whether the value is the toolbox's
    choice (the paper gives no physical numbers) rather than the paper's.

    ``tested = (lo, hi)``: the magnitudes ``lo <= |value| <= hi`` (every entry of a list;
    ``lo = 0`` admits zero) over which lrctl's numerics were checked (``verify`` and a short
    ``simulate`` at both ends, tests/test_scenario.py). Outside it the linear algebra
    overflows, the LMIs lose their meaning or a run never ends, so a value outside is a
    config error rather than a traceback or a silent nonsense result.
    """
    return {"unit": unit, "doc": doc, "toolbox_choice": toolbox, "tested": tested}


def _positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(name, f"{show(value)} is not allowed; must be a finite number > 0 {unit}".rstrip())


def _finite(name: str, value: float, unit: str = "") -> None:
    if not math.isfinite(value):
        raise ConfigError(name, f"{show(value)} is not allowed; must be finite {unit}".rstrip())


def _check_tested(obj) -> None:
    """Every field of ``obj`` with a ``tested`` range lies inside it (see :func:`field_spec`)."""
    for f in dataclasses.fields(obj):
        bounds = f.metadata.get("tested")
        if bounds is None:
            continue
        lo, hi = bounds
        value = getattr(obj, f.name)
        if value is None:  # an optional field left out
            continue
        for v in (value if isinstance(value, tuple) else (value,)):
            if not (lo <= abs(v) <= hi or (lo == 0 and v == 0)):
                what = f"{lo:g} <= |{f.name}| <= {hi:g}" if lo > 0 else f"|{f.name}| <= {hi:g}"
                unit = f.metadata["unit"]
                unit = f" {unit}" if unit and unit != "-" else ""
                raise ConfigError(
                    f.name,
                    f"{show(v)} is outside the range lrctl is tested on; allowed: {what}{unit}",
                )


def no_control_characters(name: str, text: str) -> None:
    """Reject control and format characters in a name (they would corrupt one-line errors,
    file names and the report)."""
    bad = next((c for c in text if unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp")), None)
    if bad is not None:
        raise ConfigError(name, f"{show(text)} contains the control character {bad!r}; "
                                "allowed: printable characters only")


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True, kw_only=True)
class Plant:
    """Physical parameters of carrier, rod and platform (paper §II-A)."""

    m_Q: float = field(metadata=field_spec("kg", "carrier UAV mass", tested=MASS_RANGE))
    m_P: float = field(metadata=field_spec("kg", "platform mass", tested=MASS_RANGE))
    L: float = field(metadata=field_spec("m", "rod length (carrier centre to platform centre)", tested=(1e-2, 1e2)))
    I_Q: float = field(metadata=field_spec("kg m^2", "carrier moment of inertia", tested=INERTIA_RANGE))
    I_P: float = field(metadata=field_spec("kg m^2", "platform moment of inertia", tested=INERTIA_RANGE))
    g: float = field(metadata=field_spec("m/s^2", "gravitational acceleration", tested=(1e-1, 1e2)))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _positive(f.name, getattr(self, f.name), f.metadata["unit"])
        _check_tested(self)

    @property
    def m(self) -> float:
        """Total mass m_P + m_Q [kg]."""
        return self.m_P + self.m_Q

    @property
    def a(self) -> float:
        """Coupling m_Q L [kg m]."""
        return self.m_Q * self.L

    @property
    def J(self) -> float:
        """Rotational inertia about the platform centre I_P + m_Q L^2 [kg m^2]."""
        return self.I_P + self.m_Q * self.L**2

    def as_array(self) -> np.ndarray:
        """``[m_Q, m_P, L, I_Q, I_P, g]``, the layout the compiled kernels read."""
        return np.array([self.m_Q, self.m_P, self.L, self.I_Q, self.I_P, self.g])


def _second_order_eigenvalues(kp: float, kd: float) -> np.ndarray:
    return np.roots([1.0, kd, kp])


def _fmt_eigs(eigs) -> str:
    return "[" + ", ".join(f"{complex(e).real:.4g}{complex(e).imag:+.4g}j" for e in eigs) + "]"


@dataclass(frozen=True, kw_only=True)
class Gains:
    """Feedback gains of (6)/(10): platform ``-k1 e1 - k2 e2``, carrier ``-k3 b1 - k4 b2``."""

    k1: float = field(metadata=field_spec("1/s^2", "platform position gain (A_e)", tested=GAIN_RANGE))
    k2: float = field(metadata=field_spec("1/s", "platform velocity gain (A_e)", tested=GAIN_RANGE))
    k3: float = field(metadata=field_spec("1/s^2", "carrier attitude gain (A_beta)", tested=GAIN_RANGE))
    k4: float = field(metadata=field_spec("1/s", "carrier rate gain (A_beta)", tested=GAIN_RANGE))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _finite(f.name, getattr(self, f.name), f.metadata["unit"])
        for matrix, kp, kd in (("A_e", "k1", "k2"), ("A_beta", "k3", "k4")):
            # s^2 + kd s + kp is Hurwitz iff kp > 0 and kd > 0; the eigenvalues are only
            # for the message (np.roots would overflow on huge gains).
            if not (getattr(self, kp) > 0 and getattr(self, kd) > 0):
                with np.errstate(all="ignore"):
                    eigs = _second_order_eigenvalues(getattr(self, kp), getattr(self, kd))
                raise ConfigError(
                    f"{kp}/{kd}",
                    f"({show(getattr(self, kp))}, {show(getattr(self, kd))}) make {matrix} non-Hurwitz, "
                    f"eigenvalues {_fmt_eigs(eigs)}; allowed: {kp} > 0 and {kd} > 0",
                )
        _check_tested(self)

    def platform_matrix(self) -> np.ndarray:
        """A_e (6x6) of (7a)."""
        eye = np.eye(3)
        return np.block([[np.zeros((3, 3)), eye], [-self.k1 * eye, -self.k2 * eye]])

    def carrier_matrix(self) -> np.ndarray:
        """A_beta (2x2) of (7b)."""
        return np.array([[0.0, 1.0], [-self.k3, -self.k4]])


@dataclass(frozen=True, kw_only=True)
class Saturation:
    """Levels at which estimates are clipped before they reach the control (peaking).

    Each estimate is clipped componentwise to ``[-level, level]``. ``lrctl verify`` checks
    that these levels contain the bounds of the compact set of interest, so that the
    saturation is inactive there, as the proof needs.
    """

    e1: float = field(metadata=field_spec("m, m, rad", "platform position error estimate", tested=SATURATION_RANGE))
    e2: float = field(metadata=field_spec("m/s, m/s, rad/s", "platform velocity error estimate", tested=SATURATION_RANGE))
    sigma_q: float = field(metadata=field_spec("m/s^2, m/s^2, rad/s^2", "platform disturbance estimate", tested=SATURATION_RANGE))
    beta1: float = field(metadata=field_spec("rad", "carrier attitude error estimate", tested=SATURATION_RANGE))
    beta2: float = field(metadata=field_spec("rad/s", "carrier rate error estimate", tested=SATURATION_RANGE))
    varsigma_beta: float = field(metadata=field_spec("rad/s^2", "carrier lumped disturbance estimate", tested=SATURATION_RANGE))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _positive(f.name, getattr(self, f.name), f.metadata["unit"])
        _check_tested(self)

    def as_array(self) -> np.ndarray:
        """Per-state clip levels in the order of the observer state (12 entries)."""
        return np.array(
            [self.e1] * 3 + [self.e2] * 3 + [self.sigma_q] * 3
            + [self.beta1, self.beta2, self.varsigma_beta]
        )


@dataclass(frozen=True, kw_only=True)
class Observer:
    """EHGO settings (paper §III-B)."""

    eps: float = field(metadata=field_spec("s", "high-gain parameter epsilon; physical poles are poles/eps", tested=EPS_RANGE))
    poles: tuple[float, ...] = field(metadata=field_spec("1/s", "normalized observer poles (3, real, Re < 0)", tested=(1e-2, 1e2)))
    platform_force: str = field(
        metadata=field_spec("-", "force fed to the platform observer: 'applied' tau(u1,u3,beta) or 'commanded' tau^c")
    )
    saturation: Saturation = field(metadata=field_spec("", "saturation levels of the estimates"))
    carrier: str | None = field(default=None, metadata=field_spec("-", "carrier channel: 'paper' (EHGO on beta - beta^c-hat, (9)/(10c)) or 'filter' (command filter on beta^c-hat, EHGO on beta - beta_f estimating sigma_beta); absent means 'paper'"))
    carrier_bandwidth: float | None = field(default=None, metadata=field_spec("rad/s", "bandwidth omega of the critically damped command filter, fixed (carrier = 'filter' only; this or carrier_bandwidth_ratio)"))
    carrier_bandwidth_ratio: float | None = field(default=None, metadata=field_spec("-", "the filter's bandwidth in units of 1/eps: omega = carrier_bandwidth_ratio / eps, rescaled with eps (carrier = 'filter' only; this or carrier_bandwidth)", tested=CARRIER_RATIO_RANGE))

    def __post_init__(self):
        if self.carrier is not None and self.carrier not in CARRIERS:  # None (absent): the paper's
            raise ConfigError("carrier", f"{show(self.carrier)} is not allowed; allowed: {', '.join(CARRIERS)}")
        (lo, hi), w, c = CARRIER_BANDWIDTH_RANGE, self.carrier_bandwidth, self.carrier_bandwidth_ratio
        given = [(name, v) for name, v in (("carrier_bandwidth", w), ("carrier_bandwidth_ratio", c)) if v is not None]
        if self.carrier != "filter" and given:
            raise ConfigError(given[0][0], f"{show(given[0][1])} is not allowed with carrier = 'paper'; allowed: only with carrier = 'filter'")
        if self.carrier == "filter" and not given:
            raise ConfigError("carrier_bandwidth", "missing key; carrier = 'filter' needs the filter's bandwidth: carrier_bandwidth (a number [rad/s]) or carrier_bandwidth_ratio (dimensionless, omega = ratio / eps)")
        if len(given) == 2:
            raise ConfigError("carrier_bandwidth_ratio", f"{show(c)} is not allowed with carrier_bandwidth = {show(w)}; allowed: one of carrier_bandwidth (fixed omega [rad/s]) and carrier_bandwidth_ratio (omega = ratio / eps)")
        if w is not None and not (math.isfinite(w) and lo <= w <= hi):
            raise ConfigError("carrier_bandwidth", f"{show(w)} is not allowed; allowed: {lo:g} <= carrier_bandwidth <= {hi:g} rad/s")
        if c is not None:  # its range: _check_tested below
            _positive("carrier_bandwidth_ratio", c, "")
        _positive("eps", self.eps, "s")
        if len(self.poles) != 3:
            raise ConfigError("poles", f"{show(list(self.poles))} has {len(self.poles)} entries; the EHGO needs 3 normalized poles [1/s]")
        for p in self.poles:
            _finite("poles", p, "1/s")
        if any(p >= 0 for p in self.poles):
            raise ConfigError("poles", f"{show(list(self.poles))} has a pole with Re >= 0; allowed: every pole < 0 (normalized, 1/s)")
        if self.platform_force not in PLATFORM_FORCES:
            raise ConfigError("platform_force", f"{show(self.platform_force)} is not allowed; allowed: {', '.join(PLATFORM_FORCES)}")
        _check_tested(self)

    @property
    def filter_bandwidth(self) -> float | None:
        """The command filter's omega at this eps [rad/s]: ``carrier_bandwidth`` or ``carrier_bandwidth_ratio / eps`` (None: the
        paper's design). Every consumer reads this, not the keys, so a change of eps rescales an eps-scaled filter."""
        return self.carrier_bandwidth if self.carrier_bandwidth_ratio is None else self.carrier_bandwidth_ratio / self.eps


@dataclass(frozen=True, kw_only=True)
class Segment:
    """One rest-to-rest polynomial segment of the reference."""

    target: tuple[float, float, float] = field(metadata=field_spec("m, m, rad", "pose (x_P, y_P, alpha) at the end of the segment", toolbox=False, tested=(0, POSE_LIMIT)))
    duration: float = field(metadata=field_spec("s", "duration of the segment", toolbox=False, tested=(1e-3, 1e5)))

    def __post_init__(self):
        for v in self.target:
            _finite("target", v, "(m, m, rad)")
        _positive("duration", self.duration, "s")
        _check_tested(self)


@dataclass(frozen=True, kw_only=True)
class Reference:
    """Desired platform pose q^d(t): chained rest-to-rest polynomial segments (paper §V)."""

    start: tuple[float, float, float] = field(metadata=field_spec("m, m, rad", "pose at t = 0", toolbox=False, tested=(0, POSE_LIMIT)))
    zero_derivatives: int = field(
        metadata=field_spec("-", "derivatives 1..r vanish at both ends of a segment; degree 2r+1 (r = 4: the paper's 9th order)", toolbox=False)
    )
    segments: tuple[Segment, ...] = field(metadata=field_spec("", "segments in order", toolbox=False))

    def __post_init__(self):
        for v in self.start:
            _finite("start", v, "(m, m, rad)")
        if not (isinstance(self.zero_derivatives, int) and 4 <= self.zero_derivatives <= 8):
            raise ConfigError("zero_derivatives", f"{show(self.zero_derivatives)} is not allowed; allowed: an integer 4..8 "
                              "(the controller differentiates q^d four times, so derivatives 1..4 must vanish at the joints)")
        if not self.segments:
            raise ConfigError("segments", "is empty; allowed: at least one segment")
        if len(self.segments) > 1000:
            raise ConfigError("segments", f"has {len(self.segments)} entries; allowed: at most 1000")
        _check_tested(self)

    @property
    def duration(self) -> float:
        return sum(s.duration for s in self.segments)


@dataclass(frozen=True, kw_only=True)
class Sinusoid:
    """One term ``amplitude * sin(omega t + phase) + offset`` of a disturbance channel."""

    amplitude: float = field(metadata=field_spec("channel unit", "amplitude", toolbox=False, tested=(0, DISTURBANCE_LIMIT)))
    omega: float = field(metadata=field_spec("rad/s", "angular frequency", toolbox=False, tested=(0, 1e3)))
    phase: float = field(metadata=field_spec("rad", "phase", toolbox=False, tested=(0, 1e3)))
    offset: float = field(metadata=field_spec("channel unit", "constant offset", toolbox=False, tested=(0, DISTURBANCE_LIMIT)))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _finite(f.name, getattr(self, f.name), f.metadata["unit"])
        _check_tested(self)


@dataclass(frozen=True, kw_only=True)
class Disturbance:
    """Lumped disturbances sigma_q (x, y, alpha) and sigma_beta, as sums of sinusoids.

    ``x`` and ``y`` are in m/s^2, ``alpha`` and ``beta`` in rad/s^2 (they enter the
    accelerations, eqs. (3) and (4)).
    """

    x: tuple[Sinusoid, ...] = field(metadata=field_spec("m/s^2", "sigma_q, x channel", toolbox=False))
    y: tuple[Sinusoid, ...] = field(metadata=field_spec("m/s^2", "sigma_q, y channel", toolbox=False))
    alpha: tuple[Sinusoid, ...] = field(metadata=field_spec("rad/s^2", "sigma_q, alpha channel", toolbox=False))
    beta: tuple[Sinusoid, ...] = field(metadata=field_spec("rad/s^2", "sigma_beta", toolbox=False))

    def __post_init__(self):
        for name in CHANNELS:
            if len(getattr(self, name)) > 100:
                raise ConfigError(name, f"has {len(getattr(self, name))} terms; allowed: at most 100 per channel")

    def as_array(self) -> np.ndarray:
        """Rows ``(channel index, amplitude, omega, phase, offset)`` for the kernels."""
        rows = [
            (float(i), s.amplitude, s.omega, s.phase, s.offset)
            for i, name in enumerate(CHANNELS)
            for s in getattr(self, name)
        ]
        return np.array(rows, dtype=float).reshape(-1, 5)

    def bound(self, channel: str) -> float:
        """Sup over t of |sigma| on a channel: the sum of |amplitude| plus |sum of offsets|."""
        terms = getattr(self, channel)
        return sum(abs(s.amplitude) for s in terms) + abs(sum(s.offset for s in terms))

    def derivative_bound(self, channel: str, order: int) -> float:
        """Sup over t of |d^k sigma / dt^k| for k >= 1: the sum of |amplitude| omega^k."""
        return sum(abs(s.amplitude) * abs(s.omega) ** order for s in getattr(self, channel))


@dataclass(frozen=True, kw_only=True)
class InitialState:
    """Initial plant state."""

    q1: tuple[float, float, float] = field(metadata=field_spec("m, m, rad", "platform pose (x_P, y_P, alpha)", toolbox=False, tested=(0, POSE_LIMIT)))
    q1_dot: tuple[float, float, float] = field(metadata=field_spec("m/s, m/s, rad/s", "platform velocity", tested=(0, POSE_LIMIT)))
    beta: float = field(metadata=field_spec("rad", "carrier attitude", tested=(0, POSE_LIMIT)))
    beta_dot: float = field(metadata=field_spec("rad/s", "carrier rate", tested=(0, POSE_LIMIT)))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            for v in np.atleast_1d(getattr(self, f.name)):
                _finite(f.name, float(v), f.metadata["unit"])
        _check_tested(self)
        if abs(self.beta) >= math.pi / 2:
            raise ConfigError("beta", f"{show(self.beta)} is not allowed; allowed: |beta| < pi/2 rad")


@dataclass(frozen=True, kw_only=True)
class InitialEstimate:
    """Initial observer state (estimates of e1, e2, sigma_q, beta~1, beta~2, varsigma_beta).

    Anything other than the true initial values is an initial estimation error: use it to
    show peaking and what saturation does about it.
    """

    e1: tuple[float, float, float] = field(metadata=field_spec("m, m, rad", "estimate of e1", tested=(0, POSE_LIMIT)))
    e2: tuple[float, float, float] = field(metadata=field_spec("m/s, m/s, rad/s", "estimate of e2", tested=(0, POSE_LIMIT)))
    sigma_q: tuple[float, float, float] = field(metadata=field_spec("m/s^2, m/s^2, rad/s^2", "estimate of sigma_q", tested=(0, POSE_LIMIT)))
    beta1: float = field(metadata=field_spec("rad", "estimate of beta~1", tested=(0, POSE_LIMIT)))
    beta2: float = field(metadata=field_spec("rad/s", "estimate of beta~2", tested=(0, POSE_LIMIT)))
    varsigma_beta: float = field(metadata=field_spec("rad/s^2", "estimate of varsigma_beta", tested=(0, POSE_LIMIT)))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            for v in np.atleast_1d(getattr(self, f.name)):
                _finite(f.name, float(v), f.metadata["unit"])
        _check_tested(self)

    def as_array(self) -> np.ndarray:
        return np.array([*self.e1, *self.e2, *self.sigma_q, self.beta1, self.beta2, self.varsigma_beta])


@dataclass(frozen=True, kw_only=True)
class Simulation:
    """Simulation settings."""

    mode: str = field(metadata=field_spec("-", "'ehgo' (output feedback, Theorem 1), 'state' (Lemma 1) or 'nominal' (no disturbance estimate)"))
    t_final: float = field(metadata=field_spec("s", "end time"))
    settle_time: float = field(metadata=field_spec("s", "errors after this time are reported as 'after settle'"))
    output_dt: float = field(metadata=field_spec("s", "spacing of the written time series"))
    rtol: float = field(metadata=field_spec("-", "relative tolerance of the integrator"))
    atol: float = field(metadata=field_spec("state unit", "absolute tolerance of the integrator: as given for the plant states; atol / eps^(k-1) on the ehgo estimates of level k (1 position-like, 2 velocity-like, 3 disturbance-like), the observer's own scale; the platform chains are integrated as eta1 = (e1 - e1^)/eps^2, eta2 = (e2 - e2^)/eps and sigma_q^, each with atol / eps^2"))
    position_tolerance: float = field(metadata=field_spec("m", "largest |x - x^d|, |y - y^d| after settle_time of a run that tracks; above it the run is 'not tracking' (exit 1)"))
    angle_tolerance: float = field(metadata=field_spec("rad", "largest |alpha - alpha^d| after settle_time of a run that tracks; above it the run is 'not tracking' (exit 1)"))
    max_wall_s: float = field(metadata=field_spec("s", "wall-clock budget of one run; a run that needs longer stops with status 'budget' (exit 1, nothing written)"))
    initial_state: InitialState = field(metadata=field_spec("", "initial plant state"))
    initial_estimate: InitialEstimate = field(metadata=field_spec("", "initial observer state"))

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError("mode", f"{show(self.mode)} is not allowed; allowed: {', '.join(MODES)}")
        _positive("t_final", self.t_final, "s")
        if not (math.isfinite(self.settle_time) and 0 <= self.settle_time < self.t_final):
            raise ConfigError("settle_time", f"{show(self.settle_time)} is not allowed; allowed: 0 <= settle_time < t_final = {self.t_final!r} s")
        _positive("output_dt", self.output_dt, "s")
        if self.output_dt > self.t_final:
            raise ConfigError("output_dt", f"{show(self.output_dt)} is not allowed; allowed: 0 < output_dt <= t_final = {self.t_final!r} s")
        self._check_size()
        if not (1e-13 <= self.rtol <= 1e-2):
            raise ConfigError("rtol", f"{show(self.rtol)} is not allowed; allowed: 1e-13 <= rtol <= 1e-2")
        if not (0 < self.atol <= 1e-2):
            raise ConfigError("atol", f"{show(self.atol)} is not allowed; allowed: 0 < atol <= 1e-2")
        _positive("position_tolerance", self.position_tolerance, "m")
        _positive("angle_tolerance", self.angle_tolerance, "rad")
        if not (math.isfinite(self.max_wall_s) and 0 < self.max_wall_s <= 86400):
            raise ConfigError("max_wall_s", f"{show(self.max_wall_s)} is not allowed; allowed: 0 < max_wall_s <= 86400 s")

    @property
    def output_samples(self) -> float:
        """Number of output samples (at most; a float, since it may be astronomically large
        or infinite)."""
        return self.t_final / self.output_dt + 2

    def _check_size(self) -> None:
        """The output series must fit :data:`MAX_OUTPUT_SAMPLES` and its memory estimate,
        before any work starts."""
        n = self.output_samples
        if n <= MAX_OUTPUT_SAMPLES:
            return
        raise ConfigError(
            "output_dt",
            f"{show(self.output_dt)} s with t_final = {self.t_final:g} s needs {n:.3g} output samples "
            f"(about {_bytes(n * BYTES_PER_SAMPLE)} of memory); allowed: at most {MAX_OUTPUT_SAMPLES} samples "
            f"(about {_bytes(MAX_OUTPUT_SAMPLES * BYTES_PER_SAMPLE)}): output_dt >= "
            f"{self.t_final / (MAX_OUTPUT_SAMPLES - 2):.3g} s at this t_final, or t_final <= "
            f"{self.output_dt * (MAX_OUTPUT_SAMPLES - 2):.3g} s at this output_dt",
        )


def _bytes(n: float) -> str:
    if not math.isfinite(n):
        return "unbounded"
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000:
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} EB"


@dataclass(frozen=True, kw_only=True)
class Certificate:
    """Settings of the stability certificate (``lrctl verify``)."""

    delta: float = field(metadata=field_spec("rad", "bound on |beta~1| that Omega_beta guarantees (Assumption 2)"))
    samples: int = field(metadata=field_spec("-", "random samples of the domain for sampled bounds"))
    seed: int = field(metadata=field_spec("-", "seed of the sampler (results are reproducible)"))
    eps_grid: tuple[float, ...] = field(metadata=field_spec("s", "log grid of eps for the empirical bracket and the report's sweep"))
    cross_term_solves: int | None = field(default=None, metadata=field_spec("-", "LMI solves (each about 2 s) the x-eta cross-term LMI may spend extending the certified eps* beyond the block-diagonal LMI's; absent means no extension"))

    def __post_init__(self):
        if not (math.isfinite(self.delta) and 0 < self.delta < math.pi / 2):
            raise ConfigError("delta", f"{show(self.delta)} is not allowed; allowed: 0 < delta < pi/2 rad")
        if not (isinstance(self.samples, int) and 100 <= self.samples <= MAX_SAMPLES_CERTIFICATE):
            raise ConfigError("samples", f"{show(self.samples)} is not allowed; allowed: an integer "
                                         f"100..{MAX_SAMPLES_CERTIFICATE} (memory grows with it)")
        if not (isinstance(self.seed, int) and 0 <= self.seed <= MAX_SEED):
            raise ConfigError("seed", f"{show(self.seed)} is not allowed; allowed: an integer 0..{MAX_SEED}")
        lo, hi = EPS_RANGE
        if not (1 <= len(self.eps_grid) <= 64) or any(not (lo <= e <= hi) for e in self.eps_grid):
            raise ConfigError("eps_grid", f"{show(list(self.eps_grid))} is not allowed; allowed: 1 to 64 values "
                                          f"of eps, each {lo:g} <= eps <= {hi:g} s")
        if self.cross_term_solves is not None and not (
                isinstance(self.cross_term_solves, int) and 1 <= self.cross_term_solves <= MAX_CROSS_TERM_SOLVES):
            raise ConfigError("cross_term_solves", f"{show(self.cross_term_solves)} is not allowed; allowed: an "
                                                   f"integer 1..{MAX_CROSS_TERM_SOLVES}, or leave the key out")


# --------------------------------------------------------------------------- the loop as built (issue 13)
# Optional tables: absent from a file means "off" and the attribute is None; `dumps` omits
# them, so a scenario without them keeps its text, its digest and its numbers. A table that
# is present is loaded as strictly as any other (every key required). They describe the
# output-feedback loop as built (mode "ehgo"); the "state" and "nominal" modes are the
# idealized references that read the true states continuously, and do not use them.


@dataclass(frozen=True, kw_only=True)
class Measurement:
    """What the sensors deliver: measured = true + bias + noise, ``delay`` seconds late.

    Channels in the order x, y, alpha (q1) and beta. The noise is Gaussian, drawn once per
    sample period of ``[implementation]`` (and held over it) by numpy's
    ``Generator(PCG64(seed))`` before the run: the same seed gives the same run anywhere.
    """

    std: tuple[float, float, float, float] = field(metadata=field_spec("m, m, rad, rad", "noise standard deviation per channel (x, y, alpha, beta)"))
    bias: tuple[float, float, float, float] = field(metadata=field_spec("m, m, rad, rad", "constant bias per channel"))
    delay: float = field(metadata=field_spec("s", "measurement delay, a whole number of sample periods"))
    seed: int = field(metadata=field_spec("-", "seed of the noise (PCG64)"))

    def __post_init__(self):
        if any(not (math.isfinite(v) and v >= 0) for v in self.std):
            raise ConfigError("std", f"{list(self.std)!r} is not allowed; allowed: 4 standard deviations >= 0 (m, m, rad, rad)")
        for v in self.bias:
            _finite("bias", v, "(m, m, rad, rad)")
        if not (math.isfinite(self.delay) and self.delay >= 0):
            raise ConfigError("delay", f"{self.delay!r} is not allowed; allowed: delay >= 0 s")
        if not (0 <= self.seed < 2**63):
            raise ConfigError("seed", f"{self.seed!r} is not allowed; allowed: an integer 0 <= seed < 2^63")


@dataclass(frozen=True, kw_only=True)
class Implementation:
    """Sampled-data implementation: the controller and the EHGO run at ``rate_hz`` with
    zero-order-hold outputs, the observer discretized exactly; the plant stays continuous."""

    rate_hz: float = field(metadata=field_spec("Hz", "sample rate f_s of controller and observer"))

    def __post_init__(self):
        _positive("rate_hz", self.rate_hz, "Hz")


@dataclass(frozen=True, kw_only=True)
class Actuators:
    """Rotor thrust limits: two carrier rotors and two platform rotors.

    Allocation: the carrier rotors sit at ``-carrier_arm`` and ``+carrier_arm`` from its
    centre, so ``f1 + f2 = u1`` and ``carrier_arm (f2 - f1) = u2``; the platform rotors
    both push along its axis, ``f3 = f4 = u3 / 2``. Each force is clipped to its limits and
    the applied ``u1, u2, u3`` are recomputed from the clipped forces.

    ``thrust_rate_max`` (optional; absent: no rate limit) bounds how fast each rotor's force
    can change: from one sample to the next it moves by at most ``thrust_rate_max / rate_hz``
    (the first sample has no previous force and is not rate limited).
    """

    carrier_arm: float = field(metadata=field_spec("m", "distance of each carrier rotor from the carrier's centre"))
    thrust_min: tuple[float, float, float, float] = field(metadata=field_spec("N", "least force of rotors (carrier 1, carrier 2, platform 1, platform 2)"))
    thrust_max: tuple[float, float, float, float] = field(metadata=field_spec("N", "largest force of the same rotors"))
    thrust_rate_max: tuple[float, float, float, float] | None = field(
        default=None, metadata=field_spec("N/s", "largest |d f / d t| of the same rotors (optional: absent, no rate limit)"))

    def __post_init__(self):
        _positive("carrier_arm", self.carrier_arm, "m")
        for name in ("thrust_min", "thrust_max"):
            for v in getattr(self, name):
                _finite(name, v, "N")
        if any(lo >= hi for lo, hi in zip(self.thrust_min, self.thrust_max)):
            raise ConfigError("thrust_max", f"{list(self.thrust_max)!r} is not allowed; allowed: thrust_max > thrust_min "
                                            f"= {list(self.thrust_min)!r} N for every rotor")
        if self.thrust_rate_max is not None:
            for v in self.thrust_rate_max:
                _positive("thrust_rate_max", v, "N/s")

    def as_array(self) -> np.ndarray:
        """``[carrier_arm, thrust_min (4), thrust_max (4), thrust_rate_max (4)]``, the layout
        the sampled loop reads (rates of ``inf`` without a rate limit)."""
        rates = (math.inf,) * 4 if self.thrust_rate_max is None else self.thrust_rate_max
        return np.array([self.carrier_arm, *self.thrust_min, *self.thrust_max, *rates])
