#!/usr/bin/env python
"""Benchmark: a 1000-run Monte Carlo of the default scenario with ``lrctl sweep --workers 2``
(target: under 5 minutes on a 2-core machine, numba's cache warm).

The study draws the real plant's five mass and inertia parameters +-20 % off the
controller's model (``true_plant.*``: model mismatch) and the phases of the four
disturbances. The peer, measured in the same run, is the plain loop a user would otherwise
write: the same scenarios through :func:`lrctl.simulation.simulate` one after another in
this process (on the first 100 runs, scaled to the study's size). The script prints the
sweep's wall time and CPU time (its own and its workers'), both per run, the peer's, the
ratio sweep / peer, the time projected for two idle cores (CPU seconds / 2, which the
machine's load does not change) and the load average, and exits 1 when over the target.

With ``--sampled`` the base is ``analysis/studies/paper_1khz.toml`` (the default scenario
flown at 1 kHz with 1 mm / 1 mrad of sensor noise) and every draw also gets a fresh noise
seed: the issue's plant +-20 %, disturbance phases and noise seeds.

Usage: ``python benchmarks/sweep_mc.py [--runs N] [--sampled]`` (default 1000 runs).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 300.0
PEER_RUNS = 100

STUDY = """\
name = "mc"
base = "{base}"
verify = false

[monte_carlo]
draws = {runs}
seed = 2026
{seeds}
[monte_carlo.relative]
"true_plant.m_Q" = 0.2
"true_plant.m_P" = 0.2
"true_plant.L" = 0.2
"true_plant.I_Q" = 0.2
"true_plant.I_P" = 0.2
[monte_carlo.uniform]
"disturbance.x[0].phase" = [0.0, 6.283185307179586]
"disturbance.y[0].phase" = [0.0, 6.283185307179586]
"disturbance.alpha[0].phase" = [0.0, 6.283185307179586]
"disturbance.beta[0].phase" = [0.0, 6.283185307179586]
"""


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--sampled", action="store_true", help="1 kHz with sensor noise, noise seeds drawn")
    args = parser.parse_args()
    runs = args.runs
    from lrctl.output import summary
    from lrctl.simulation import simulate
    from lrctl.study import loads

    base = Path(__file__).resolve().parent.parent / "analysis" / "studies" / "paper_1khz.toml"
    fields = {"base": base.as_posix() if args.sampled else "default",
              "seeds": 'seeds = ["measurement.seed"]' if args.sampled else ""}
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "mc.toml"
        spec.write_text(STUDY.format(runs=runs, **fields))
        study = loads(STUDY.format(runs=runs, **fields))
        scenarios = [r.scenario for r in study.runs()[:PEER_RUNS]]
        simulate(scenarios[0])  # warms numba's cache
        start, cpu0 = time.perf_counter(), _children_cpu()
        proc = subprocess.run([sys.executable, "-m", "lrctl.cli", "sweep", str(spec), "--out", tmp,
                               "--workers", "2", "--json"], capture_output=True, text=True)
        sweep_s, sweep_cpu = time.perf_counter() - start, _children_cpu() - cpu0
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        statuses = json.loads(proc.stdout)["statuses"]
        start, cpu0 = time.perf_counter(), time.process_time()
        for sc in scenarios:
            summary(simulate(sc))  # what the sweep computes for a row
        peer_wall, peer_cpu = time.perf_counter() - start, time.process_time() - cpu0
    load_after = os.getloadavg()
    n = len(scenarios)
    peer_s = peer_wall * runs / n
    print(f"lrctl sweep, {runs} runs of {fields['base']}, --workers 2: {sweep_s:.1f} s wall "
          f"(end to end, interpreter and worker start included); statuses {statuses}")
    # CPU seconds do not depend on what else runs on the machine; wall time does.
    print(f"  CPU time of the sweep and its workers: {sweep_cpu:.1f} s = {sweep_cpu / runs:.4f} CPU-s per run; "
          f"projected on 2 idle cores: {sweep_cpu / 2:.0f} s")
    print(f"peer: sequential simulate() + summary loop in one process: {peer_wall / n:.4f} s wall, "
          f"{peer_cpu / n:.4f} CPU-s per run (on {n} runs), {peer_s:.1f} s projected for {runs}")
    print(f"sweep / target ({TARGET_S:.0f} s): {sweep_s / TARGET_S:.3f}")
    print(f"sweep / peer (wall): {sweep_s / peer_s:.3f}; CPU per run, sweep / peer: "
          f"{sweep_cpu / runs / (peer_cpu / n):.3f}")
    print(f"load average (1, 5, 15 min) before: {', '.join(f'{v:.2f}' for v in load_before)}; "
          f"after: {', '.join(f'{v:.2f}' for v in load_after)} (2 cores)")
    return 0 if sweep_s < TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
