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
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path


from .errors import escape, show, truncate
from .exceptions import ConfigError
from . import sections
from .sections import (  # the tables, re-exported: lrctl.scenario is the public module
    PLATFORM_FORCES, CARRIERS, CARRIER_BANDWIDTH_RANGE, CARRIER_RATIO_RANGE, MASS_RANGE, INERTIA_RANGE, GAIN_RANGE, EPS_RANGE, DISTURBANCE_LIMIT,
    SATURATION_RANGE, POSE_LIMIT, MAX_OUTPUT_SAMPLES, MAX_CONTROL_SAMPLES, BYTES_PER_SAMPLE,
    MAX_SAMPLES_CERTIFICATE, MAX_SEED, MODES, CHANNELS, field_spec, no_control_characters,
    Plant, Gains, Saturation, Observer, Segment, Reference, Sinusoid, Disturbance,
    InitialState, InitialEstimate, Simulation, Certificate, Measurement, Implementation,
    Actuators,
)
from . import as_built
from .as_built import TruePlant, loop_bandwidth_hz, check_loop_as_built
from .scenario_data import graft, overlay, path_tokens, to_dict  # to_dict, path_tokens: re-exported

__all__ = [
    "Scenario", "SHORTCUTS", "MAX_NAME_LENGTH", "MAX_FILE_BYTES", "MAX_NESTING", "from_dict",
    "loads", "load", "example_path", "path_tokens", "EXAMPLES", "default_text", "default_scenario", "to_dict", "dumps", "field_table",
    *sections.__all__, *as_built.__all__,  # the tables, re-exported
]

MAX_NAME_LENGTH = 120
#: Text limits, checked before the TOML parser sees the text.
MAX_FILE_BYTES = 1_000_000
MAX_NESTING = 32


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
    implementation, measurement, actuators, true_plant : optional tables, None when absent

    Examples
    --------
    >>> import lrctl
    >>> sc = lrctl.default_scenario()
    >>> sc.name, sc.plant.m_Q, sc.gains.k1, sc.observer.poles
    ('paper', 1.5, 4.0, (-1.0, -1.0, -1.0))
    >>> len(sc.digest())  # SHA-256 of the canonical TOML text
    64
    """

    name: str = field(metadata=field_spec("-", "scenario name (used for output file names)"))
    description: str = field(metadata=field_spec("-", "one-paragraph description"))
    plant: Plant = field(metadata=field_spec("", ""))
    gains: Gains = field(metadata=field_spec("", ""))
    observer: Observer = field(metadata=field_spec("", ""))
    reference: Reference = field(metadata=field_spec("", ""))
    disturbance: Disturbance = field(metadata=field_spec("", ""))
    simulation: Simulation = field(metadata=field_spec("", ""))
    certificate: Certificate = field(metadata=field_spec("", ""))
    # Optional tables (None: off; see "the loop as built" above).
    implementation: Implementation | None = field(default=None, metadata=field_spec("", "sampled-data controller and observer"))
    measurement: Measurement | None = field(default=None, metadata=field_spec("", "sensor noise, bias and delay"))
    actuators: Actuators | None = field(default=None, metadata=field_spec("", "rotor thrust limits"))
    true_plant: TruePlant | None = field(default=None, metadata=field_spec("", "the real plant where it differs from [plant]"))

    def __post_init__(self):
        if not self.name.strip():
            raise ConfigError("name", "is empty; allowed: a non-empty string")
        if len(self.name) > MAX_NAME_LENGTH:
            raise ConfigError("name", f"{show(self.name)} has {len(self.name)} characters; allowed: at most {MAX_NAME_LENGTH}")
        no_control_characters("name", self.name)
        check_loop_as_built(self)

    @property
    def actual_plant(self) -> Plant:
        """The plant the simulation integrates: ``plant`` with the fields of ``true_plant``
        replaced; ``plant`` itself without a ``[true_plant]`` table. The controller, the
        observer and the certificate always use ``plant`` (the model)."""
        return self.plant if self.true_plant is None else self.true_plant.applied_to(self.plant)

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
            graft(tree, path, value)
        return self._changed(tree)

    def replace(self, **changes) -> "Scenario":
        """A copy with fields changed by dotted path, validated like :meth:`with_`.

        Parameters
        ----------
        **changes
            ``{"section.field": value}``, e.g. ``{"observer.eps": 0.005}``; any depth
            (``"simulation.initial_state.beta"``); a list field takes a list or a tuple, and
            ``[i]`` names one element of a list (``"observer.poles[0]"``,
            ``"disturbance.x[0].phase"``), as ``lrctl scenario show`` and study axes write
            them.

        Returns
        -------
        Scenario

        Raises
        ------
        ConfigError
            As :meth:`with_`; an unknown path is named with the closest valid key, an index
            past the end of its list with the list's length.

        Examples
        --------
        >>> import lrctl
        >>> sc = lrctl.default_scenario().replace(**{"simulation.initial_state.beta": 0.05})
        >>> sc.simulation.initial_state.beta
        0.05
        >>> sc = lrctl.default_scenario().replace(**{"observer.poles[0]": -2.0,
        ...                                          "disturbance.x[0].phase": 0.5})
        >>> sc.observer.poles, sc.disturbance.x[0].phase
        ((-2.0, -1.0, -1.0), 0.5)
        >>> lrctl.default_scenario().replace(**{"observer.poles[3]": -2.0})
        Traceback (most recent call last):
        ...
        lrctl.exceptions.ConfigError: observer.poles[3]: index 3 is out of range; allowed: 0 to 2 (observer.poles has 3 entries)
        >>> lrctl.default_scenario().replace(**{"observer.epsilon": 0.1})
        Traceback (most recent call last):
        ...
        lrctl.exceptions.ConfigError: observer.epsilon: unknown key; did you mean 'eps'?
        """
        tree: dict = {}
        for path, value in changes.items():
            graft(tree, path, value)
        return self._changed(tree)

    def _changed(self, tree: dict) -> "Scenario":
        """Overlay ``tree`` (nested dicts of new values) on this scenario's data and build
        the result with the loader's :func:`_build`: one set of checks for files and code."""
        data = to_dict(self)
        overlay(data, tree)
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
    >>> lrctl.load_scenario(lrctl.example_path("certifiable")).observer.eps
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


#: The scenario files that ship inside the package (``lrctl/data/<name>.toml``); the
#: repository's ``analysis/`` folder holds the same files (a test keeps them equal).
EXAMPLES = ("paper", "certifiable")


def example_path(name: str) -> Path:
    """The path of a scenario file that ships with lrctl, whatever the working directory.

    Parameters
    ----------
    name : {"paper", "certifiable"}
        ``"paper"`` is the default scenario (:func:`default_scenario`); ``"certifiable"`` is
        a gentle manoeuvre without disturbance that ``verify`` certifies. They are the
        package's copies of ``analysis/paper.toml`` and ``analysis/certifiable.toml``.

    Returns
    -------
    Path

    Raises
    ------
    ConfigError
        ``name`` is not one of :data:`EXAMPLES`.

    Examples
    --------
    >>> import lrctl
    >>> lrctl.load_scenario(lrctl.example_path("certifiable")).name
    'certifiable'
    >>> lrctl.example_path("nope")
    Traceback (most recent call last):
    ...
    lrctl.exceptions.ConfigError: name: 'nope' is not allowed; allowed: paper, certifiable
    """
    if name not in EXAMPLES:
        raise ConfigError("name", f"{show(name)} is not allowed; allowed: {', '.join(EXAMPLES)}")
    return Path(str(resources.files("lrctl").joinpath(f"data/{name}.toml")))


def default_text() -> str:
    """The TOML text of the embedded default scenario, with its comments."""
    return example_path("paper").read_text(encoding="utf-8")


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


# --------------------------------------------------------------------------- dumping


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
