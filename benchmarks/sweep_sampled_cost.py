#!/usr/bin/env python
"""Benchmark: the sampled-data loop costs the same at eps = 1e-4 as at eps = 1e-2
(target: at most 3x), where the continuous loop's cost grows with 1/eps.

Both loops run the default scenario for 2 s. The sampled loop runs at 50 kHz, a rate at
which eps = 1e-4 still tracks (T / eps = 0.2; a sampled EHGO needs T << eps, see the
README), so both runs do the full work. The peer, measured in the same run, is lrctl's
continuous loop (adaptive Radau / DOPRI5 on the stiff 20-state system) at the same two eps.
Prints integration seconds (median of 3) and the ratios; exit 1 when the sampled ratio
exceeds 3.

Usage: ``python benchmarks/sweep_sampled_cost.py``.
"""

from __future__ import annotations

import statistics
import sys

from lrctl.scenario import default_scenario, from_dict, to_dict
from lrctl.simulation import simulate

RATE_HZ = 50_000.0
T_FINAL = 2.0
TARGET = 3.0


def scenario(eps: float, sampled: bool):
    data = to_dict(default_scenario().replace(**{"observer.eps": eps, "simulation.t_final": T_FINAL}))
    if sampled:
        data["implementation"] = {"rate_hz": RATE_HZ}
    return from_dict(data)


def seconds(sc, repeats: int = 3) -> tuple[float, str]:
    runs = [simulate(sc) for _ in range(repeats)]
    assert all(r.ok for r in runs), runs[0].message
    return statistics.median(r.simulate_s for r in runs), runs[0].integrator


def main() -> int:
    rows = {}
    for sampled in (True, False):
        for eps in (1e-2, 1e-4):
            rows[sampled, eps] = seconds(scenario(eps, sampled), repeats=3 if sampled else 1)
    for (sampled, eps), (s, method) in rows.items():
        label = f"sampled {RATE_HZ / 1e3:g} kHz" if sampled else "continuous"
        print(f"{label:<16} eps = {eps:g}: {s:8.3f} s ({method})")
    ratio = rows[True, 1e-4][0] / rows[True, 1e-2][0]
    peer = rows[False, 1e-4][0] / rows[False, 1e-2][0]
    print(f"sampled cost ratio eps 1e-4 / 1e-2: {ratio:.2f} (target <= {TARGET:g})")
    print(f"peer, continuous loop, same ratio: {peer:.1f}")
    return 0 if ratio <= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
