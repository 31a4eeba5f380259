"""The cache of proven results (part of :mod:`lrctl.intervals`): where it lives
(:func:`cache_dir`), what a key hashes (:func:`proof_inputs`, :func:`inputs_key`) and
:func:`cached`, which reads an entry or computes it and writes it atomically.

A key hashes exactly the arguments the computation is called with: :func:`cached` takes
them as one mapping, hashes every value in it (:func:`inputs_key`: scenarios and other
dataclasses field by field, arrays by their bytes, floats exactly) together with the source
of the code that computes it, and calls the computation with that mapping and nothing else.
The scenario in it is :func:`proof_inputs` of the user's: the same ``[plant]``, ``[gains]``,
``[reference]``, ``[disturbance]`` and ``simulation.t_final`` (the bounds cover every time in
``[0, t_final]``), and the fixed values of :data:`FILLER` in the tables no interval bound
reads (the observer and its eps, the eps grid, the integrator's and the sampler's settings,
the initial state, the loop as built). So ``lrctl verify --eps X`` or a new ``eps_grid`` finds
the entry a first verify wrote, and any change of what the bounds read is a new key: the
computation cannot read what its key does not hold. A table added to the scenario later is
kept (hashed) unless it is named here, and a field added to a table of :data:`FILLER` is a
missing key, which the loader rejects: neither can slip out of the key unnoticed.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from ..aot import user_cache_dir
from ..scenario import Scenario, from_dict, to_dict

__all__ = ["FILLER", "cache_dir", "proof_inputs", "inputs_key", "cached"]

#: The tables (and ``name``, ``description``) that no interval bound reads, with the fixed
#: values :func:`proof_inputs` puts there. ``simulation.t_final`` is an input (the time
#: domain): it is kept, and ``settle_time`` and ``output_dt`` are chosen valid for it.
#: The optional tables of the loop as built are absent (the bounds are the model's, on the
#: continuous state-feedback loop).
FILLER = {
    "name": "proof-inputs",
    "description": "the inputs of the interval bounds (lrctl.intervals.cache)",
    "observer": {"eps": 0.01, "poles": [-1.0, -1.0, -1.0], "platform_force": "applied",
                 "saturation": {"e1": 1.0, "e2": 1.0, "sigma_q": 1.0, "beta1": 1.0,
                                "beta2": 1.0, "varsigma_beta": 1.0},
                 "carrier": None, "carrier_bandwidth": None, "carrier_bandwidth_ratio": None},
    "simulation": {"mode": "state", "settle_time": 0.0, "rtol": 1e-6, "atol": 1e-8,
                   "position_tolerance": 1.0, "angle_tolerance": 1.0, "max_wall_s": 60.0,
                   "initial_state": {"q1": [0.0, 0.0, 0.0], "q1_dot": [0.0, 0.0, 0.0],
                                     "beta": 0.0, "beta_dot": 0.0},
                   "initial_estimate": {"e1": [0.0, 0.0, 0.0], "e2": [0.0, 0.0, 0.0],
                                        "sigma_q": [0.0, 0.0, 0.0], "beta1": 0.0,
                                        "beta2": 0.0, "varsigma_beta": 0.0}},
    "certificate": {"delta": 0.1, "samples": 100, "seed": 0, "eps_grid": [0.01],
                    "cross_term_solves": None},
    "implementation": None, "measurement": None, "actuators": None, "true_plant": None,
}
#: Where the code of a cached computation stops being followed: the layer above the
#: intervals, whose only use in this package is the sampled values beside the proven ones,
#: which are never cached (:func:`lrctl.intervals.bounds.proven_bounds`).
_NOT_FOLLOWED = "lrctl.stability"


def cache_dir() -> Path:
    """Where proven results are cached: lrctl's cache (:func:`lrctl.aot.user_cache_dir`:
    ``$LRCTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/lrctl``, else ``~/.cache/lrctl``), in its
    ``proven-bounds`` folder."""
    return user_cache_dir()


def proof_inputs(scenario: Scenario) -> Scenario:
    """``scenario`` with :data:`FILLER` in the tables no interval bound reads (module
    docstring): what the cached computations run on, and hash.

    Examples
    --------
    >>> from lrctl.scenario import default_scenario
    >>> sc = default_scenario()
    >>> proof_inputs(sc.with_(eps=0.002)) == proof_inputs(sc)
    True
    >>> proof_inputs(sc.with_(plant={"m_Q": 2.0})) == proof_inputs(sc)
    False
    """
    data = to_dict(scenario)
    t_final = data["simulation"]["t_final"]
    data.update(FILLER)
    data["simulation"] = {**FILLER["simulation"], "t_final": t_final, "output_dt": t_final}
    return from_dict(data)


def _plain(value):
    """``value`` as JSON-ready data that determines it: dataclasses field by field (with
    their type's name), arrays by dtype, shape and bytes, floats exactly (``float.hex``).
    Any other type is a TypeError: nothing passed to a cached computation goes unhashed."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"type": type(value).__qualname__,
                **{f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        return {"dtype": a.dtype.str, "shape": list(a.shape), "bytes": a.tobytes().hex()}
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return {"float": value.hex()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    raise TypeError(f"cannot hash {type(value).__name__} for the proven-results cache")


def _module_file(name: tuple, package: Path) -> Path | None:
    """The file of module ``name`` (a tuple of its dotted parts) inside ``package``, or None
    (not an lrctl module, a name that is not a module, or a module not followed)."""
    if not name or name[0] != package.name or ".".join(name).startswith(_NOT_FOLLOWED):
        return None
    target = package.parent.joinpath(*name)
    for file in (target.with_suffix(".py"), target / "__init__.py"):
        if file.is_file():
            return file
    return None


#: A line that starts an import statement, at any indentation (a function's too), with a
#: parenthesized list of names to its closing parenthesis, or its backslash continuations.
_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+\S+[ \t]+import[ \t]*\([^)]*\)"
                     r"|(?:from|import)[ \t](?:\\\n|[^\n])*)", re.MULTILINE)


def _import_statements(text: str) -> list:
    """The ``ast`` nodes of every import statement of a module's source: its lines that
    start an import, each parsed alone (ten times faster than parsing the whole module).
    A line of prose that only looks like one (in a docstring) does not parse and is
    skipped."""
    nodes = []
    for match in _IMPORT.finditer(text):
        try:
            nodes.extend(ast.parse(match.group(0).strip()).body)
        except SyntaxError:
            continue
    return [n for n in nodes if isinstance(n, (ast.Import, ast.ImportFrom))]


def _imported_files(path: Path, package: Path) -> list[Path]:
    """The lrctl modules ``path`` imports (at module level or inside functions), as files:
    ``from m import f`` is ``m``, or ``m.f`` when that is a module."""
    here = path.relative_to(package.parent).with_suffix("").parts[:-1]  # its package
    found = []
    for node in _import_statements(path.read_text()):
        if isinstance(node, ast.ImportFrom):
            base = here[:len(here) - node.level + 1] if node.level else ()
            module = tuple(base) + (tuple(node.module.split(".")) if node.module else ())
            for alias in node.names:
                found.append(_module_file(module + (alias.name,), package)
                             or _module_file(module, package))
        elif isinstance(node, ast.Import):
            found.extend(_module_file(tuple(a.name.split(".")), package) for a in node.names)
    return [f for f in found if f is not None]


@functools.cache
def code_digest() -> str:
    """SHA-256 of the source of every module of :mod:`lrctl.intervals` and of every lrctl
    module they import, transitively (found with ``ast``; not followed into
    ``lrctl.stability``, see :data:`_NOT_FOLLOWED`), and of numpy's version."""
    package = Path(__file__).resolve().parent.parent
    todo = sorted(Path(__file__).resolve().parent.glob("*.py"))
    seen: set[Path] = set()
    while todo:
        file = todo.pop()
        if file not in seen:
            seen.add(file)
            todo.extend(_imported_files(file, package))
    h = hashlib.sha256(np.__version__.encode())
    for file in sorted(seen):
        h.update(str(file.relative_to(package)).encode() + b"\0" + file.read_bytes() + b"\0")
    return h.hexdigest()


def inputs_key(kind: str, inputs: Mapping) -> str:
    """SHA-256 of ``kind``, every value of ``inputs`` (:func:`_plain`) and :func:`code_digest`."""
    doc = {"kind": kind, "inputs": _plain(dict(inputs)), "code": code_digest()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def cached(kind: str, compute: Callable, inputs: Mapping, *, encode: Callable,
           decode: Callable, keep: Callable = lambda result: True, cache: bool = True):
    """``(compute(**inputs), hit)``, read from ``proven-bounds/<key>.json`` under
    :func:`cache_dir` when an entry of :func:`inputs_key` is there.

    Parameters
    ----------
    kind : str
        What is computed (part of the key).
    compute : callable
        Called with ``inputs`` as keyword arguments, and nothing else.
    inputs : mapping
    encode, decode : callable
        The result to JSON-ready data and back (``decode(encode(r))`` equal to ``r``).
    keep : callable, optional
        False for a result that must not be written (one that depends on the machine).
    cache : bool, optional
        False: compute, read and write nothing.

    Returns
    -------
    tuple
        The result and whether it was read from the cache. A missing or unreadable entry is
        recomputed; an entry is written atomically (a temporary file, then rename), and a
        cache that cannot be written only costs time.
    """
    if not cache:
        return compute(**inputs), False
    key = inputs_key(kind, inputs)
    path = cache_dir() / "proven-bounds" / f"{key}.json"
    try:
        doc = json.loads(path.read_text())
        if doc["key"] == key:
            return decode(doc["result"]), True
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass  # no entry, or an unreadable one: compute afresh
    result = compute(**inputs)
    if not keep(result):
        return result, False
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, suffix=".tmp", delete=False) as fh:
            tmp = fh.name
            json.dump({"key": key, "kind": kind, "result": encode(result)}, fh)
        os.replace(tmp, path)
    except OSError:  # a cache that cannot be written only costs time; leave no partial file
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return result, False
