"""Scenario files: TOML mapped onto frozen dataclasses.

A scenario has one table per concern, kept apart: ``[plant]``, ``[gains]``,
``[observer]``, ``[reference]``, ``[disturbance]``, ``[simulation]`` and ``[certificate]``.
Loading follows Drake's typed YAML: every key maps onto a dataclass field, unknown keys are
errors (with the closest valid key suggested), and no missing key is ever filled in. Units
are SI and documented per field in the ``metadata`` of each field (``unit`` and ``doc``),
which is also what the report prints.

The default scenario of analysis.md §6 ships inside the package (``lrctl/data/paper.toml``)
and as ``analysis/paper.toml``; :func:`default_scenario` loads it.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import math
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .exceptions import ConfigError

PLATFORM_FORCES = ("applied", "commanded")
MODES = ("state", "ehgo", "nominal")
CHANNELS = ("x", "y", "alpha", "beta")


def _spec(unit: str, doc: str, *, toolbox: bool = True) -> dict:
    """Field metadata: SI unit, one-line meaning, and whether the value is the toolbox's
    choice (the paper gives no physical numbers) rather than the paper's."""
    return {"unit": unit, "doc": doc, "toolbox_choice": toolbox}


def _positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(name, f"{value!r} is not allowed; must be a finite number > 0 {unit}".rstrip())


def _finite(name: str, value: float, unit: str = "") -> None:
    if not math.isfinite(value):
        raise ConfigError(name, f"{value!r} is not allowed; must be finite {unit}".rstrip())


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True, kw_only=True)
class Plant:
    """Physical parameters of carrier, rod and platform (paper §II-A)."""

    m_Q: float = field(metadata=_spec("kg", "carrier UAV mass"))
    m_P: float = field(metadata=_spec("kg", "platform mass"))
    L: float = field(metadata=_spec("m", "rod length (carrier centre to platform centre)"))
    I_Q: float = field(metadata=_spec("kg m^2", "carrier moment of inertia"))
    I_P: float = field(metadata=_spec("kg m^2", "platform moment of inertia"))
    g: float = field(metadata=_spec("m/s^2", "gravitational acceleration"))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _positive(f.name, getattr(self, f.name), f.metadata["unit"])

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

    k1: float = field(metadata=_spec("1/s^2", "platform position gain (A_e)"))
    k2: float = field(metadata=_spec("1/s", "platform velocity gain (A_e)"))
    k3: float = field(metadata=_spec("1/s^2", "carrier attitude gain (A_beta)"))
    k4: float = field(metadata=_spec("1/s", "carrier rate gain (A_beta)"))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _finite(f.name, getattr(self, f.name), f.metadata["unit"])
        for matrix, kp, kd in (("A_e", "k1", "k2"), ("A_beta", "k3", "k4")):
            eigs = _second_order_eigenvalues(getattr(self, kp), getattr(self, kd))
            if np.any(eigs.real >= 0):
                raise ConfigError(
                    f"{kp}/{kd}",
                    f"({getattr(self, kp)!r}, {getattr(self, kd)!r}) make {matrix} non-Hurwitz, "
                    f"eigenvalues {_fmt_eigs(eigs)}; allowed: {kp} > 0 and {kd} > 0",
                )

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

    e1: float = field(metadata=_spec("m, m, rad", "platform position error estimate"))
    e2: float = field(metadata=_spec("m/s, m/s, rad/s", "platform velocity error estimate"))
    sigma_q: float = field(metadata=_spec("m/s^2, m/s^2, rad/s^2", "platform disturbance estimate"))
    beta1: float = field(metadata=_spec("rad", "carrier attitude error estimate"))
    beta2: float = field(metadata=_spec("rad/s", "carrier rate error estimate"))
    varsigma_beta: float = field(metadata=_spec("rad/s^2", "carrier lumped disturbance estimate"))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _positive(f.name, getattr(self, f.name), f.metadata["unit"])

    def as_array(self) -> np.ndarray:
        """Per-state clip levels in the order of the observer state (12 entries)."""
        return np.array(
            [self.e1] * 3 + [self.e2] * 3 + [self.sigma_q] * 3
            + [self.beta1, self.beta2, self.varsigma_beta]
        )


@dataclass(frozen=True, kw_only=True)
class Observer:
    """EHGO settings (paper §III-B)."""

    eps: float = field(metadata=_spec("s", "high-gain parameter epsilon; physical poles are poles/eps"))
    poles: tuple[float, ...] = field(metadata=_spec("-", "normalized observer poles (3, real, Re < 0)"))
    platform_force: str = field(
        metadata=_spec("-", "force fed to the platform observer: 'applied' tau(u1,u3,beta) or 'commanded' tau^c")
    )
    saturation: Saturation = field(metadata=_spec("", "saturation levels of the estimates"))

    def __post_init__(self):
        _positive("eps", self.eps, "s")
        if len(self.poles) != 3:
            raise ConfigError("poles", f"{list(self.poles)!r} has {len(self.poles)} entries; the EHGO needs 3 normalized poles")
        for p in self.poles:
            _finite("poles", p)
        if any(p >= 0 for p in self.poles):
            raise ConfigError("poles", f"{list(self.poles)!r} has a pole with Re >= 0; allowed: every pole < 0 (normalized, 1/s)")
        if self.platform_force not in PLATFORM_FORCES:
            raise ConfigError("platform_force", f"{self.platform_force!r} is not allowed; allowed: {', '.join(PLATFORM_FORCES)}")


@dataclass(frozen=True, kw_only=True)
class Segment:
    """One rest-to-rest polynomial segment of the reference."""

    target: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "pose (x_P, y_P, alpha) at the end of the segment", toolbox=False))
    duration: float = field(metadata=_spec("s", "duration of the segment", toolbox=False))

    def __post_init__(self):
        for v in self.target:
            _finite("target", v, "(m, m, rad)")
        _positive("duration", self.duration, "s")


@dataclass(frozen=True, kw_only=True)
class Reference:
    """Desired platform pose q^d(t): chained rest-to-rest polynomial segments (paper §V)."""

    start: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "pose at t = 0", toolbox=False))
    zero_derivatives: int = field(
        metadata=_spec("-", "derivatives 1..r vanish at both ends of a segment; degree 2r+1 (r = 4: the paper's 9th order)", toolbox=False)
    )
    segments: tuple[Segment, ...] = field(metadata=_spec("", "segments in order", toolbox=False))

    def __post_init__(self):
        for v in self.start:
            _finite("start", v, "(m, m, rad)")
        if not (isinstance(self.zero_derivatives, int) and 1 <= self.zero_derivatives <= 8):
            raise ConfigError("zero_derivatives", f"{self.zero_derivatives!r} is not allowed; allowed: an integer 1..8 (the controller needs q^d to be C^4: use >= 4)")
        if not self.segments:
            raise ConfigError("segments", "is empty; allowed: at least one segment")

    @property
    def duration(self) -> float:
        return sum(s.duration for s in self.segments)


@dataclass(frozen=True, kw_only=True)
class Sinusoid:
    """One term ``amplitude * sin(omega t + phase) + offset`` of a disturbance channel."""

    amplitude: float = field(metadata=_spec("channel unit", "amplitude", toolbox=False))
    omega: float = field(metadata=_spec("rad/s", "angular frequency", toolbox=False))
    phase: float = field(metadata=_spec("rad", "phase", toolbox=False))
    offset: float = field(metadata=_spec("channel unit", "constant offset", toolbox=False))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _finite(f.name, getattr(self, f.name), f.metadata["unit"])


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

    q1: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "platform pose (x_P, y_P, alpha)", toolbox=False))
    q1_dot: tuple[float, float, float] = field(metadata=_spec("m/s, m/s, rad/s", "platform velocity"))
    beta: float = field(metadata=_spec("rad", "carrier attitude"))
    beta_dot: float = field(metadata=_spec("rad/s", "carrier rate"))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            for v in np.atleast_1d(getattr(self, f.name)):
                _finite(f.name, float(v), f.metadata["unit"])
        if abs(self.beta) >= math.pi / 2:
            raise ConfigError("beta", f"{self.beta!r} is not allowed; allowed: |beta| < pi/2 rad")


@dataclass(frozen=True, kw_only=True)
class InitialEstimate:
    """Initial observer state (estimates of e1, e2, sigma_q, beta~1, beta~2, varsigma_beta).

    Anything other than the true initial values is an initial estimation error: use it to
    show peaking and what saturation does about it.
    """

    e1: tuple[float, float, float] = field(metadata=_spec("m, m, rad", "estimate of e1"))
    e2: tuple[float, float, float] = field(metadata=_spec("m/s, m/s, rad/s", "estimate of e2"))
    sigma_q: tuple[float, float, float] = field(metadata=_spec("m/s^2, m/s^2, rad/s^2", "estimate of sigma_q"))
    beta1: float = field(metadata=_spec("rad", "estimate of beta~1"))
    beta2: float = field(metadata=_spec("rad/s", "estimate of beta~2"))
    varsigma_beta: float = field(metadata=_spec("rad/s^2", "estimate of varsigma_beta"))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            for v in np.atleast_1d(getattr(self, f.name)):
                _finite(f.name, float(v), f.metadata["unit"])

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
    initial_state: InitialState = field(metadata=_spec("", "initial plant state"))
    initial_estimate: InitialEstimate = field(metadata=_spec("", "initial observer state"))

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError("mode", f"{self.mode!r} is not allowed; allowed: {', '.join(MODES)}")
        _positive("t_final", self.t_final, "s")
        if not (math.isfinite(self.settle_time) and 0 <= self.settle_time < self.t_final):
            raise ConfigError("settle_time", f"{self.settle_time!r} is not allowed; allowed: 0 <= settle_time < t_final = {self.t_final!r} s")
        _positive("output_dt", self.output_dt, "s")
        if self.output_dt > self.t_final:
            raise ConfigError("output_dt", f"{self.output_dt!r} is not allowed; allowed: 0 < output_dt <= t_final = {self.t_final!r} s")
        if not (1e-13 <= self.rtol <= 1e-2):
            raise ConfigError("rtol", f"{self.rtol!r} is not allowed; allowed: 1e-13 <= rtol <= 1e-2")
        if not (0 < self.atol <= 1e-2):
            raise ConfigError("atol", f"{self.atol!r} is not allowed; allowed: 0 < atol <= 1e-2")


@dataclass(frozen=True, kw_only=True)
class Certificate:
    """Settings of the stability certificate (``lrctl verify``)."""

    delta: float = field(metadata=_spec("rad", "bound on |beta~1| that Omega_beta guarantees (Assumption 2)"))
    samples: int = field(metadata=_spec("-", "random samples of the domain for sampled bounds"))
    seed: int = field(metadata=_spec("-", "seed of the sampler (results are reproducible)"))
    eps_grid: tuple[float, ...] = field(metadata=_spec("s", "log grid of eps for the empirical bracket and the report's sweep"))

    def __post_init__(self):
        if not (math.isfinite(self.delta) and 0 < self.delta < math.pi / 2):
            raise ConfigError("delta", f"{self.delta!r} is not allowed; allowed: 0 < delta < pi/2 rad")
        if not (isinstance(self.samples, int) and self.samples >= 100):
            raise ConfigError("samples", f"{self.samples!r} is not allowed; allowed: an integer >= 100")
        if not self.eps_grid or any(not (math.isfinite(e) and e > 0) for e in self.eps_grid):
            raise ConfigError("eps_grid", f"{list(self.eps_grid)!r} is not allowed; allowed: a non-empty list of eps > 0 s")


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A whole scenario: one section per concern."""

    name: str = field(metadata=_spec("-", "scenario name (used for output file names)"))
    description: str = field(metadata=_spec("-", "one-paragraph description"))
    plant: Plant = field(metadata=_spec("", ""))
    gains: Gains = field(metadata=_spec("", ""))
    observer: Observer = field(metadata=_spec("", ""))
    reference: Reference = field(metadata=_spec("", ""))
    disturbance: Disturbance = field(metadata=_spec("", ""))
    simulation: Simulation = field(metadata=_spec("", ""))
    certificate: Certificate = field(metadata=_spec("", ""))

    def __post_init__(self):
        if not self.name.strip():
            raise ConfigError("name", "is empty; allowed: a non-empty string")

    def with_(self, **changes) -> "Scenario":
        """A copy with some fields changed, validated exactly as a loaded file would be.

        Parameters
        ----------
        **changes
            Either a shortcut of :data:`SHORTCUTS` (``eps``, ``delta``, ``mode``,
            ``t_final``, ``settle_time``, ``rtol``, ``atol``, ``poles``), or a top-level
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


def _convert(tp, value, path: str):
    """Convert a TOML value to the annotated type, or raise a ConfigError naming ``path``."""
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(path, f"{value!r} has the wrong type; expected a table")
        return _build(tp, value, path)
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(path, f"{value!r} has the wrong type; expected {_type_name(tp)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(path, f"{value!r} has {len(value)} entries; expected {_type_name(tp)}")
        return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, f"{value!r} has the wrong type; expected a number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, f"{value!r} has the wrong type; expected an integer")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"{value!r} has the wrong type; expected a string")
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")  # a programming error


def _build(cls, table: dict, path: str):
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    prefix = f"{path}." if path else ""
    for key in table:
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(names)}"
            raise ConfigError(f"{prefix}{key}", f"unknown key{hint}")
    kwargs = {}
    for name in names:
        if name not in table:
            unit = next(f.metadata.get("unit", "") for f in dataclasses.fields(cls) if f.name == name)
            what = _type_name(hints[name]) + (f" [{unit}]" if unit and unit not in ("-", "") else "")
            raise ConfigError(f"{prefix}{name}", f"missing key; expected {what} (no defaults are filled in)")
        kwargs[name] = _convert(hints[name], table[name], f"{prefix}{name}")
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise err.under(path) if path else err


def from_dict(data: dict) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document."""
    return _build(Scenario, data, "")


def loads(text: str, *, source: str = "<string>") -> Scenario:
    """Parse scenario TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("", f"{source}: malformed TOML: {err}") from None
    return from_dict(data)


def load(path) -> Scenario:
    """Load a scenario file.

    Raises
    ------
    ConfigError
        The file is unreadable or malformed, or a field is invalid.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or str(err)
        raise ConfigError("", f"{path}: cannot read scenario file: {reason}") from None
    return loads(text, source=str(path))


def default_text() -> str:
    """The TOML text of the embedded default scenario (analysis.md §6)."""
    return resources.files("lrctl").joinpath("data/paper.toml").read_text(encoding="utf-8")


def default_scenario() -> Scenario:
    """The embedded default scenario of analysis.md §6."""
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
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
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
            if dataclasses.is_dataclass(value):
                yield from walk(value, path + ".")
            elif isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
                for i, item in enumerate(value):
                    yield from walk(item, f"{path}[{i}].")
            else:
                yield path, value, f.metadata.get("unit", ""), f.metadata.get("doc", ""), f.metadata.get("toolbox_choice", True)
    yield from walk(scenario, "")
