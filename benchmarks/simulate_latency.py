#!/usr/bin/env python
"""Whole-process latency of ``lrctl simulate --no-plots --json`` against numpy's and numba's floors.

Each run is a fresh ``python -m lrctl.cli simulate --no-plots --json --out TMP`` on the
default scenario with the caches warm: lrctl's ahead-of-time kernels (:mod:`lrctl.aot`),
numba's cache and Python's bytecode (a first, untimed run of each fills them;
``PYTHONDONTWRITEBYTECODE`` is cleared for the children). In the same run, interleaved
with it, the peers:

* ``python -c pass``: the interpreter;
* ``python -c "import numpy"``: the floor of a program that needs numpy, as the
  ahead-of-time path does;
* ``python -c "import numba"``: importing numba (it imports numpy);
* one cached ``@njit(cache=True)`` function called once, from a module in a temporary
  folder: numba's import plus what its first call of any compiled function costs (its
  target context loads its typing and lowering registries, and ``numba.np.arraymath``
  imports ``scipy.linalg`` to find a BLAS). This is the floor of a program whose kernels
  are loaded from numba's cache at run time;
* the same ``lrctl simulate`` with ``LRCTL_AOT=0``: numba's JIT path (kernels from
  numba's cache), which is the fallback.

Wall time (``time.perf_counter`` around the child) and CPU time (user + system of the
child, ``resource.getrusage``) are both printed, the median of ``--repeat`` runs: on a
loaded machine the wall time waits for a core and the CPU time is the steadier figure.
``--breakdown`` also prints where one ahead-of-time run's CPU time goes (imports, the
simulation with its kernel load, writing the files).

Exits 0 if lrctl's median wall time is under the target (0.5 s), else 1; the ratios to
the floors are printed either way.

    python benchmarks/simulate_latency.py [--repeat N] [--breakdown]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

TARGET_S = 0.5

FLOOR_MODULE = textwrap.dedent('''
    from numba import njit


    @njit(cache=True)
    def one(x):
        return x + 1.0
''')

BREAKDOWN = textwrap.dedent('''
    import sys, time
    cpu = time.process_time
    marks = [("interpreter start", cpu())]
    def mark(name):
        marks.append((name, cpu()))
    import numpy
    mark("import numpy")
    import lrctl.cli
    from lrctl.output import OutputFolder, summary, write_run
    from lrctl.scenario import default_scenario
    mark("import lrctl.cli, lrctl.output")
    import lrctl.simulation
    mark("import lrctl.simulation")
    sc = default_scenario()
    mark("load the default scenario")
    lrctl.simulation.KERNELS.ready()
    mark("load the ahead-of-time kernels")
    run = lrctl.simulate(sc)
    mark(f"lrctl.simulate (integration {run.simulate_s:.3f} s wall, logging)")
    write_run(OutputFolder(sys.argv[1], "--out"), run, summary(run), fmt="csv", plots=False)
    mark("write timeseries.csv and summary.json")
    last = 0.0
    for name, t in marks:
        print(f"  {t - last:7.3f} s  {name}")
        last = t
    print(f"  {last:7.3f} s  total CPU; numba imported: {'numba' in sys.modules}")
''')


def timed(argv, env) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one child process running ``argv`` (it must succeed)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs of each (median reported; default 5)")
    parser.add_argument("--breakdown", action="store_true", help="also print where one run's CPU time goes")
    opts = parser.parse_args(argv)
    if opts.repeat < 1:
        parser.error("--repeat must be >= 1")
    py = sys.executable
    with tempfile.TemporaryDirectory(prefix="lrctl-latency-") as tmp:
        tmp = Path(tmp)
        (tmp / "floor_kernel.py").write_text(FLOOR_MODULE)
        env = dict(os.environ)
        # A warm cache is numba's and Python's: let the children keep their bytecode.
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (env.get("PYTHONPATH"), str(tmp)) if p)
        simulate = [py, "-m", "lrctl.cli", "simulate", "--no-plots", "--json", "--out", str(tmp / "out")]
        cases = {
            "python -c pass": ([py, "-c", "pass"], env),
            "import numpy": ([py, "-c", "import numpy"], env),
            "import numba": ([py, "-c", "import numba"], env),
            "numba + one cached call": ([py, "-c", "import floor_kernel; floor_kernel.one(1.0)"], env),
            "lrctl simulate, numba's JIT (LRCTL_AOT=0)": (simulate, {**env, "LRCTL_AOT": "0"}),
            "lrctl simulate --no-plots --json": (simulate, env),
        }
        for name in ("numba + one cached call", "lrctl simulate, numba's JIT (LRCTL_AOT=0)",
                     "lrctl simulate --no-plots --json"):
            timed(*cases[name])  # fill the caches; not timed
        runs = {name: [] for name in cases}
        for _ in range(opts.repeat):
            for name, case in cases.items():
                runs[name].append(timed(*case))
        load = os.getloadavg()
        print(f"median of {opts.repeat} runs each, interleaved; load average {load[0]:.2f} {load[1]:.2f} "
              f"{load[2]:.2f} on {os.cpu_count()} cpus")
        print(f"{'':44}{'wall [s]':>10}{'cpu [s]':>10}")
        median = {}
        for name, values in runs.items():
            median[name] = (statistics.median(w for w, _ in values), statistics.median(c for _, c in values))
            print(f"{name:44}{median[name][0]:10.3f}{median[name][1]:10.3f}")
        lrctl_wall, lrctl_cpu = median["lrctl simulate --no-plots --json"]
        floor_wall, floor_cpu = median["numba + one cached call"]
        numpy_wall, numpy_cpu = median["import numpy"]
        print(f"lrctl over numpy's import: {lrctl_wall - numpy_wall:+.3f} s wall, {lrctl_cpu - numpy_cpu:+.3f} s cpu; "
              f"against numba's floor (one cached call): ratio {lrctl_wall / floor_wall:.2f} (wall), "
              f"{lrctl_cpu / floor_cpu:.2f} (cpu)")
        if opts.breakdown:
            print("where one run's CPU time goes:")
            out = subprocess.run([py, "-c", BREAKDOWN, str(tmp / "out-breakdown")], env=env,
                                 capture_output=True, text=True)
            print(out.stdout.rstrip() if out.returncode == 0 else out.stderr.strip()[-500:])
    met = lrctl_wall < TARGET_S
    print(f"target: whole process < {TARGET_S:g} s (wall, warm cache): {lrctl_wall:.3f} s "
          f"{'met' if met else 'NOT MET'}; numba's floor alone is {floor_wall:.3f} s wall here")
    print("PASS" if met else "FAIL")
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
