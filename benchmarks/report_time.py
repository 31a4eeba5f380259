#!/usr/bin/env python
"""Benchmark: wall time of the whole stability report of the default scenario.

Runs ``lrctl report --out TMP`` (HTML and PDF, ``--empirical``, the README's main-job
command) and ``lrctl report --no-empirical --out TMP`` as subprocesses with the interpreter
that runs this script, and times each end to end: interpreter start, imports, verify, the
simulations and the eps sweep, the figures, the HTML and WeasyPrint's PDF. A warm-up
``lrctl simulate --no-plots`` run first loads (or builds) numba's on-disk cache, so the
times are those of a machine where lrctl has run once, as in the README.

PASS when the report with ``--empirical`` takes less than 60 s of wall time. The CPU time
of each run (user + system, of the child process) is printed too: on a shared machine the
wall time also measures the other processes, the CPU time does not.

Usage: ``python benchmarks/report_time.py [--json]``. Exit code 0 on PASS, 1 on FAIL.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

TARGET_S = 60.0
LRCTL = [sys.executable, "-m", "lrctl.cli"]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(*args: str) -> tuple[float, float]:
    """Wall time and CPU time [s] of ``lrctl ARGS``; raises if it fails."""
    start, cpu = time.perf_counter(), _children_cpu()
    proc = subprocess.run([*LRCTL, *args], capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"lrctl {' '.join(args)} exited {proc.returncode}: {proc.stderr.strip()}")
    return elapsed, _children_cpu() - cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print a JSON document")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        timed("simulate", "--no-plots", "--out", os.path.join(tmp, "warm-up"))
        empirical = timed("report", "--out", os.path.join(tmp, "empirical"))
        plain = timed("report", "--no-empirical", "--out", os.path.join(tmp, "plain"))
        result = {"empirical_s": empirical[0], "empirical_cpu_s": empirical[1],
                  "no_empirical_s": plain[0], "no_empirical_cpu_s": plain[1]}
    result.update(target_s=TARGET_S, passed=result["empirical_s"] < TARGET_S,
                  python=platform.python_version(), cpus=os.cpu_count())
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"lrctl report (--empirical):    {result['empirical_s']:.1f} s wall, "
              f"{result['empirical_cpu_s']:.1f} s CPU  (target < {TARGET_S:g} s wall)")
        print(f"lrctl report --no-empirical:   {result['no_empirical_s']:.1f} s wall, "
              f"{result['no_empirical_cpu_s']:.1f} s CPU")
        print("PASS" if result["passed"] else "FAIL")
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
