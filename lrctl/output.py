"""Writing results: atomic files, time series (CSV or NPZ) and the run summary.

Every file is written to a temporary name in the target folder and renamed into place, so
a reader never sees a half-written result and an old result survives a failed run.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .exceptions import ConfigError

SCHEMA_VERSION = 1

# mkstemp creates files 0600 and the rename keeps that; results get the usual mode instead.
_UMASK = os.umask(0)
os.umask(_UMASK)


def writable_folder(path, field: str) -> Path:
    """Create the output folder ``path`` up front and check it is writable, so that a bad
    folder fails before any long work; a :class:`ConfigError` names ``field``."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".lrctl-write-test"
        probe.touch()
        probe.unlink()
    except OSError as err:
        raise ConfigError(field, f"{str(path)!r} is not a writable folder: {err.strerror or err}") from None
    return folder


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def json_clean(value):
    """Replace non-finite floats by ``None`` so the JSON stays strict."""
    if isinstance(value, dict):
        return {k: json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_clean(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return json_clean(value.tolist())
    return value


def dumps_json(doc) -> str:
    return json.dumps(json_clean(doc), indent=2, allow_nan=False) + "\n"


def tracking_errors(result) -> dict | None:
    """The ``errors`` block of the summary: :attr:`lrctl.simulation.Simulation.errors` as
    plain dicts (max, RMS and post-settle max of each channel). ``None`` for a run that
    did not finish."""
    if result.errors is None:
        return None
    return {name: dataclasses.asdict(err) for name, err in result.errors.items()}


def summary(result) -> dict:
    """The ``--json`` document of ``lrctl simulate`` (schema_version 1)."""
    sc = result.scenario
    return {
        "schema_version": SCHEMA_VERSION,
        "scenario": sc.name,
        "scenario_sha256": sc.digest(),
        "mode": result.mode,
        "eps": result.eps,
        "settle_time": sc.simulation.settle_time,
        "t_final": sc.simulation.t_final,
        "errors": tracking_errors(result),
        "timing": {"simulate_s": result.simulate_s},
        "integrator": {"method": result.integrator, **result.counts},
        "status": result.status,
        "message": result.message,
    }


def series_table(result) -> tuple[list[str], np.ndarray]:
    names = ["t", *result.series]
    return names, np.column_stack([result.t, *result.series.values()])


def write_timeseries(result, path, fmt: str) -> Path:
    """Write every logged signal; ``fmt`` is ``"csv"`` or ``"npz"``."""
    names, table = series_table(result)
    buf = io.BytesIO()
    if fmt == "csv":
        np.savetxt(buf, table, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    else:
        np.savez_compressed(buf, **{n: table[:, i] for i, n in enumerate(names)})
    return atomic_write_bytes(path, buf.getvalue())
