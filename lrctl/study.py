"""Study files for ``lrctl sweep``: a base scenario, grid axes and Monte Carlo draws.

A study is TOML, loaded as strictly as a scenario: unknown keys are errors (with the
closest valid key suggested), every key of a table that is present is required, and
nothing is filled in. The optional tables ``[grid]``, ``[monte_carlo]`` and ``[dask]`` are
*absent* when a study does not use them (absent means: no grid axis, no draws, run on
local processes). Axes name scenario fields by their dotted path, as ``lrctl scenario
show`` prints them, with ``[i]`` for an element of a list (``"observer.eps"``,
``"disturbance.x[0].phase"``, ``"simulation.initial_state.q1[0]"``)::

    name = "eps-trade-off"
    base = "default"                 # the embedded default, or a scenario file (relative to this file)
    verify = false                   # also compute the certificate's verdict for every run

    [grid]                           # full factorial over these values
    "observer.eps" = [0.005, 0.01, 0.02]

    [monte_carlo]                    # `draws` draws, the same draws at every grid point
    draws = 20
    seed = 1
    [monte_carlo.relative]           # value * (1 + U(-x, x)), 0 <= x < 1
    "true_plant.m_Q" = 0.2           # the real plant (model mismatch); [plant] stays the model
    [monte_carlo.uniform]            # U(lo, hi), replacing the value
    "disturbance.x[0].phase" = [0.0, 6.283185307179586]
    [monte_carlo.normal]             # value + N(0, sigma^2), sigma >= 0 in the field's unit
    "simulation.initial_state.q1[0]" = 0.01

    [dask]                           # run on an existing Dask cluster
    scheduler = "tcp://127.0.0.1:8786"

``seeds = ["measurement.seed"]`` in ``[monte_carlo]`` gives every draw a fresh integer
seed (uniform in [0, 2^63 - 1)) for those integer fields.

Draw ``i`` uses ``numpy.random.Generator(PCG64(SeedSequence([seed, i])))`` and draws the
parameters in the order ``relative``, ``uniform``, ``normal``, ``seeds``, each in file order: the same
study gives the same scenarios on any machine. Every run is a complete scenario; its
identity is the SHA-256 of its canonical TOML (:meth:`lrctl.scenario.Scenario.digest`).
"""

from __future__ import annotations

import difflib
import itertools
import math
import tomllib
import typing
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path

import numpy as np

from .exceptions import ConfigError
from .scenario import Scenario, default_scenario, load, path_tokens, to_dict

#: How an MC parameter is drawn (see the module docstring); integer seeds come last.
DISTRIBUTIONS = ("relative", "uniform", "normal")
_TOP_KEYS = {"name": True, "base": True, "verify": True, "grid": False, "monte_carlo": False, "dask": False}
_MC_KEYS = {"draws": True, "seed": True, "relative": False, "uniform": False, "normal": False, "seeds": False}
_DASK_KEYS = {"scheduler": True}


@dataclass(frozen=True)
class Draw:
    """One Monte Carlo parameter: ``path`` drawn by ``kind`` (one of DISTRIBUTIONS, or "seed") with ``value``."""

    path: str
    kind: str
    value: float | tuple[float, float]


@dataclass(frozen=True)
class Run:
    """One run of a study: its position, the axis values it sets and its scenario."""

    index: int
    point: int
    draw: int
    values: dict
    scenario: Scenario


@dataclass(frozen=True)
class Study:
    """A loaded study (see the module docstring for the file format)."""

    name: str
    base: Scenario
    base_source: str
    verify: bool
    grid: dict
    draws: int
    seed: int | None
    parameters: tuple[Draw, ...]
    scheduler: str | None

    @property
    def axes(self) -> list[str]:
        """Column names of the values each run sets: grid axes, then MC parameters."""
        return [*self.grid, *(d.path for d in self.parameters if d.path not in self.grid)]

    @property
    def size(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) * self.draws

    def runs(self) -> list[Run]:
        """Every run, grid point by grid point, draws innermost. Each scenario is validated
        as a loaded file would be; an invalid one is a ConfigError naming the axis."""
        data = to_dict(self.base)
        draws = [self._draw(i, data) for i in range(self.draws)]
        runs = []
        names = list(self.grid)
        for point, combo in enumerate(itertools.product(*(enumerate(self.grid[n]) for n in names))):
            for d, drawn in enumerate(draws):
                changes = {name: value for name, (j, value) in zip(names, combo)} | drawn
                # A list value (e.g. measurement.std) is labelled by its text in the table.
                values = {k: repr(v) if isinstance(v, list) else v for k, v in changes.items()}
                try:
                    scenario = self.base.replace(**changes)
                except ConfigError as err:
                    raise ConfigError(_culprit(err, names, combo, drawn, d), err.detail) from None
                runs.append(Run(index=len(runs), point=point, draw=d, values=values, scenario=scenario))
        return runs

    def _draw(self, i: int, data: dict) -> dict:
        if not self.parameters:
            return {}
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([self.seed, i])))
        out = {}
        for p in self.parameters:
            nominal = _lookup(data, p.path)
            if p.kind == "relative":
                out[p.path] = nominal * (1.0 + rng.uniform(-p.value, p.value))
            elif p.kind == "uniform":
                out[p.path] = rng.uniform(*p.value)
            elif p.kind == "normal":
                out[p.path] = nominal + rng.normal(0.0, p.value)
            else:  # a fresh seed, e.g. of the measurement noise
                out[p.path] = int(rng.integers(0, 2**63 - 1))
        return out


def _culprit(err: ConfigError, names, combo, drawn, d) -> str:
    """The study field behind a scenario error: the grid value or the MC draw that set it."""
    for name, (j, _) in zip(names, combo):
        if err.field == name or err.field.startswith(name.split("[")[0]):
            return f"grid.{name}[{j}] ({err.field})"
    for path in drawn:
        if err.field == path or err.field.startswith(path.split("[")[0]):
            return f"monte_carlo draw {d}: {path} ({err.field})"
    return err.field


# --------------------------------------------------------------------------- paths


def leaf_paths(data: dict, prefix: str = "") -> list[str]:
    """Every field of a scenario document as a dotted path: scalars, lists of numbers, and
    their elements as ``[i]`` (an absent optional table has none)."""
    out = []
    for key, value in data.items():
        path = f"{prefix}{key}"
        if value is None:
            continue
        if isinstance(value, dict):
            out += leaf_paths(value, path + ".")
        elif isinstance(value, list):
            if not any(isinstance(item, dict) for item in value):
                out.append(path)
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    out += leaf_paths(item, f"{path}[{i}].")
                else:
                    out.append(f"{path}[{i}]")
        else:
            out.append(path)
    return out


def _lookup(data, path: str):
    node = data
    for tok in path_tokens(path):
        node = node[tok]
    return node


def _check_path(field: str, path: str, data: dict, *, numeric: bool, base: Scenario | None = None,
                probe=None) -> None:
    """``path`` must name a scalar field of the base scenario (numeric for MC draws).

    A field the base leaves out (an optional key, absent: ``observer.carrier_bandwidth_ratio``
    on the paper's design) is not an unknown axis: the error says so, and, when ``probe`` (a
    value of the axis) cannot be set on ``base``, what the base's own rules say it needs."""
    paths = leaf_paths(data)
    if path not in paths:
        if _absent(data, path):
            raise ConfigError(field, _absent_detail(path, base, probe))
        table = _absent_table(data, path)
        if table is not None:
            raise ConfigError(field, f"{path!r} is a field of the [{table}] table, which the base leaves out "
                                     f"(absent); a study varies only fields its base sets: add [{table}] to the "
                                     f"base scenario")
        hint = _suggest(path, paths)
        raise ConfigError(field, f"unknown axis {path!r}{hint}")
    value = _lookup(data, path)
    if numeric and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise ConfigError(field, f"{path!r} is {value!r}, not a number; only numeric fields can be drawn")


def _absent(data: dict, path: str) -> bool:
    """Whether ``path`` names a key of ``data`` whose value is None (left out of the base)."""
    try:
        return _lookup(data, path) is None
    except (KeyError, IndexError, TypeError):   # not a key of the scenario, or below an absent table
        return False


def _absent_table(data: dict, path: str) -> str | None:
    """The optional table (``implementation``) that the base leaves out and whose field
    ``path`` names (``implementation.rate_hz``), or None."""
    tokens = path_tokens(path)
    if not tokens or len(tokens) < 2 or data.get(tokens[0], 0) is not None:
        return None
    kind = typing.get_type_hints(Scenario).get(tokens[0])
    tables = [t for t in typing.get_args(kind) if is_dataclass(t)]
    if tables and tokens[1] in {f.name for f in fields(tables[0])}:
        return tokens[0]
    return None


def _absent_detail(path: str, base: Scenario | None, probe) -> str:
    """The error of an axis on a field the base leaves out (:func:`_check_path`)."""
    detail = (f"{path!r} is a scenario field that the base leaves out (absent); a study varies only "
              f"fields its base sets: set it in the base scenario")
    if base is not None and probe is not None:
        try:
            base.replace(**{path: probe})
        except ConfigError as err:
            detail += f" (on this base, {path} = {probe!r} gives: {err})"
    return detail


def _suggest(key: str, names) -> str:
    tails = [n for n in names if n.endswith("." + key) or n.split(".")[-1].split("[")[0] == key]
    close = tails[:3] or difflib.get_close_matches(key, names, n=3, cutoff=0.6)
    return f"; did you mean {', '.join(map(repr, close))}?" if close else "; see `lrctl scenario show` for the field paths"


# --------------------------------------------------------------------------- loading


def _keys(table: dict, allowed: dict, prefix: str) -> None:
    """Unknown keys are errors with a suggestion; required keys must be present."""
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(allowed)}"
            raise ConfigError(f"{prefix}{key}", f"unknown key{hint}")
    for key, required in allowed.items():
        if required and key not in table:
            raise ConfigError(f"{prefix}{key}", "missing key (no defaults are filled in)")


def _table(doc: dict, key: str, prefix: str = "") -> dict | None:
    value = doc.get(key)
    if value is not None and not isinstance(value, dict):
        raise ConfigError(f"{prefix}{key}", f"{value!r} has the wrong type; expected a table")
    return value


def _flatten(table: dict, prefix: str = "") -> dict:
    """``{"observer": {"eps": [...]}}`` and ``{"observer.eps": [...]}`` both give ``{"observer.eps": [...]}``."""
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _number(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(field, f"{value!r} is not allowed; expected a finite number")
    return float(value)


def _load_grid(table: dict, data: dict, base: Scenario) -> dict:
    grid = {}
    for path, values in _flatten(table).items():
        field = f"grid.{path}"
        if path_tokens(path) is None:
            raise ConfigError(field, f"{path!r} is not a field path like 'observer.eps' or 'disturbance.x[0].phase'")
        probe = values[0] if isinstance(values, list) and values else None
        _check_path(field, path, data, numeric=False, base=base, probe=probe)
        if not isinstance(values, list):
            raise ConfigError(field, f"{values!r} has the wrong type; expected a list of values")
        if not values:
            raise ConfigError(field, "is empty; allowed: a non-empty list of values")
        for j, v in enumerate(values):
            if isinstance(v, dict):
                raise ConfigError(f"{field}[{j}]", f"{v!r} is a table; allowed: values of the field")
        if len(set(map(repr, values))) != len(values):
            raise ConfigError(field, f"{values!r} repeats a value; allowed: distinct values")
        # Integers given for a float field become floats, so a column has one type.
        as_float = isinstance(_lookup(data, path), float)
        grid[path] = [float(v) if as_float and isinstance(v, int) and not isinstance(v, bool) else v for v in values]
    return grid


def _load_mc(table: dict, data: dict, base: Scenario) -> tuple[int, int, tuple[Draw, ...]]:
    _keys(table, _MC_KEYS, "monte_carlo.")
    draws, seed = table["draws"], table["seed"]
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ConfigError("monte_carlo.draws", f"{draws!r} is not allowed; allowed: an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("monte_carlo.seed", f"{seed!r} is not allowed; allowed: an integer >= 0")
    params = []
    for kind in DISTRIBUTIONS:
        sub = _table(table, kind, "monte_carlo.")
        for path, value in _flatten(sub or {}).items():
            field = f"monte_carlo.{kind}.{path}"
            if path_tokens(path) is None:
                raise ConfigError(field, f"{path!r} is not a field path like 'plant.m_Q'")
            probe = value[0] if kind == "uniform" and isinstance(value, list) and value else None
            _check_path(field, path, data, numeric=True, base=base, probe=probe)
            if any(p.path == path for p in params):
                raise ConfigError(field, "is drawn twice; draw each field by one distribution")
            if kind == "uniform":
                if not (isinstance(value, list) and len(value) == 2):
                    raise ConfigError(field, f"{value!r} is not allowed; expected [lo, hi]")
                lo, hi = _number(field, value[0]), _number(field, value[1])
                if lo > hi:
                    raise ConfigError(field, f"{value!r} is not allowed; allowed: lo <= hi")
                params.append(Draw(path, kind, (lo, hi)))
            else:
                x = _number(field, value)
                if kind == "relative" and not 0 <= x < 1:
                    raise ConfigError(field, f"{x!r} is not allowed; allowed: 0 <= x < 1 (a fraction: 0.2 is +-20 %)")
                if kind == "normal" and x < 0:
                    raise ConfigError(field, f"{x!r} is not allowed; allowed: a standard deviation >= 0 in the field's unit")
                params.append(Draw(path, kind, x))
    seeds = table.get("seeds", [])
    if not isinstance(seeds, list) or not all(isinstance(x, str) for x in seeds):
        raise ConfigError("monte_carlo.seeds", f"{seeds!r} is not allowed; expected a list of field paths, e.g. [\"measurement.seed\"]")
    for j, path in enumerate(seeds):
        field = f"monte_carlo.seeds[{j}]"
        _check_path(field, path, data, numeric=True)
        value = _lookup(data, path)
        if isinstance(value, float):
            raise ConfigError(field, f"{path!r} is a number, not an integer seed; draw it in .uniform or .normal")
        if any(p.path == path for p in params):
            raise ConfigError(field, "is drawn twice; draw each field by one distribution")
        params.append(Draw(path, "seed", 0.0))
    if not params:
        raise ConfigError("monte_carlo", "draws no parameter; add a [monte_carlo.relative], .uniform or .normal "
                                         "table, or seeds = [...]")
    return draws, seed, tuple(params)


def loads(text: str, *, source: str = "<string>", root: Path | None = None) -> Study:
    """Parse study TOML; ``root`` is the folder a relative ``base`` path is taken from."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("", f"{source}: malformed TOML: {err}") from None
    _keys(doc, _TOP_KEYS, "")
    name, base, verify = doc["name"], doc["base"], doc["verify"]
    if not isinstance(name, str) or not name.strip():
        raise ConfigError("name", f"{name!r} is not allowed; allowed: a non-empty string")
    if not isinstance(base, str) or not base:
        raise ConfigError("base", f"{base!r} is not allowed; allowed: \"default\" or a scenario file path")
    if not isinstance(verify, bool):
        raise ConfigError("verify", f"{verify!r} has the wrong type; expected true or false")
    if base == "default":
        scenario, base_source = default_scenario(), "default"
    else:
        path = Path(base) if root is None or Path(base).is_absolute() else root / base
        try:
            scenario = load(path)
        except ConfigError as err:
            raise err.under(f"base ({path})") from None
        base_source = str(path)
    grid_table = _table(doc, "grid")
    mc_table = _table(doc, "monte_carlo")
    dask_table = _table(doc, "dask")
    scenario = _declare_true_plant(scenario, grid_table, mc_table)
    data = to_dict(scenario)
    if grid_table is None and mc_table is None:
        raise ConfigError("grid", "missing; a study needs a [grid] or a [monte_carlo] table (or both)")
    grid = _load_grid(grid_table, data, scenario) if grid_table is not None else {}
    if grid_table is not None and not grid:
        raise ConfigError("grid", "is empty; allowed: at least one axis, e.g. \"observer.eps\" = [0.005, 0.01]")
    draws, seed, params = _load_mc(mc_table, data, scenario) if mc_table is not None else (1, None, ())
    scheduler = None
    if dask_table is not None:
        _keys(dask_table, _DASK_KEYS, "dask.")
        scheduler = dask_table["scheduler"]
        if not isinstance(scheduler, str) or not scheduler:
            raise ConfigError("dask.scheduler", f"{scheduler!r} is not allowed; expected an address like 'tcp://HOST:PORT'")
    return Study(name=name, base=scenario, base_source=base_source, verify=verify, grid=grid,
                 draws=draws, seed=seed, parameters=params, scheduler=scheduler)


def _declare_true_plant(scenario: Scenario, grid_table: dict | None, mc_table: dict | None) -> Scenario:
    """The base with every ``true_plant.<field>`` an axis names set to the model's value.

    A study varies the real plant (model mismatch) without a ``[true_plant]`` table in its
    base: an axis ``true_plant.m_P`` starts from ``plant.m_P`` (a relative draw is then
    relative to the model's value), and the base run itself stays bit-identical to the
    base scenario (a true plant equal to the model).
    """
    paths = list(_flatten(grid_table or {}))
    for kind in DISTRIBUTIONS:
        paths += list(_flatten(_table(mc_table or {}, kind, "monte_carlo.") or {}))
    plant = to_dict(scenario.plant)
    declared = {} if scenario.true_plant is None else scenario.true_plant.given()
    missing = {p: plant[p.split(".")[1]] for p in paths
               if p.startswith("true_plant.") and p.count(".") == 1 and p.split(".")[1] in plant
               and p.split(".")[1] not in declared}
    return scenario.replace(**missing) if missing else scenario


def load_study(path) -> Study:
    """Load a study file (``base`` paths are relative to its folder)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or str(err)
        raise ConfigError("", f"{path}: cannot read study file: {reason}") from None
    return loads(text, source=str(path), root=path.parent)
