"""Scenario files: TOML mapped onto frozen dataclasses.

A scenario has one table per concern, kept apart: ``[plant]``, ``[gains]``,
``[observer]``, ``[reference]``, ``[disturbance]``, ``[simulation]`` and ``[certificate]``.
Loading follows Drake's typed YAML: every key maps onto a dataclass field, unknown keys are
errors (with the closest valid key suggested), and no missing key is ever filled in. Units
are SI and documented per field in the ``metadata`` of each field (``unit`` and ``doc``),
which is also what the report prints.

The default scenario (docs/theory.md, "The default scenario") ships inside the package
(``lrctl/data/paper.toml``) and as ``analysis/paper.toml``; :func:`default_scenario` loads
it. Change fields in code with :meth:`Scenario.with_` (or :meth:`Scenario.replace` with
dotted paths): the copy is built by the same code as a loaded file.

Examples
--------
>>> from lrctl.scenario import default_scenario, dumps, loads
>>> sc = default_scenario()
>>> loads(dumps(sc)) == sc
True
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import math
import tomllib
import typing
import unicodedata
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import escape, show, truncate
from .exceptions import ConfigError

PLATFORM_FORCES = ("applied", "commanded")
#: Magnitudes lrctl is tested on (see :func:`_spec`), shared by fields of one kind.
MASS_RANGE = (1e-3, 1e3)
INERTIA_RANGE = (1e-6, 1e3)
GAIN_RANGE = (1e-6, 1e6)
EPS_RANGE = (1e-5, 1.0)
#: Disturbance amplitudes and offsets [m/s^2 or rad/s^2]; the default's are 1.
DISTURBANCE_LIMIT = 1e4
SATURATION_RANGE = (1e-6, 1e6)
#: Poses, velocities and estimates in the initial state and the reference [m, rad, per s].
POSE_LIMIT = 1e3
#: Upper bounds of the run's size, checked before any work starts.
MAX_OUTPUT_SAMPLES = 1_000_000
#: Memory of one output sample (ehgo: the state, ~45 logged signals, their table and CSV
#: text, the temporaries of the logging pass), an estimate [bytes].
BYTES_PER_SAMPLE = 2048
MAX_SAMPLES_CERTIFICATE = 1_000_000
MAX_SEED = 2**32 - 1
MAX_NAME_LENGTH = 120
#: Text limits, checked before the TOML parser sees the text.
MAX_FILE_BYTES = 1_000_000
MAX_NESTING = 32
MODES = ("state", "ehgo", "nominal")
CHANNELS = ("x", "y", "alpha", "beta")


def _spec(unit: str, doc: str, *, toolbox: bool = True, tested: tuple[float, float] | None = None) -> dict:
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
    """Every field of ``obj`` with a ``tested`` range lies inside it (see :func:`_spec`)."""
    for f in dataclasses.fields(obj):
        bounds = f.metadata.get("tested")
        if bounds is None:
            continue
        lo, hi = bounds
        value = getattr(obj, f.name)
        for v in (value if isinstance(value, tuple) else (value,)):
            if not (lo <= abs(v) <= hi or (lo == 0 and v == 0)):
                what = f"{lo:g} <= |{f.name}| <= {hi:g}" if lo > 0 else f"|{f.name}| <= {hi:g}"
                unit = f.metadata["unit"]
                unit = f" {unit}" if unit and unit != "-" else ""
                raise ConfigError(
                    f.name,
                    f"{show(v)} is outside the range lrctl is tested on; allowed: {what}{unit}",
                )


def _no_control_characters(name: str, text: str) -> None:
    bad = next((c for c in text if unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp")), None)
    if bad is not None:
        raise ConfigError(name, f"{show(text)} contains the control character {bad!r}; "
                                "allowed: printable characters only")


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True, kw_only=True)
class Plant:
    """Physical parameters of carrier, rod and platform (paper §II-A)."""

    m_Q: float = field(metadata=_spec("kg", "carrier UAV mass", tested=MASS_RANGE))
    m_P: float = field(metadata=_spec("kg", "platform mass", tested=MASS_RANGE))
    L: float = field(metadata=_spec("m", "rod length (carrier centre to platform centre)", tested=(1e-2, 1e2)))
    I_Q: float = field(metadata=_spec("kg m^2", "carrier moment of inertia", tested=INERTIA_RANGE))
    I_P: float = field(metadata=_spec("kg m^2", "platform moment of inertia", tested=INERTIA_RANGE))
    g: float = field(metadata=_spec("m/s^2", "gravitational acceleration", tested=(1e-1, 1e2)))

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

    k1: float = field(metadata=_spec("1/s^2", "platform position gain (A_e)", tested=GAIN_RANGE))
    k2: float = field(metadata=_spec("1/s", "platform velocity gain (A_e)", tested=GAIN_RANGE))
    k3: float = field(metadata=_spec("1/s^2", "carrier attitude gain (A_beta)", tested=GAIN_RANGE))
    k4: float = field(metadata=_spec("1/s", "carrier rate gain (A_beta)", tested=GAIN_RANGE))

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

    e1: float = field(metadata=_spec("m, m, rad", "platform position error estimate", tested=SATURATION_RANGE))
    e2: float = field(metadata=_spec("m/s, m/s, rad/s", "platform velocity error estimate", tested=SATURATION_RANGE))
    sigma_q: float = field(metadata=_spec("m/s^2, m/s^2, rad/s^2", "platform disturbance estimate", tested=SATURATION_RANGE))
    beta1: float = field(metadata=_spec("rad", "carrier attitude error estimate", tested=SATURATION_RANGE))
    beta2: float = field(metadata=_spec("rad/s", "carrier rate error estimate", tested=SATURATION_RANGE))
    varsigma_beta: float = field(metadata=_spec("rad/s^2", "carrier lumped disturbance estimate", tested=SATURATION_RANGE))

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

    eps: float = field(metadata=_spec("s", "high-gain parameter epsilon; physical poles are poles/eps", tested=EPS_RANGE))
    poles: tuple[float, ...] = field(metadata=_spec("1/s", "normalized observer poles (3, real, Re < 0)", tested=(1e-2, 1e2)))
    platform_force: str = field(
        metadata=_spec("-", "force fed to the platform observer: 'applied' tau(u1,u3,beta) or 'commanded' tau^c")
    )
    saturation: Saturation = field(metadata=_spec("", "saturation levels of the estimates"))

    def __post_init__(self):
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


@dataclass(frozen=True, kw_only=True)
class Segment:
    """One rest-to-rest polynomial segment of the reference."""

    target: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "pose (x_P, y_P, alpha) at the end of the segment", toolbox=False, tested=(0, POSE_LIMIT)))
    duration: float = field(metadata=_spec("s", "duration of the segment", toolbox=False, tested=(1e-3, 1e5)))

    def __post_init__(self):
        for v in self.target:
            _finite("target", v, "(m, m, rad)")
        _positive("duration", self.duration, "s")
        _check_tested(self)


@dataclass(frozen=True, kw_only=True)
class Reference:
    """Desired platform pose q^d(t): chained rest-to-rest polynomial segments (paper §V)."""

    start: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "pose at t = 0", toolbox=False, tested=(0, POSE_LIMIT)))
    zero_derivatives: int = field(
        metadata=_spec("-", "derivatives 1..r vanish at both ends of a segment; degree 2r+1 (r = 4: the paper's 9th order)", toolbox=False)
    )
    segments: tuple[Segment, ...] = field(metadata=_spec("", "segments in order", toolbox=False))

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

    amplitude: float = field(metadata=_spec("channel unit", "amplitude", toolbox=False, tested=(0, DISTURBANCE_LIMIT)))
    omega: float = field(metadata=_spec("rad/s", "angular frequency", toolbox=False, tested=(0, 1e3)))
    phase: float = field(metadata=_spec("rad", "phase", toolbox=False, tested=(0, 1e3)))
    offset: float = field(metadata=_spec("channel unit", "constant offset", toolbox=False, tested=(0, DISTURBANCE_LIMIT)))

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

    x: tuple[Sinusoid, ...] = field(metadata=_spec("m/s^2", "sigma_q, x channel", toolbox=False))
    y: tuple[Sinusoid, ...] = field(metadata=_spec("m/s^2", "sigma_q, y channel", toolbox=False))
    alpha: tuple[Sinusoid, ...] = field(metadata=_spec("rad/s^2", "sigma_q, alpha channel", toolbox=False))
    beta: tuple[Sinusoid, ...] = field(metadata=_spec("rad/s^2", "sigma_beta", toolbox=False))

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

    q1: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "platform pose (x_P, y_P, alpha)", toolbox=False, tested=(0, POSE_LIMIT)))
    q1_dot: tuple[float, float, float] = field(metadata=_spec("m/s, m/s, rad/s", "platform velocity", tested=(0, POSE_LIMIT)))
    beta: float = field(metadata=_spec("rad", "carrier attitude", tested=(0, POSE_LIMIT)))
    beta_dot: float = field(metadata=_spec("rad/s", "carrier rate", tested=(0, POSE_LIMIT)))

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

    e1: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "estimate of e1", tested=(0, POSE_LIMIT)))
    e2: tuple[float, float, float] = field(metadata=_spec("m/s, m/s, rad/s", "estimate of e2", tested=(0, POSE_LIMIT)))
    sigma_q: tuple[float, float, float] = field(metadata=_spec("m/s^2, m/s^2, rad/s^2", "estimate of sigma_q", tested=(0, POSE_LIMIT)))
    beta1: float = field(metadata=_spec("rad", "estimate of beta~1", tested=(0, POSE_LIMIT)))
    beta2: float = field(metadata=_spec("rad/s", "estimate of beta~2", tested=(0, POSE_LIMIT)))
    varsigma_beta: float = field(metadata=_spec("rad/s^2", "estimate of varsigma_beta", tested=(0, POSE_LIMIT)))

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

    mode: str = field(metadata=_spec("-", "'ehgo' (output feedback, Theorem 1), 'state' (Lemma 1) or 'nominal' (no disturbance estimate)"))
    t_final: float = field(metadata=_spec("s", "end time"))
    settle_time: float = field(metadata=_spec("s", "errors after this time are reported as 'after settle'"))
    output_dt: float = field(metadata=_spec("s", "spacing of the written time series"))
    rtol: float = field(metadata=_spec("-", "relative tolerance of the integrator"))
    atol: float = field(metadata=_spec("state unit", "absolute tolerance of the integrator"))
    position_tolerance: float = field(metadata=_spec("m", "largest |x - x^d|, |y - y^d| after settle_time of a run that tracks; above it the run is 'not tracking' (exit 1)"))
    angle_tolerance: float = field(metadata=_spec("rad", "largest |alpha - alpha^d| after settle_time of a run that tracks; above it the run is 'not tracking' (exit 1)"))
    max_wall_s: float = field(metadata=_spec("s", "wall-clock budget of one run; a run that needs longer stops with status 'budget' (exit 1, nothing written)"))
    initial_state: InitialState = field(metadata=_spec("", "initial plant state"))
    initial_estimate: InitialEstimate = field(metadata=_spec("", "initial observer state"))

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

    delta: float = field(metadata=_spec("rad", "bound on |beta~1| that Omega_beta guarantees (Assumption 2)"))
    samples: int = field(metadata=_spec("-", "random samples of the domain for sampled bounds"))
    seed: int = field(metadata=_spec("-", "seed of the sampler (results are reproducible)"))
    eps_grid: tuple[float, ...] = field(metadata=_spec("s", "log grid of eps for the empirical bracket and the report's sweep"))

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


# --------------------------------------------------------------------------- the loop as built (issue 13)
# Optional tables: absent from a file means "off" and the attribute is None; `dumps` omits
# them, so a scenario without them keeps its text, its digest and its numbers. A table that
# is present is loaded as strictly as any other (every key required).


@dataclass(frozen=True, kw_only=True)
class Measurement:
    """What the sensors deliver: measured = true + bias + noise, ``delay`` seconds late.

    Channels in the order x, y, alpha (q1) and beta. The noise is Gaussian, drawn once per
    sample period of ``[implementation]`` (and held over it) by numpy's
    ``Generator(PCG64(seed))`` before the run: the same seed gives the same run anywhere.
    """

    std: tuple[float, float, float, float] = field(metadata=_spec("m, m, rad, rad", "noise standard deviation per channel (x, y, alpha, beta)"))
    bias: tuple[float, float, float, float] = field(metadata=_spec("m, m, rad, rad", "constant bias per channel"))
    delay: float = field(metadata=_spec("s", "measurement delay, a whole number of sample periods"))
    seed: int = field(metadata=_spec("-", "seed of the noise (PCG64)"))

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

    rate_hz: float = field(metadata=_spec("Hz", "sample rate f_s of controller and observer"))

    def __post_init__(self):
        _positive("rate_hz", self.rate_hz, "Hz")


@dataclass(frozen=True, kw_only=True)
class Actuators:
    """Rotor thrust limits: two carrier rotors and two platform rotors.

    Allocation: the carrier rotors sit at ``-carrier_arm`` and ``+carrier_arm`` from its
    centre, so ``f1 + f2 = u1`` and ``carrier_arm (f2 - f1) = u2``; the platform rotors
    both push along its axis, ``f3 = f4 = u3 / 2``. Each force is clipped to its limits and
    the applied ``u1, u2, u3`` are recomputed from the clipped forces.
    """

    carrier_arm: float = field(metadata=_spec("m", "distance of each carrier rotor from the carrier's centre"))
    thrust_min: tuple[float, float, float, float] = field(metadata=_spec("N", "least force of rotors (carrier 1, carrier 2, platform 1, platform 2)"))
    thrust_max: tuple[float, float, float, float] = field(metadata=_spec("N", "largest force of the same rotors"))

    def __post_init__(self):
        _positive("carrier_arm", self.carrier_arm, "m")
        for name in ("thrust_min", "thrust_max"):
            for v in getattr(self, name):
                _finite(name, v, "N")
        if any(lo >= hi for lo, hi in zip(self.thrust_min, self.thrust_max)):
            raise ConfigError("thrust_max", f"{list(self.thrust_max)!r} is not allowed; allowed: thrust_max > thrust_min "
                                            f"= {list(self.thrust_min)!r} N for every rotor")

    def as_array(self) -> np.ndarray:
        """``[carrier_arm, thrust_min (4), thrust_max (4)]``, the layout the sampled loop reads."""
        return np.array([self.carrier_arm, *self.thrust_min, *self.thrust_max])


def loop_bandwidth_hz(gains: Gains) -> float:
    """The fastest closed-loop mode of the tracking loops A_e and A_beta [Hz] (|pole| / 2 pi).

    The observer's poles p_i/eps are not counted: the sampled observer is discretized
    exactly, so it is stable at any rate, and how eps and f_s interact is what a study asks.
    """
    poles = np.concatenate([_second_order_eigenvalues(gains.k1, gains.k2),
                            _second_order_eigenvalues(gains.k3, gains.k4)])
    return float(np.max(np.abs(poles))) / (2 * math.pi)


def _check_loop_as_built(sc: "Scenario") -> None:
    """Checks across the optional tables and the rest of the scenario."""
    if sc.measurement is not None and sc.implementation is None:
        raise ConfigError("measurement", "needs an [implementation] table: noise, bias and delay apply to the "
                                         "samples the controller reads at implementation.rate_hz")
    if sc.actuators is not None:
        if sc.implementation is None:
            raise ConfigError("actuators", "needs an [implementation] table: the limits apply to the rotor "
                                           "commands of the sampled controller")
        hover = sc.plant.m * sc.plant.g
        if sum(sc.actuators.thrust_max[:2]) <= hover:
            raise ConfigError("actuators.thrust_max", f"{list(sc.actuators.thrust_max[:2])!r} (carrier rotors) cannot "
                                                      f"hold the system up; allowed: their sum > (m_P + m_Q) g = {hover:.4g} N")
    if sc.implementation is None:
        return
    rate = sc.implementation.rate_hz
    if sc.simulation.mode != "ehgo":
        raise ConfigError("implementation", f"is only for simulation.mode = 'ehgo' (got {sc.simulation.mode!r}): "
                                            "the other modes read true states")
    nyquist = 2 * loop_bandwidth_hz(sc.gains)
    if rate < nyquist:
        raise ConfigError("implementation.rate_hz", f"{rate!r} is below twice the loop bandwidth "
                                                    f"({nyquist:.4g} Hz, from the poles of A_e and A_beta); allowed: rate_hz >= {nyquist:.4g} Hz")
    if sc.measurement is not None:
        samples = sc.measurement.delay * rate
        if abs(samples - round(samples)) > 1e-6:
            raise ConfigError("measurement.delay", f"{sc.measurement.delay!r} is not a whole number of sample periods "
                                                   f"1/rate_hz = {1 / rate:.6g} s")
        if sc.measurement.delay >= sc.simulation.t_final:
            raise ConfigError("measurement.delay", f"{sc.measurement.delay!r} is not allowed; allowed: delay < t_final = {sc.simulation.t_final!r} s")


def _optional(tp):
    """The table type of an optional field (``X | None``), or None for a required one."""
    args = typing.get_args(tp)
    if type(None) in args and len(args) == 2:
        return next(a for a in args if a is not type(None))
    return None


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A whole scenario: one section per concern.

    Frozen: change fields with :meth:`with_` or :meth:`replace`, which validate the copy as
    the loader does. Load one with :func:`load` (``lrctl.load_scenario``) or
    :func:`default_scenario`; write one with :func:`dumps`.

    Attributes
    ----------
    name, description : str
    plant : Plant
    gains : Gains
    observer : Observer
    reference : Reference
    disturbance : Disturbance
    simulation : Simulation
    certificate : Certificate

    Examples
    --------
    >>> import lrctl
    >>> sc = lrctl.default_scenario()
    >>> sc.name, sc.plant.m_Q, sc.gains.k1, sc.observer.poles
    ('paper', 1.5, 4.0, (-1.0, -1.0, -1.0))
    >>> len(sc.digest())  # SHA-256 of the canonical TOML text
    64
    """

    name: str = field(metadata=_spec("-", "scenario name (used for output file names)"))
    description: str = field(metadata=_spec("-", "one-paragraph description"))
    plant: Plant = field(metadata=_spec("", ""))
    gains: Gains = field(metadata=_spec("", ""))
    observer: Observer = field(metadata=_spec("", ""))
    reference: Reference = field(metadata=_spec("", ""))
    disturbance: Disturbance = field(metadata=_spec("", ""))
    simulation: Simulation = field(metadata=_spec("", ""))
    certificate: Certificate = field(metadata=_spec("", ""))
    # Optional tables (None: off; see "the loop as built" above).
    implementation: Implementation | None = field(default=None, metadata=_spec("", "sampled-data controller and observer"))
    measurement: Measurement | None = field(default=None, metadata=_spec("", "sensor noise, bias and delay"))
    actuators: Actuators | None = field(default=None, metadata=_spec("", "rotor thrust limits"))

    def __post_init__(self):
        if not self.name.strip():
            raise ConfigError("name", "is empty; allowed: a non-empty string")
        if len(self.name) > MAX_NAME_LENGTH:
            raise ConfigError("name", f"{show(self.name)} has {len(self.name)} characters; allowed: at most {MAX_NAME_LENGTH}")
        _no_control_characters("name", self.name)
        _check_loop_as_built(self)

    def with_(self, **changes) -> "Scenario":
        """A copy with some fields changed, validated exactly as a loaded file would be.

        Parameters
        ----------
        **changes
            Either a shortcut of :data:`SHORTCUTS` (``eps``, ``delta``, ``mode``,
            ``t_final``, ``settle_time``, ``rtol``, ``atol``, ``poles``, ``max_wall_s``), or a top-level
            field: ``name``, ``description``, or a section given as a ``dict`` of the fields
            to change (nested tables as nested dicts, lists as lists or tuples) or as a
            whole section object (e.g. a :class:`Plant`).

        Returns
        -------
        Scenario
            A new scenario; ``self`` is unchanged (scenarios are frozen).

        Raises
        ------
        ConfigError
            A change is not a field, has the wrong type, or breaks a field's rule. The
            error names the dotted field (``observer.eps``), the value and what is allowed,
            as the loader's errors do: the copy is built by the same code as a file.

        See Also
        --------
        replace : the same with dotted paths as keys.

        Examples
        --------
        >>> import lrctl
        >>> sc = lrctl.default_scenario()
        >>> sc.with_(eps=0.005).observer.eps
        0.005
        >>> sc.with_(plant={"m_Q": 2.0}).plant.m_Q
        2.0
        >>> sc.with_(observer={"saturation": {"e1": 1.0}}, t_final=3.0).simulation.t_final
        3.0
        >>> sc.with_(eps=-1.0)
        Traceback (most recent call last):
        ...
        lrctl.exceptions.ConfigError: observer.eps: -1.0 is not allowed; must be a finite number > 0 s
        """
        tree: dict = {}
        fields = {f.name for f in dataclasses.fields(self)}
        for key, value in changes.items():
            if key in SHORTCUTS:
                path = SHORTCUTS[key]
            elif key in fields:
                path = key
            else:
                allowed = sorted(SHORTCUTS) + [f.name for f in dataclasses.fields(self)]
                close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.5)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise ConfigError(key, f"is neither a shortcut nor a scenario field; {hint}allowed: {', '.join(allowed)}")
            _graft(tree, path, value)
        return self._changed(tree)

    def replace(self, **changes) -> "Scenario":
        """A copy with fields changed by dotted path, validated like :meth:`with_`.

        Parameters
        ----------
        **changes
            ``{"section.field": value}``, e.g. ``{"observer.eps": 0.005}``; any depth
            (``"simulation.initial_state.beta"``); a list field takes a list or a tuple.

        Returns
        -------
        Scenario

        Raises
        ------
        ConfigError
            As :meth:`with_`; an unknown path is named with the closest valid key.

        Examples
        --------
        >>> import lrctl
        >>> sc = lrctl.default_scenario().replace(**{"simulation.initial_state.beta": 0.05})
        >>> sc.simulation.initial_state.beta
        0.05
        >>> lrctl.default_scenario().replace(**{"observer.epsilon": 0.1})
        Traceback (most recent call last):
        ...
        lrctl.exceptions.ConfigError: observer.epsilon: unknown key; did you mean 'eps'?
        """
        tree: dict = {}
        for path, value in changes.items():
            _graft(tree, path, value)
        return self._changed(tree)

    def _changed(self, tree: dict) -> "Scenario":
        """Overlay ``tree`` (nested dicts of new values) on this scenario's data and build
        the result with the loader's :func:`_build`: one set of checks for files and code."""
        data = to_dict(self)
        _overlay(data, tree)
        return _build(Scenario, data, "")

    def digest(self) -> str:
        """SHA-256 of the canonical TOML text: the scenario's identity in reports."""
        return hashlib.sha256(dumps(self).encode()).hexdigest()


# --------------------------------------------------------------------------- loading


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} {_type_name(args[0])}s"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return {float: "number", int: "integer", str: "string"}.get(tp, str(tp))


def _wrong(path: str, value, expected: str, unit: str) -> ConfigError:
    unit = f" [{unit}]" if unit and unit != "-" else ""
    return ConfigError(path, f"{show(value)} has the wrong type; expected {expected}{unit}")


def _convert(tp, value, path: str, unit: str = ""):
    """Convert a TOML value to the annotated type, or raise a ConfigError naming ``path``
    and the field's ``unit``."""
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _wrong(path, value, "a table", "")
        return _build(tp, value, path)
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise _wrong(path, value, _type_name(tp), unit)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]", unit) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(path, f"{show(value)} has {len(value)} entries; expected {_type_name(tp)}"
                                    + (f" [{unit}]" if unit and unit != "-" else ""))
        return tuple(_convert(a, v, f"{path}[{i}]", unit) for i, (a, v) in enumerate(zip(args, value)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _wrong(path, value, "a number", unit)
        try:
            return float(value)
        except OverflowError:  # an integer beyond 1.8e308
            raise ConfigError(path, f"{show(value)} is too large for a floating-point number; "
                                    "allowed: |value| < 1.8e308" + (f" {unit}" if unit and unit != "-" else "")) from None
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _wrong(path, value, "an integer", unit)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise _wrong(path, value, "a string", unit)
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")  # a programming error


def _build(cls, table: dict, path: str):
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    names = list(fields)
    prefix = f"{path}." if path else ""
    for key in table:
        if key not in fields:
            close = difflib.get_close_matches(key, names, n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(names)}"
            raise ConfigError(f"{prefix}{truncate(escape(key), 40)}", f"unknown key{hint}")
    kwargs = {}
    for name, f in fields.items():
        unit = f.metadata.get("unit", "")
        optional = _optional(hints[name])
        if optional is not None and table.get(name) is None:
            kwargs[name] = None  # an absent optional table is off (None only comes from to_dict)
            continue
        if name not in table:
            what = _type_name(hints[name]) + (f" [{unit}]" if unit and unit not in ("-", "") else "")
            raise ConfigError(f"{prefix}{name}", f"missing key; expected {what} (no defaults are filled in)")
        kwargs[name] = _convert(optional or hints[name], table[name], f"{prefix}{name}", unit)
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise err.under(path) if path else err


def from_dict(data: dict) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document."""
    return _build(Scenario, data, "")


def _nesting_depth(text: str, limit: int) -> int:
    """Deepest nesting of ``[`` and ``{`` outside strings and comments, scanning no deeper
    than ``limit + 1``: checked before tomllib, which recurses once per level."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if c in "\"'":
            triple = text.startswith(c * 3, i)
            quote = c * 3 if triple else c
            i += len(quote)
            while i < n and not text.startswith(quote, i):
                if c == '"' and text[i] == "\\":
                    i += 1
                elif not triple and text[i] == "\n":
                    break  # an unterminated string: tomllib will say so
                i += 1
            i += len(quote)
            continue
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
            if deepest > limit:
                return deepest
        elif c in "]}":
            depth -= 1
        i += 1
    return deepest


def loads(text: str, *, source: str = "<string>") -> Scenario:
    """Parse scenario TOML text.

    A leading UTF-8 byte-order mark is accepted. Text longer than :data:`MAX_FILE_BYTES`
    or nested deeper than :data:`MAX_NESTING` is rejected before it is parsed.
    """
    where = escape(source)
    if len(text) > MAX_FILE_BYTES:
        raise ConfigError("", f"{where}: {len(text)} characters is too large for a scenario; allowed: at most {MAX_FILE_BYTES} bytes")
    text = text.removeprefix("\ufeff")
    if _nesting_depth(text, MAX_NESTING) > MAX_NESTING:
        raise ConfigError("", f"{where}: arrays or tables are nested more than {MAX_NESTING} deep; "
                              f"allowed: at most {MAX_NESTING} levels")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("", f"{where}: malformed TOML: {err}") from None
    except (ValueError, RecursionError) as err:  # an integer beyond Python's 4300 digits
        raise ConfigError("", f"{where}: malformed TOML: {truncate(str(err), 120)}") from None
    return from_dict(data)


def load(path) -> Scenario:
    """Load a scenario file (``lrctl.load_scenario``): at most :data:`MAX_FILE_BYTES` bytes,
    UTF-8, an optional BOM.

    Parameters
    ----------
    path : str or path-like
        A TOML file with every table and key of a scenario (``lrctl scenario show`` prints
        a complete one); nothing missing is filled in.

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        The file is unreadable, too large or malformed, or a field is invalid; the message
        names the dotted field, the value and what is allowed.

    Examples
    --------
    >>> import lrctl
    >>> lrctl.load_scenario("analysis/certifiable.toml").observer.eps
    0.002
    >>> lrctl.load_scenario("no-such-file.toml")
    Traceback (most recent call last):
    ...
    lrctl.exceptions.ConfigError: no-such-file.toml: cannot read scenario file: No such file or directory
    """
    path = Path(path)
    where = escape(str(path))
    try:
        with open(path, "rb") as fh:
            # Read no more than one byte past the cap: a 50 MB file is rejected at once.
            data = fh.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise ConfigError("", f"{where}: the file is larger than {MAX_FILE_BYTES} bytes; allowed: at most "
                                  f"{MAX_FILE_BYTES} bytes (the cap on scenario files)")
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or str(err)
        raise ConfigError("", f"{where}: cannot read scenario file: {escape(reason)}") from None
    return loads(text, source=str(path))


def default_text() -> str:
    """The TOML text of the embedded default scenario, with its comments."""
    return resources.files("lrctl").joinpath("data/paper.toml").read_text(encoding="utf-8")


def default_scenario() -> Scenario:
    """The embedded default scenario (``lrctl/data/paper.toml``, also ``analysis/paper.toml``).

    The paper gives no physical numbers; the plant, gains, observer and certificate
    settings are the toolbox's choice, the reference and disturbances the paper's (§V).
    docs/theory.md says where each number comes from.

    Returns
    -------
    Scenario

    Examples
    --------
    >>> import lrctl
    >>> sc = lrctl.default_scenario()
    >>> sc.observer.eps, sc.simulation.t_final, sc.certificate.delta
    (0.01, 10.0, 0.1)
    """
    return loads(default_text(), source="<embedded paper.toml>")


# --------------------------------------------------------------------------- changing

#: Keyword shortcuts of :meth:`Scenario.with_`: the fields studies and the CLI change most.
SHORTCUTS = {
    "eps": "observer.eps",
    "poles": "observer.poles",
    "mode": "simulation.mode",
    "t_final": "simulation.t_final",
    "settle_time": "simulation.settle_time",
    "rtol": "simulation.rtol",
    "atol": "simulation.atol",
    "delta": "certificate.delta",
    "max_wall_s": "simulation.max_wall_s",
}


def _graft(tree: dict, path: str, value) -> None:
    """Merge ``value`` (as plain TOML-like data) into ``tree`` at dotted ``path``."""
    *parents, leaf = path.split(".")
    node = tree
    for i, key in enumerate(parents):
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise ConfigError(".".join(parents[: i + 1]), "is given twice (as a whole and by one of its fields)")
    _merge(node, leaf, _plain(value), path)


def _merge(node: dict, key: str, value, path: str) -> None:
    """A field given twice (``eps=`` and ``observer={"eps": ...}``) is an error naming it,
    rather than a silent choice of one of the two values."""
    if key not in node:
        node[key] = value
    elif isinstance(value, dict) and isinstance(node[key], dict):
        for sub, v in value.items():
            _merge(node[key], sub, v, f"{path}.{sub}")
    else:
        raise ConfigError(path, "is given twice (directly and through its section, or by two shortcuts)")


def _overlay(data: dict, tree: dict) -> None:
    """Change ``data`` in place: dicts of ``tree`` update tables, anything else replaces.

    Keys that are not in ``data`` are added, so that :func:`_build` reports them as
    unknown keys with the closest valid one.
    """
    for key, value in tree.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            _overlay(data[key], value)
        else:
            data[key] = value


def _plain(value):
    """``value`` as the loader's input: dataclasses as dicts, tuples and arrays as lists,
    numpy scalars as Python numbers (types are still checked by :func:`_convert`)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_dict(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


# --------------------------------------------------------------------------- dumping


def to_dict(obj) -> dict:
    """The scenario as plain TOML-ready data (tuples become lists)."""
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v
    return plain(obj)


_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b", "\f": "\\f"}


def _toml_char(c: str) -> str:
    """One character of a TOML basic string: escaped if TOML requires it."""
    if c in _TOML_ESCAPES:
        return _TOML_ESCAPES[c]
    if c < " " or c == "\x7f":
        return f"\\u{ord(c):04x}"
    return c


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + "".join(_toml_char(c) for c in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")


def _dump_table(data: dict, name: str, lines: list[str]) -> None:
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict) and v is not None}  # None: an absent optional table
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    if name:
        lines.append(f"\n[{name}]")
    for k, v in scalars.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for k, v in tables.items():
        _dump_table(v, f"{name}.{k}" if name else k, lines)


def dumps(scenario: Scenario) -> str:
    """The scenario as TOML text that :func:`loads` reads back to an equal scenario."""
    lines: list[str] = []
    _dump_table(to_dict(scenario), "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def field_table(scenario: Scenario):
    """Yield ``(dotted path, value, unit, doc, toolbox_choice)`` for every leaf field."""
    def walk(obj, prefix):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            path = f"{prefix}{f.name}"
            if value is None:  # an absent optional table
                continue
            if dataclasses.is_dataclass(value):
                yield from walk(value, path + ".")
            elif isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
                for i, item in enumerate(value):
                    yield from walk(item, f"{path}[{i}].")
            else:
                yield path, value, f.metadata.get("unit", ""), f.metadata.get("doc", ""), f.metadata.get("toolbox_choice", True)
    yield from walk(scenario, "")
