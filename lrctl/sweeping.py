"""``lrctl sweep``: run a study (:mod:`lrctl.study`) and collect one tidy table.

One row per run: its position (``run``, ``point``, ``draw``), the value of every axis
(columns named by the field path, e.g. ``observer.eps``), the run's ``scenario_sha256``,
and the summary of ``lrctl simulate --json`` flattened (``status``, ``message``,
``t_stop``, ``x_max``, ``x_rms``, ``x_max_after_settle``, ... for x, y, alpha, beta,
``V_e_max``, ``V_beta_max`` (the Lyapunov functions of the simulator's ``V_e`` and
``V_beta`` series, weighted with :func:`lrctl.simulation.lyapunov_weights`: not levels of the
certificate's Omega), ``saturated_s`` (time with a rotor at a limit, NaN without
``[actuators]``), ``rate_limited_s`` (time with a rotor held by its rate limit, NaN without
``actuators.thrust_rate_max``), the integrator and its counts). With ``verify = true`` also
the certificate's verdict (``verify_passed``, ``verify_message``, ``eps_star_khalil``,
``eps_star_lmi`` and ``certificate_sha256``: runs with the same one share it, see
:func:`certificate_key`) and the run held to that certificate's Omega
(:attr:`lrctl.stability.certificate.Certificate.held`, in the coordinates of its carrier
design, through :mod:`lrctl.held_set`): ``omega_used``, the largest over Omega's factors of
``max_t v^T W v / level`` (<= 1 inside; a diverged run's over its samples before it
diverged), and ``left_omega`` (a logged sample outside a factor, or a diverged run). Both
are each run's own; they are NaN and None when the certificate could not be computed or
the run does not log a factor's coordinates (the command filter's states exist in ehgo
mode only). A diverged run is a row with ``status = "diverged"`` and NaN errors.
Wall-clock times are not in the table, so the same study gives the same table on any
executor.

Why Parquet (pandas + pyarrow) rather than netCDF (xarray): the result is a table of runs
with typed columns of mixed kinds (strings for status and message, integers, floats), one
row per run, and with Monte Carlo draws it is not a dense hypercube; Parquet stores exactly
that, compressed, and pandas, polars, R (arrow) and DuckDB read it directly. netCDF fits
dense labelled arrays and needs the HDF5/netCDF C libraries.

Durability: every finished run is appended as one JSON line to the index
``OUT/<name>.index.jsonl`` (keyed by the run's key: its scenario hash, and whether the
certificate was asked for) and flushed to disk; the table ``OUT/<name>.parquet`` is
rewritten from the index through a temporary file and a rename, every few seconds and at
the end. A sweep killed at any point leaves the last complete table, and rerunning the
same command reruns only the runs the index lacks (a torn last line is dropped). Because
the index is keyed by scenario, a study whose grid grows reuses every run it already has.

Execution: in this process (``workers=1``), on ``workers`` local processes
(:class:`concurrent.futures.ProcessPoolExecutor`; the first run goes alone so that it
fills numba's on-disk cache, which the others then load), or on an existing Dask
distributed cluster (``scheduler="tcp://HOST:PORT"``; ``pip install 'lrctl[dask]'``, and
Dask is imported only then).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import time
from pathlib import Path
from typing import Callable

from .exceptions import ConfigError, LrctlError
from .scenario import CHANNELS, dumps
from .study import Study, load_study

#: Table columns of a run's result, after the position, axis and hash columns.
ERROR_STATS = ("max", "rms", "max_after_settle")
SCHEMA_VERSION = 1
#: Least seconds between rewrites of the table while a sweep runs.
TABLE_INTERVAL_S = 2.0
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT_S = 5


#: How a ``verify = true`` row holds its run to Omega; part of that row's index key, so that
#: an index written under an earlier rule (the Lyapunov ``V_e`` and ``V_beta`` against the
#: certificate's ``c_e`` and ``c_beta``) has its verdict rows run again rather than mixed in.
VERDICT_RULE = "held-set"


def run_key(digest: str, verify: bool) -> str:
    """The index key of a run: its scenario's hash, and whether (and by which rule,
    :data:`VERDICT_RULE`) the verdict was asked for."""
    asked = f"verify=True|{VERDICT_RULE}" if verify else "verify=False"
    return hashlib.sha256(f"{digest}|{asked}".encode()).hexdigest()


def run_one(scenario_toml: str, verify: bool) -> dict:
    """Simulate one scenario (and verify it if asked); the result columns of its row.

    Takes the scenario as TOML text so that it crosses process and network boundaries as
    plain data. Never raises for a diverged run.
    """
    import numpy as np

    from .output import summary
    from .scenario import loads
    from .simulation import simulate

    sc = loads(scenario_toml)
    result = simulate(sc)
    doc = summary(result)  # what `lrctl simulate --json` prints for this run
    errors = doc["errors"] or {}
    row = {"status": doc["status"], "message": doc["message"], "t_stop": result.t_stop}
    for ch in CHANNELS:
        for stat in ERROR_STATS:
            row[f"{ch}_{stat}"] = errors[ch][stat] if errors else math.nan
    for name in ("V_e", "V_beta"):
        v = result.series[name]
        v = v[np.isfinite(v)]
        row[f"{name}_max"] = float(v.max()) if v.size else math.nan
    row["saturated_s"] = math.nan if result.saturated_s is None else result.saturated_s
    row["rate_limited_s"] = math.nan if result.rate_limited_s is None else result.rate_limited_s
    row["integrator"] = result.integrator
    row.update(result.counts)
    if verify:
        row.update(_verdict(sc, result))
    return row


#: The tables a row's certificate leaves out: the loop as built and the real plant (the
#: certificate is a statement about the continuous, noise-free loop on the model [plant]).
NOT_CERTIFIED = ("implementation", "measurement", "actuators", "true_plant")
#: Certificates of this process by :func:`certificate_key` (at most this many are kept).
CERTIFICATE_CACHE_SIZE = 256


@dataclasses.dataclass(frozen=True)
class _Certified:
    """What a sweep keeps of one certificate: the verdict columns every row that shares it
    carries, and the set its runs are held to (:attr:`Certificate.held`; None when verify
    raised). The set stays out of the rows: only what it says of each run goes in."""

    columns: dict
    held: tuple | None


_certificates: dict[str, _Certified] = {}


def certified_part(scenario):
    """``scenario`` without the tables of :data:`NOT_CERTIFIED`: what a row's certificate is
    computed on (the continuous, noise-free loop on the model ``[plant]``)."""
    return dataclasses.replace(scenario, **dict.fromkeys(NOT_CERTIFIED))


def certificate_key(scenario) -> str:
    """SHA-256 of :func:`certified_part`: runs that differ only in a noise seed, the sample
    rate, the rotor limits or the real plant share one certificate."""
    return certified_part(scenario).digest()


def _certificate(sc) -> _Certified:
    """``sc``'s certificate, verified once per certificate key and process (a worker that
    runs ten noise seeds of one grid point verifies it once)."""
    from .stability.certificate import verify

    key = certificate_key(sc)
    if key in _certificates:
        return _certificates[key]
    try:
        cert = verify(certified_part(sc), empirical=False)
    except LrctlError as err:  # e.g. every SDP solver failed: a result of this run
        columns = {"verify_passed": None, "verify_message": str(err), "eps_star_khalil": math.nan,
                   "eps_star_lmi": math.nan}
        held = None
    else:
        failed = [c.name for c in cert.failed]
        columns = {
            "verify_passed": cert.passed,
            "verify_message": "every check passed" if not failed else "failed: " + "; ".join(failed),
            "eps_star_khalil": _num(cert.eps_star.khalil),
            "eps_star_lmi": _num(cert.eps_star.lmi),
        }
        held = cert.held
    columns["certificate_sha256"] = key
    if len(_certificates) >= CERTIFICATE_CACHE_SIZE:
        _certificates.pop(next(iter(_certificates)))  # the oldest
    _certificates[key] = found = _Certified(columns, held)
    return found


def _verdict(sc, result) -> dict:
    """The certificate's verdict for ``sc`` and how the simulated run sat in its Omega:
    ``omega_used`` (the largest ``max_t v^T W v / level`` over the factors, NaN when a
    factor has no finite sample) and ``left_omega`` (a sample outside, NaN counting as
    outside, or a diverged run)."""
    from .held_set import inside_samples, used

    found = _certificate(sc)
    unknown = {**found.columns, "omega_used": math.nan, "left_omega": None}
    if found.held is None:
        return unknown
    try:
        inside = inside_samples(result, found.held)
        shares = list(used(result, found.held).values())
    except ValueError:  # the run does not log a factor's coordinates (a filter outside ehgo mode)
        return unknown
    omega_used = math.nan if None in shares else max(shares)
    return {**found.columns, "omega_used": omega_used, "left_omega": not (result.ok and bool(inside.all()))}


def _num(x) -> float:
    return math.nan if x is None else float(x)


# --------------------------------------------------------------------------- index and table


class RunIndex:
    """The append-only index of finished runs: one JSON line ``{"key", "row"}`` per run."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: dict[str, dict] = {}
        if path.exists():
            lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
            good = []
            for line in lines:
                try:
                    entry = json.loads(line)
                    key, row = entry["key"], entry["row"]
                except (ValueError, KeyError, TypeError):
                    continue  # a line torn by a kill: that run is simply redone
                self.rows[key] = _decode(row)
                good.append(line if line.endswith("\n") else line + "\n")
            if len(good) != len(lines) or (lines and not lines[-1].endswith("\n")):
                from .output import atomic_write_text

                atomic_write_text(path, "".join(good))
        self._fh = None

    def add(self, key: str, row: dict) -> None:
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")
        self._fh.write(json.dumps({"key": key, "row": _encode(row)}, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows[key] = row

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def _encode(row: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def _decode(row: dict) -> dict:
    """Inverse of :func:`_encode` for the float columns (NaN was written as null)."""
    floats = {"t_stop", *(f"{ch}_{s}" for ch in CHANNELS for s in ERROR_STATS), "V_e_max", "V_beta_max", "saturated_s", "rate_limited_s",
              "eps_star_khalil", "eps_star_lmi", "omega_used"}
    return {k: (math.nan if v is None and k in floats else v) for k, v in row.items()}


def table(study: Study, heads: list[dict], keys: list[str], rows: dict):
    """The tidy DataFrame of the finished runs, in run order.

    ``heads[i]``: the position, axis values and scenario hash of run ``i``; ``keys[i]`` its
    index key; ``rows``: the index's result columns by key.
    """
    import pandas as pd

    records = [{**head, **rows[key]} for head, key in zip(heads, keys) if key in rows]
    results = {}  # result columns in first-seen order (runs of different loops log different counts)
    for key in keys:
        results.update(dict.fromkeys(rows.get(key, ())))
    columns = ["run", "point", "draw", *study.axes, "scenario_sha256", *results]
    df = pd.DataFrame.from_records(records, columns=columns)
    return df.astype({"run": "int64", "point": "int64", "draw": "int64"})


def write_table(df, path: Path) -> Path:
    """Write ``df`` as Parquet through a temporary file and a rename."""
    from .output import atomic_write_bytes

    buf = io.BytesIO()
    df.to_parquet(buf, engine="pyarrow", index=False)
    return atomic_write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------- executors


def _local(pending, verify, workers, done):
    if workers == 1:
        for key, text in pending:
            done(key, run_one(text, verify))
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        try:
            (key, text), rest = pending[0], pending[1:]
            done(key, pool.submit(run_one, text, verify).result())  # fills numba's cache
            futures = {pool.submit(run_one, text, verify): key for key, text in rest}
            for fut in as_completed(futures):
                done(futures[fut], fut.result())
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def connect(address: str, field: str = "--scheduler"):
    """A ``distributed.Client`` on an existing scheduler, or a ConfigError naming ``field``."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(field, f"{address!r} needs Dask: pip install 'lrctl[dask]'") from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConfigError(field, f"{address!r} is unreachable ({reason}); expected a running Dask scheduler") from None


def _dask(client, pending, verify, done):
    from distributed import as_completed

    futures = client.map(run_one, [text for _, text in pending], verify=verify,
                         key=[f"lrctl-run-{key}" for key, _ in pending])
    keys = {fut.key: key for fut, (key, _) in zip(futures, pending)}
    try:
        for fut in as_completed(futures, loop=client.loop):
            done(keys[fut.key], fut.result())
    except BaseException:
        client.cancel(futures)
        raise


# --------------------------------------------------------------------------- the sweep


def sweep(spec, *, out=None, workers: int = 1, scheduler: str | None = None,
          progress: Callable[[int, int], None] | None = None, log: Callable[[str], None] | None = None,
          info: dict | None = None):
    """Run the study ``spec`` and return its table (a :class:`pandas.DataFrame`).

    Parameters
    ----------
    spec : str, Path or Study
        A study file (see :mod:`lrctl.study`) or a loaded study.
    out : str or Path, optional
        Folder for ``<name>.parquet`` and its index ``<name>.index.jsonl``; default
        ``sweep-out``. Runs already in the index are not run again.
    workers : int
        Local processes (1: in this process). Ignored with a scheduler.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://HOST:PORT``); overrides the study's ``[dask]``.
    progress : callable, optional
        ``progress(done, total)`` after each finished run.
    log : callable, optional
        Receives one-line messages (the CLI sends them to stderr).
    info : dict, optional
        Filled with what the ``--json`` summary reports (paths, counts, timing).

    Returns
    -------
    pandas.DataFrame
        One row per run: its grid point and draw, the value of every axis, the scenario's
        SHA-256 and the run's summary (status, tracking errors, integrator counts).

    Raises
    ------
    ConfigError
        A bad study, ``workers < 1`` or an unreachable scheduler (before any run).

    Examples
    --------
    >>> import tempfile
    >>> import lrctl
    >>> from lrctl.study import loads
    >>> study = loads('''
    ... name = "two_eps"
    ... base = "default"
    ... verify = false
    ... [grid]
    ... "observer.eps" = [0.01, 0.02]
    ... "simulation.t_final" = [2.0]
    ... ''')
    >>> with tempfile.TemporaryDirectory() as out:
    ...     table = lrctl.sweep(study, out=out)
    >>> list(table["observer.eps"]), list(table["status"])
    ([0.01, 0.02], ['ok', 'ok'])
    """
    study = spec if isinstance(spec, Study) else load_study(spec)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("--workers", f"{workers!r} is not allowed; allowed: an integer >= 1")
    field = "--scheduler" if scheduler else "dask.scheduler"
    scheduler = scheduler or study.scheduler
    out = Path(out or "sweep-out")
    stem = "".join(c if c.isalnum() or c in "._-" else "_" for c in study.name)
    table_path, index_path = out / f"{stem}.parquet", out / f"{stem}.index.jsonl"
    runs = study.runs()
    digests = [r.scenario.digest() for r in runs]
    keys = [run_key(d, study.verify) for d in digests]
    heads = [{"run": r.index, "point": r.point, "draw": r.draw, **r.values, "scenario_sha256": d}
             for r, d in zip(runs, digests)]
    client = connect(scheduler, field) if scheduler else None
    say = log or (lambda _m: None)
    start = time.perf_counter()
    index = RunIndex(index_path)
    for stale in out.glob(f".{table_path.name}.*.tmp"):  # left by a write that was killed
        stale.unlink(missing_ok=True)
    pending, seen = [], set(index.rows)
    for run, key in zip(runs, keys):
        if key not in seen:
            seen.add(key)
            pending.append((key, dumps(run.scenario)))
    total = len(set(keys))
    reused = total - len(pending)
    where = f"Dask scheduler {scheduler}" if client else f"{workers} local process{'es' if workers > 1 else ''}"
    say(f"sweep {study.name!r}: {len(runs)} runs ({total} distinct), {reused} already in "
        f"{index_path}, {len(pending)} to run on {where}")
    state = {"done": reused, "next_write": time.monotonic() + TABLE_INTERVAL_S}

    def write():
        began = time.monotonic()
        write_table(table(study, heads, keys, index.rows), table_path)
        # Rewriting the whole table costs O(runs): keep it a small share of the time.
        state["next_write"] = time.monotonic() + max(TABLE_INTERVAL_S, 20 * (time.monotonic() - began))

    def done(key, row):
        index.add(key, row)
        state["done"] += 1
        if progress is not None:
            progress(state["done"], total)
        if time.monotonic() >= state["next_write"]:
            write()

    try:
        if pending:
            if client is not None:
                _dask(client, pending, study.verify, done)
            else:
                _local(pending, study.verify, min(workers, len(pending)), done)
    finally:
        index.close()
        if client is not None:
            client.close()
        write()
    df = table(study, heads, keys, index.rows)
    if info is not None:
        info.update({
            "schema_version": SCHEMA_VERSION,
            "study": study.name, "base": study.base_source,
            "table": str(table_path), "index": str(index_path),
            "runs": len(runs), "distinct_runs": total, "reused": reused, "ran": len(pending),
            "statuses": {str(k): int(v) for k, v in df["status"].value_counts().sort_index().items()},
            "axes": study.axes, "verify": study.verify,
            "execution": {"backend": "dask" if client else "processes",
                          "workers": None if client else workers, "scheduler": scheduler},
            "elapsed_s": time.perf_counter() - start,
        })
    return df
