"""A scenario as plain data, and changes grafted onto it by dotted path.

:meth:`lrctl.scenario.Scenario.with_` and :meth:`~lrctl.scenario.Scenario.replace` change a
scenario in three steps: the changes become a tree of plain values (:func:`graft`, one per
dotted path, ``[i]`` naming a list element), the tree is laid over the scenario's own data
(:func:`overlay` on :func:`to_dict`), and the loader builds the result, so that code and files
go through the same checks. Study axes (:mod:`lrctl.study`) name fields by the same paths
(:func:`path_tokens`).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from .exceptions import ConfigError

__all__ = ["graft", "overlay", "path_tokens", "plain", "to_dict"]

#: One part of a dotted path: a key, then any number of ``[i]`` indices.
_PATH_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


def path_tokens(path: str) -> list | None:
    """``"disturbance.x[0].phase"`` -> ``["disturbance", "x", 0, "phase"]``: keys and list
    indices; None when a part is not a key followed by ``[i]`` indices."""
    out = []
    for part in path.split("."):
        m = _PATH_PART.fullmatch(part)
        if m is None:
            return None
        out.append(m[1])
        out.extend(int(i) for i in re.findall(r"\d+", m[2]))
    return out


def _join(path: str, key) -> str:
    return f"{path}[{key}]" if isinstance(key, int) else f"{path}.{key}" if path else key


def graft(tree: dict, path: str, value) -> None:
    """Merge ``value`` (as :func:`plain` data) into ``tree`` at dotted ``path`` (an index
    ``[i]`` becomes an ``int`` key). A malformed path is kept as its dotted parts, which the
    loader then names as unknown keys."""
    *parents, leaf = path_tokens(path) or path.split(".")
    node, where = tree, ""
    for key in parents:
        where = _join(where, key)
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise ConfigError(where, "is given twice (as a whole and by one of its fields)")
    _merge(node, leaf, plain(value), path)


def _merge(node: dict, key, value, path: str) -> None:
    """A field given twice (``eps=`` and ``observer={"eps": ...}``) is an error naming it,
    rather than a silent choice of one of the two values."""
    if key not in node:
        node[key] = value
    elif isinstance(value, dict) and isinstance(node[key], dict):
        for sub, v in value.items():
            _merge(node[key], sub, v, _join(path, sub))
    else:
        raise ConfigError(path, "is given twice (directly and through its section, or by two shortcuts)")


def overlay(data, tree: dict, path: str = "") -> None:
    """Change ``data`` in place: dicts of ``tree`` update tables (``int`` keys: elements of
    a list), anything else replaces.

    Keys that are not in ``data`` are added, so that the loader reports them as unknown keys
    with the closest valid one; an index must name an existing element.
    """
    for key, value in tree.items():
        where = _join(path, key)
        if isinstance(key, int):  # data is a list: the caller checked
            if not 0 <= key < len(data):
                raise ConfigError(where, f"index {key} is out of range; allowed: 0 to {len(data) - 1} "
                                         f"({path} has {len(data)} entries)")
            current = data[key]
        else:
            current = data.get(key) if isinstance(data, dict) else None
        indexed = isinstance(value, dict) and value and all(isinstance(k, int) for k in value)
        if indexed and not isinstance(current, list):
            raise ConfigError(_join(where, next(iter(value))), f"is indexed, but {where} is not a list")
        if isinstance(value, dict) and (indexed or isinstance(current, dict)):
            overlay(current, value, where)
        else:
            data[key] = value


def plain(value):
    """``value`` as the loader's input: dataclasses as dicts, tuples and arrays as lists,
    numpy scalars as Python numbers (types are still checked by the loader)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_dict(value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def to_dict(obj) -> dict:
    """The scenario as plain TOML-ready data (tuples become lists)."""
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v
    return plain(obj)
