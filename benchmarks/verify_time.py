#!/usr/bin/env python
"""Benchmark: wall time of ``lrctl verify`` on the default scenario (target < 10 s).

Times ``lrctl verify --json`` end to end as a subprocess (interpreter start and imports
included) and ``verify()`` in-process, after a warm-up run that loads numba's cache. The
peer is the target itself: the script prints time / target. Beside each wall time it
prints the CPU time (user + system) and the load average: the machine is shared, and
under load the CPU seconds are the honest measure of what verify costs. It also prints how long
``import lrctl.simulation`` takes and whether it imported cvxpy (it must not: ``lrctl
simulate`` should not pay for the certificate's solver).

Usage: ``python benchmarks/verify_time.py``. Exit 0 when under the target, 1 otherwise.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time

TARGET_S = 10.0


def main() -> int:
    cmd = [sys.executable, "-m", "lrctl.cli", "verify", "--json"]
    subprocess.run(cmd, capture_output=True)  # warm-up: numba cache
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
    print(f"lrctl verify (CLI, end to end): {cli_s:.2f} s = {cli_s / TARGET_S:.2f} x the {TARGET_S:g} s target"
          f" (CPU {cli_cpu:.2f} s)")
    print(f"verify() in-process:            {inproc_s:.2f} s (CPU {inproc_cpu:.2f} s)")
    print("load average (1, 5, 15 min):    " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"import lrctl.simulation:        {float(import_s):.2f} s, cvxpy imported: {cvxpy_loaded}")
    ok = cli_s < TARGET_S and cvxpy_loaded == "False"
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
