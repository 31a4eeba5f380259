#!/usr/bin/env python
"""Benchmark: wall time of ``lrctl verify`` on the default scenario (target < 10 s).

Times ``lrctl verify --json`` end to end as a subprocess (interpreter start and imports
included) and ``verify()`` in-process, after a warm-up run that loads numba's cache. The
peer is the target itself: the script prints time / target. Beside each wall time it
prints the CPU time (user + system) and the load average: the machine is shared, and
under load the CPU seconds are the honest measure of what verify costs. It also prints how long
``import lrctl.simulation`` takes and whether it imported cvxpy (it must not: ``lrctl
simulate`` should not pay for the certificate's solver).

``--cold``: the first verify of a scenario, with nothing in lrctl's cache but the compiled
kernels (a fresh temporary ``$LRCTL_CACHE_DIR`` into which the kernels of the user cache are
copied: they are built once per install, about a minute, and are not what verify costs);
the interval bounds are computed afresh (issue 10's target: 30 s). The in-process run then
reads them from that cache (warm).

Usage: ``python benchmarks/verify_time.py [--cold]``. Exit 0 when under the target, 1
otherwise.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 10.0
COLD_TARGET_S = 30.0


def _cold_cache() -> Path:
    """A fresh cache directory holding only the user cache's compiled kernels."""
    from lrctl.aot import user_cache_dir

    cache = Path(tempfile.mkdtemp(prefix="lrctl-cold-"))
    kernels = user_cache_dir() / "kernels"
    if kernels.is_dir():
        shutil.copytree(kernels, cache / "kernels")
    return cache


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cold", action="store_true",
                        help="time the first verify, with an empty cache of interval bounds")
    cold = parser.parse_args().cold
    target = COLD_TARGET_S if cold else TARGET_S
    cmd = [sys.executable, "-m", "lrctl.cli", "verify", "--json"]
    subprocess.run(cmd, capture_output=True)  # warm-up: numba cache, kernels, bounds
    if cold:
        cache = _cold_cache()
        os.environ["LRCTL_CACHE_DIR"] = str(cache)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    cli_s = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cli_cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    if proc.returncode not in (0, 1):
        print(proc.stderr, file=sys.stderr)
        return 1

    from lrctl.scenario import default_scenario
    from lrctl.stability.certificate import verify

    sc = default_scenario()
    start, cpu = time.perf_counter(), time.process_time()
    verify(sc)
    inproc_s, inproc_cpu = time.perf_counter() - start, time.process_time() - cpu

    probe = ("import sys, time; t = time.perf_counter(); import lrctl.simulation; "
             "print(time.perf_counter() - t, 'cvxpy' in sys.modules)")
    import_s, cvxpy_loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True,
                                            text=True).stdout.split()
    label = "cold (empty bound cache)" if cold else "end to end"
    print(f"lrctl verify (CLI, {label}): {cli_s:.2f} s = {cli_s / target:.2f} x the {target:g} s target"
          f" (CPU {cli_cpu:.2f} s)")
    print(f"verify() in-process:            {inproc_s:.2f} s (CPU {inproc_cpu:.2f} s)")
    print("load average (1, 5, 15 min):    " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"import lrctl.simulation:        {float(import_s):.2f} s, cvxpy imported: {cvxpy_loaded}")
    ok = cli_s < target and cvxpy_loaded == "False"
    print("PASS" if ok else "FAIL")
    if cold:
        shutil.rmtree(cache, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
