"""Writing results: atomic files, the output folder as a transaction, time series (CSV or
NPZ) and the run summary.

Every single file is written to a temporary name in its folder and renamed into place, so
a reader never sees a half-written file. The output folder of ``lrctl simulate`` is one
set (time series, summary, figures) and is replaced as a whole by :class:`OutputFolder`:
the new set is written into a fresh folder beside it, which is then swapped in; stale
files of an earlier run go with the old set; leftovers of a killed run are removed by the
next run; concurrent runs into one folder serialize on a lock file.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import errno
import fcntl
import hashlib
import io
import json
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .errors import show
from .exceptions import ConfigError

SCHEMA_VERSION = 1

# mkstemp creates files 0600 and the rename keeps that; results get the usual mode instead.
_UMASK = os.umask(0)
os.umask(_UMASK)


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


def _folder_error(option: str, path, reason: str):
    return ConfigError(option, f"{show(str(path))} {reason}")


def writable_folder(path, option: str) -> Path:
    """Create the folder ``path`` and check that files can be written in it, before any
    long work starts. The probe file has a unique name, so concurrent checks of one folder
    cannot disturb each other."""
    if not str(path).strip():
        raise _folder_error(option, path, "is not allowed; allowed: a folder name (an empty one would write into the current folder)")
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise _folder_error(option, path, "is an existing file; allowed: a folder (new or existing)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".lrctl-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise _folder_error(option, path, f"is not a writable folder: {err.strerror or err}") from None
    return folder


# --------------------------------------------------------------------------- output folder

#: Files ``lrctl simulate`` writes; an existing output folder may hold nothing else.
RUN_FILES = frozenset({"timeseries.csv", "timeseries.npz", "summary.json", "fig2_tracking.png",
                       "fig2_tracking.svg", "estimation_errors.png", "estimation_errors.svg"})
_TEMP_FILE = re.compile(r"\.(?P<name>[^/]+)\.[^./]+\.tmp")
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where the
    system or the file system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputFolder:
    """The output folder ``D`` of one run, replaced as a whole or not at all.

    ``OutputFolder(D, option)`` checks ``D`` and creates the staging folder
    ``.D.lrctl-stage-<pid>-<random>`` beside it (so a bad ``--out`` fails before any long
    work). Files are written into :attr:`staging`; :meth:`commit` then swaps the staging
    folder in as ``D`` under the lock file ``.D.lrctl-lock`` (an atomic exchange where the
    system has one, otherwise ``D`` is first renamed to ``.D.lrctl-old-<pid>``), and
    :meth:`abort` removes it, leaving ``D`` as it was. Under the same lock, leftovers of
    killed runs (staging folders of dead processes, old sets, temporary files) are
    removed, and an old set whose swap was interrupted is put back.

    ``D`` must be absent, empty or hold only files lrctl writes (:data:`RUN_FILES`): a
    folder with anything else is refused, since the swap would remove it.
    """

    def __init__(self, path, option: str = "--out"):
        if not str(path).strip():
            raise _folder_error(option, path, "is not allowed; allowed: a folder name (an empty one would write into the current folder)")
        self.target = Path(path).absolute()
        self.option = option
        if self.target.exists() and not self.target.is_dir():
            raise _folder_error(option, path, "is an existing file; allowed: a folder (new, or the output folder of an earlier run)")
        self._check_foreign()
        parent, name = self.target.parent, self.target.name
        if not name or name in (".", ".."):
            raise _folder_error(option, path, "is not allowed; allowed: a folder with a name of its own (it is replaced as a whole)")
        self._prefix = f".{name}.lrctl-"
        self.lock_path = parent / f"{self._prefix}lock"
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.staging = Path(tempfile.mkdtemp(dir=parent, prefix=f"{self._prefix}stage-{os.getpid()}-"))
        except OSError as err:
            raise _folder_error(option, path, f"is not in a writable folder: {err.strerror or err}") from None
        os.chmod(self.staging, 0o777 & ~_UMASK)
        # Clean up after killed runs now, whether or not this one gets to commit.
        with self._locked():
            self._clean_leftovers()

    @contextlib.contextmanager
    def _locked(self):
        """Hold the lock file beside ``D`` (blocking: commits are short)."""
        with open(self.lock_path, "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    def _check_foreign(self) -> None:
        if not self.target.is_dir():
            return
        for entry in os.scandir(self.target):
            temp = _TEMP_FILE.fullmatch(entry.name)
            if entry.name in RUN_FILES or (temp and temp.group("name") in RUN_FILES):
                continue
            raise _folder_error(self.option, self.target,
                                f"holds {show(entry.name)}, which lrctl did not write; allowed: a new or empty folder, "
                                "or the output folder of an earlier run (it is replaced as a whole)")

    def final(self, name: str) -> Path:
        """Where the file ``name`` of the staging folder will be after :meth:`commit`."""
        return self.target / name

    def _clean_leftovers(self) -> None:
        """Under the lock: remove what killed runs left beside ``D``."""
        parent = self.target.parent
        for entry in os.scandir(parent):
            if not entry.name.startswith(self._prefix) or entry.path == str(self.staging):
                continue
            rest = entry.name[len(self._prefix):]
            if rest.startswith("stage-"):
                pid = rest.split("-")[1]
                if pid.isdigit() and _pid_alive(int(pid)):
                    continue  # a run (maybe another thread of this process) is writing its set
                shutil.rmtree(entry.path, ignore_errors=True)
            elif rest.startswith("old-"):
                if not self.target.exists():
                    os.rename(entry.path, self.target)  # a swap was interrupted: put the old set back
                else:
                    shutil.rmtree(entry.path, ignore_errors=True)

    def commit(self) -> Path:
        """Swap the staging folder in as ``D``; return ``D``."""
        with self._locked():
            self._clean_leftovers()
            self._check_foreign()
            if not self.target.exists():
                os.rename(self.staging, self.target)
            elif _exchange(self.staging, self.target):
                shutil.rmtree(self.staging)  # now the old set
            else:
                old = self.target.parent / f"{self._prefix}old-{os.getpid()}"
                os.rename(self.target, old)
                os.rename(self.staging, self.target)
                shutil.rmtree(old)
        return self.target

    def abort(self) -> None:
        """Remove the staging folder; ``D`` stays as it was."""
        shutil.rmtree(self.staging, ignore_errors=True)


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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


#: Channels of the tracking verdict and the tolerance field (of ``[simulation]``) each
#: is held to: the platform pose, the flat output the controller tracks.
TRACKED = {"x": "position_tolerance", "y": "position_tolerance", "alpha": "angle_tolerance"}
UNITS = {"x": "m", "y": "m", "alpha": "rad"}
#: Every status of a run. ``ok`` and ``not tracking`` finished (results are written);
#: ``diverged`` and ``budget`` did not (nothing is written).
STATUSES = ("ok", "not tracking", "diverged", "budget")


def verdict(result, errors: dict | None) -> tuple[str, str]:
    """``(status, message)`` of a run: a finished run whose post-settle error exceeds the
    scenario's tolerance (``simulation.position_tolerance`` / ``angle_tolerance``) is
    ``"not tracking"``; otherwise the integrator's own status and message."""
    if not result.ok or errors is None:
        return result.status, result.message
    sim = result.scenario.simulation
    misses = []
    for channel, tol_field in TRACKED.items():
        err, tol = errors[channel]["max_after_settle"], getattr(sim, tol_field)
        if not (math.isfinite(err) and err <= tol):
            misses.append(f"max |{channel} - {channel}^d| after {sim.settle_time:g} s = {err:.3g} {UNITS[channel]} "
                          f"> simulation.{tol_field} = {tol:g} {UNITS[channel]}")
    if misses:
        return "not tracking", f"{result.message}, but " + "; ".join(misses)
    return result.status, result.message


def summary(result) -> dict:
    """The ``--json`` document of ``lrctl simulate`` (schema_version 1)."""
    sc = result.scenario
    errors = tracking_errors(result)
    status, message = verdict(result, errors)
    doc = {
        "schema_version": SCHEMA_VERSION,
        "scenario": sc.name,
        "scenario_sha256": sc.digest(),
        "mode": result.mode,
        "eps": result.eps,
        "settle_time": sc.simulation.settle_time,
        "t_final": sc.simulation.t_final,
        "errors": errors,
        "timing": {"simulate_s": result.simulate_s},
        "integrator": {"method": result.integrator, **result.counts},
        "status": status,
        "message": message,
    }
    if result.saturated_s is not None:  # with [actuators]: time with a rotor at a limit
        doc["saturated_s"] = result.saturated_s
    if result.rate_limited_s is not None:  # with actuators.thrust_rate_max
        doc["rate_limited_s"] = result.rate_limited_s
    return doc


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


def write_run(folder: OutputFolder, result, doc: dict, *, fmt: str, plots: bool) -> Path:
    """Write a finished run into ``folder`` as one set and commit it.

    The set: ``timeseries.<fmt>``, the figures unless ``plots`` is false, and
    ``summary.json`` last, which is ``doc`` with ``outputs`` (the final paths) and
    ``sha256`` (every other file of the set by name, with its hash) added. ``doc`` is
    updated in place.
    """
    stage = folder.staging
    written = [write_timeseries(result, stage / f"timeseries.{fmt}", fmt)]
    if plots:
        from .plots import estimation_figure, save_figure, tracking_figure

        written += save_figure(tracking_figure(result), stage / "fig2_tracking")
        if result.mode == "ehgo":
            written += save_figure(estimation_figure(result), stage / "estimation_errors")
    doc["outputs"] = [str(folder.final(p.name)) for p in written] + [str(folder.final("summary.json"))]
    doc["sha256"] = {p.name: file_sha256(p) for p in written}
    atomic_write_text(stage / "summary.json", dumps_json(doc))
    return folder.commit()
