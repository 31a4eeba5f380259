"""The simulation's kernels compiled ahead of time, so that a run does not import numba.

numba's import and first call cost 0.6-1.0 s, ten times the integration of the default
scenario. :func:`provide` gives a set of :class:`lrctl.jit.Kernel` an ahead-of-time
compiled version: an extension module that numba's ``pycc`` builds from the same Python
sources (the kernels and every function they inline), on first use, into the user's cache
(:func:`user_cache_dir` ``/kernels``), once per version of those sources, numpy, numba
and the interpreter. Each later process loads it with ``importlib``, which needs only
numpy. The module is exactly numba's compilation of the same code, so its results equal
the JIT's (a test compares them); the JIT stays the fallback:

* when the module cannot be built (no C compiler, ``numba.pycc`` gone from a later numba;
  the reason is kept beside it, so the build is not retried every run: delete that
  ``.failed`` file to retry), or ``LRCTL_AOT=0``;
* for a call whose arguments do not have the types the module was compiled for
  (:func:`lrctl.jit.signature_of`).

Either way a note on stderr says so and the run goes on, as correct and as before.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib.machinery
import importlib.util
import json
import os
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from . import jit

PACKAGE = Path(__file__).resolve().parent
#: ``LRCTL_AOT=0`` runs numba's JIT instead (the reference the module is tested against).
ENV_SWITCH = "LRCTL_AOT"


def user_cache_dir() -> Path:
    """lrctl's cache: ``$LRCTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/lrctl``, else
    ``~/.cache/lrctl``."""
    if os.environ.get("LRCTL_CACHE_DIR"):
        return Path(os.environ["LRCTL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lrctl"


def module_name(sources) -> str:
    """The extension module's name: a digest of ``sources`` (files of the package), numpy,
    numba (its location and modification time, read without importing it) and the
    interpreter's extension ABI."""
    digest = hashlib.sha256()
    for name in sources:
        digest.update((PACKAGE / name).read_bytes())
    spec = importlib.util.find_spec("numba")
    numba_init = Path(spec.origin) if spec is not None and spec.origin else None
    stamp = f"{numba_init}:{numba_init.stat().st_mtime_ns}" if numba_init else "no numba"
    digest.update(f"{np.__version__}|{stamp}|{importlib.machinery.EXTENSION_SUFFIXES[0]}".encode())
    return f"lrctl_kernels_{digest.hexdigest()[:16]}"


class AheadOfTime:
    """The ahead-of-time module of one set of kernels (:func:`provide`): found, built or
    failed, once per process."""

    def __init__(self, kernels: dict, examples, sources):
        self.kernels, self.examples, self.sources = kernels, examples, sources
        self.resolved = None  # {name: (function, signature)} once loaded, {} if it failed

    def ready(self) -> bool:
        """Load (or build) the module now; whether the kernels will run from it (if not, a
        note on stderr has said why)."""
        try:
            return self.get(next(iter(self.kernels))) is not None
        except RuntimeError as exc:
            jit.note(f"{exc}; using numba's JIT compiler")
            return False

    def get(self, name):
        """``(function, signature)`` of kernel ``name``; raises RuntimeError with the reason
        at the first call if the module cannot be had, and returns None after it (one note)."""
        if self.resolved is None:
            self.resolved = {}
            self.resolved = self._load()
        return self.resolved.get(name)

    def _load(self) -> dict:
        if os.environ.get(ENV_SWITCH) == "0":
            raise RuntimeError(f"{ENV_SWITCH}=0: the ahead-of-time kernels are not used")
        name = module_name(self.sources)
        folder = user_cache_dir() / "kernels"
        built = folder / f"{name}.json"
        failed = folder / f"{name}.failed"
        try:
            if not built.is_file():
                folder.mkdir(parents=True, exist_ok=True)
                with file_lock(folder / f"{name}.lock"):
                    if not built.is_file() and not failed.is_file():
                        self._build(name, folder)
            if failed.is_file():
                raise RuntimeError(f"building the ahead-of-time kernels failed "
                                   f"({failed.read_text().strip()}; delete {failed} to retry)")
            signatures = json.loads(built.read_text())
            path = folder / (name + importlib.machinery.EXTENSION_SUFFIXES[0])
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        except (OSError, ImportError, ValueError, AttributeError, KeyError) as exc:
            raise RuntimeError(f"the ahead-of-time kernels in {folder} cannot be loaded ({exc})") from None
        return {kernel: (getattr(module, kernel), signatures[kernel]) for kernel in self.kernels}

    def _build(self, name: str, folder: Path) -> None:
        """Compile every kernel with numba.pycc for its example's types; the module and
        its signatures are moved into ``folder`` when complete (the ``.json`` last), a
        failure's reason is written to ``name.failed``."""
        jit.note(f"compiling the simulation's kernels ahead of time into {folder} "
                 "(once for this version; about a minute)")
        tmp = Path(tempfile.mkdtemp(prefix=f"{name}-", dir=folder))
        try:
            numba = jit.load_numba()
            with warnings.catch_warnings():  # pycc is "pending deprecation", said in the README
                warnings.simplefilter("ignore", numba.NumbaPendingDeprecationWarning)
                from numba.pycc import CC

            cc = CC(name)
            cc.output_dir = str(tmp)
            examples = self.examples()
            for kernel, function in self.kernels.items():
                cc.export(kernel, tuple(numba.typeof(arg) for arg in examples[kernel]))(function.py_func)
            with contextlib.redirect_stdout(sys.stderr):
                cc.compile()
            library = name + importlib.machinery.EXTENSION_SUFFIXES[0]
            os.replace(tmp / library, folder / library)
            signatures = {kernel: [jit.signature_of(arg) for arg in examples[kernel]] for kernel in self.kernels}
            (tmp / "signatures.json").write_text(json.dumps(signatures, indent=1))
            os.replace(tmp / "signatures.json", folder / f"{name}.json")
        except Exception as exc:  # noqa: BLE001 - any failure of the build means: use the JIT
            (folder / f"{name}.failed").write_text(f"{type(exc).__name__}: {exc}".splitlines()[0][:300] + "\n")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def file_lock(path: Path):
    """An exclusive lock on ``path`` between processes (pytest workers, sweep workers) building
    at once (the test suite's shared certificates take it too)."""
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def provide(kernels: dict, examples, sources) -> AheadOfTime:
    """Give each :class:`lrctl.jit.Kernel` of ``kernels`` (export name to kernel) its
    ahead-of-time version, found or built at the first call of any of them.

    Parameters
    ----------
    kernels : dict of str to lrctl.jit.Kernel
    examples : callable
        ``examples() -> {name: args}``: arguments of the types to compile each kernel for
        (called only to build; it must not call the kernels).
    sources : tuple of str
        Files of the package whose code the kernels contain (the module's version).

    Returns
    -------
    AheadOfTime
    """
    module = AheadOfTime(kernels, examples, tuple(sources))
    for name, kernel in kernels.items():
        kernel.provide_ahead_of_time(lambda name=name: module.get(name))
    return module
