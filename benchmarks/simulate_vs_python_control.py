#!/usr/bin/env python
"""Benchmark: lrctl's compiled closed loop against the same loop in python-control.

On the default ehgo scenario (docs/theory.md §8, eps = 0.01, 10 s):

* lrctl: ``Simulation.simulate_s`` of :func:`lrctl.simulation.simulate`, the wall time
  of the compiled Radau IIA integration alone (numba compilation is excluded by a
  warm-up run; the logging of signals afterwards is not timed).
* python-control: the same right-hand side, ``lrctl.closed_loop.ehgo_integrated_loop``
  called from Python on the 20-state vector lrctl integrates (the platform chains of the
  observer in scaled error coordinates), wrapped as a ``control.nlsys`` with no inputs and
  simulated by ``control.input_output_response`` with LSODA (rtol 1e-7, atol 1e-9,
  max_step 0.01) on the same output grid. The whole call is timed. The same is also run
  with the pure-Python original of the right-hand side (``ehgo_integrated_loop.py_func``),
  which is what a python-control user without lrctl's compiled kernels would write.
* reference: ``scipy.integrate.solve_ivp`` with DOP853, rtol 1e-10, atol 1e-12, of the
  same right-hand side on the same grid.

Every trajectory is compared in the raw estimates (``lrctl.closed_loop.raw_state``).

Each timed run is repeated ``--repeat`` times and the median is reported. The deviation of
each trajectory from the reference is the max absolute difference over the output grid:
over the 8 plant states, over all 20 states, and for the 12 estimates relative to each
one's peak (as benchmarks/eps_scaling.py measures it: lrctl's estimates have tolerances in
the observer's scale, atol / eps^(k-1), so an absolute figure mixes scales).

Two verdicts, both printed: the ratio against the loop written in Python (what a
python-control user writes) and against lrctl's compiled loop called from python-control
(which compares the integrators alone). PASS (exit 0) needs ratio >= 20 in both and lrctl's
plant deviation <= 1e-4.

Usage: ``python benchmarks/simulate_vs_python_control.py [--repeat N] [--json]``.
Exit code 0 on PASS, 1 on FAIL.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

RATIO_MIN = 20.0
DEVIATION_MAX = 1e-4


def _environment() -> dict:
    import control
    import numba
    import scipy

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
        "numba": numba.__version__,
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        "OPENBLAS_L2_SIZE": os.environ.get("OPENBLAS_L2_SIZE"),
    }


def run(repeat: int) -> dict:
    import control
    from scipy.integrate import solve_ivp

    from lrctl.scenario import default_scenario
    from lrctl.closed_loop import (ESTIMATE_STATES, PLANT_STATES, ehgo_args, ehgo_integrated_loop, initial_state,
                                   integrated_state, raw_state)
    from lrctl.simulation import output_times, simulate

    sc = default_scenario()
    assert sc.simulation.mode == "ehgo"
    names = (*PLANT_STATES, *ESTIMATE_STATES)
    args = ehgo_args(sc)
    x0 = integrated_state(sc, initial_state(sc, "ehgo"))
    T = output_times(sc)

    # --- lrctl (warm-up first: compilation or cache loading is not timed)
    warm = simulate(sc)
    assert warm.ok, warm.message
    lrctl_times, result = [], warm
    for _ in range(repeat):
        result = simulate(sc)
        assert result.ok, result.message
        lrctl_times.append(result.simulate_s)
    X_lrctl = np.column_stack([result.states, result.estimates])
    assert np.array_equal(result.t, T)

    # --- the same right-hand side, called from Python
    def rhs(t, x):
        dx = np.empty(20)
        ehgo_integrated_loop.dispatcher(t, x, args, dx)
        return dx

    # Two right-hand sides for python-control: the compiled dispatcher of
    # ehgo_integrated_loop called from Python (numba's own, not lrctl.jit's Kernel around it,
    # whose checks would add to every call), and its pure-Python original (.py_func).
    variants = {"compiled": ehgo_integrated_loop.dispatcher, "python": ehgo_integrated_loop.py_func}
    pc = {}
    for variant, fn in variants.items():
        calls = [0]

        def updfcn(t, x, u, params, fn=fn, calls=calls):
            calls[0] += 1
            dx = np.empty(20)
            fn(t, x, args, dx)
            return dx

        sys_ = control.nlsys(updfcn, None, inputs=0, outputs=20, states=20, name=f"lrctl_ehgo_{variant}")
        times, X = [], None
        for _ in range(repeat):
            calls[0] = 0
            start = time.perf_counter()
            resp = control.input_output_response(
                sys_, T, 0, x0, solve_ivp_method="LSODA",
                solve_ivp_kwargs=dict(rtol=1e-7, atol=1e-9, max_step=0.01))
            times.append(time.perf_counter() - start)
            X = raw_state(sc, np.asarray(resp.states).T, T)
        assert X.shape == X_lrctl.shape
        pc[variant] = {"times": times, "X": X, "rhs_evaluations": calls[0]}

    # --- reference
    start = time.perf_counter()
    ref = solve_ivp(rhs, (T[0], T[-1]), x0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=T)
    ref_s = time.perf_counter() - start
    assert ref.success, ref.message
    X_ref = raw_state(sc, ref.y.T, T)

    peak = np.maximum(np.abs(X_ref[:, 8:]).max(axis=0), 1e-300)

    def deviation(X):
        d = np.abs(X - X_ref)
        return {"all_states": float(d.max()), "plant_states": float(d[:, :8].max()),
                "estimates_relative_to_peak": float((d[:, 8:].max(axis=0) / peak).max()),
                "worst_state": names[int(np.argmax(d.max(axis=0)))]}

    t_lrctl = statistics.median(lrctl_times)
    dev_lrctl = deviation(X_lrctl)
    pc_doc = {}
    for variant, r in pc.items():
        median = statistics.median(r["times"])
        pc_doc[variant] = {
            "median_s": median, "runs_s": r["times"], "rhs_evaluations": r["rhs_evaluations"],
            "ratio": median / t_lrctl, "deviation_from_reference": deviation(r["X"]),
        }
    pc_doc["compiled"]["rhs"] = "lrctl.closed_loop.ehgo_integrated_loop (numba dispatcher) called from Python"
    pc_doc["python"]["rhs"] = ("lrctl.closed_loop.ehgo_integrated_loop.py_func (the loop in Python, as a "
                               "python-control user writes it)")
    ratio = pc_doc["compiled"]["ratio"]
    accurate = dev_lrctl["plant_states"] <= DEVIATION_MAX
    verdicts = {variant: bool(pc_doc[variant]["ratio"] >= RATIO_MIN and accurate) for variant in pc_doc}
    passed = all(verdicts.values())
    return {
        "schema_version": 1,
        "scenario": sc.name,
        "eps": sc.observer.eps,
        "t_final": sc.simulation.t_final,
        "output_points": int(T.size),
        "repeat": repeat,
        "lrctl": {"median_s": t_lrctl, "runs_s": lrctl_times,
                  "integrator": {"method": result.integrator, **result.counts},
                  "method": f"compiled {result.integrator} (lrctl.integrator), rtol {sc.simulation.rtol:g}, "
                            f"atol {sc.simulation.atol:g}, dense output",
                  "deviation_from_reference": dev_lrctl},
        "python_control": {
            "method": "control.nlsys + input_output_response, LSODA, rtol 1e-7, atol 1e-9, max_step 0.01",
            **pc_doc,
        },
        "reference": {"method": "scipy solve_ivp DOP853, rtol 1e-10, atol 1e-12", "wall_s": ref_s,
                      "rhs_evaluations": int(ref.nfev)},
        "ratio": ratio,
        "criteria": {"ratio_min": RATIO_MIN, "lrctl_plant_deviation_max": DEVIATION_MAX,
                     "ratio_is_against": "python_control.compiled", "verdicts": verdicts},
        "passed": passed,
        "environment": _environment(),
    }


def _print(doc: dict) -> None:
    env = doc["environment"]
    blas = ", ".join(f"{k}={env[k]}" if env[k] is not None else f"{k} unset"
                     for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"))
    pc = doc["python_control"]
    print(f"scenario {doc['scenario']!r}: ehgo, eps = {doc['eps']:g} s, t_final = {doc['t_final']:g} s, "
          f"{doc['output_points']} output points, median of {doc['repeat']} runs")
    print(f"environment: python {env['python']}, numpy {env['numpy']}, scipy {env['scipy']}, "
          f"control {env['control']}, numba {env['numba']}, {env['cpus']} cpus; {blas}")
    print(f"reference: {doc['reference']['method']} ({doc['reference']['wall_s']:.2f} s, "
          f"{doc['reference']['rhs_evaluations']} rhs evaluations)")
    print("max deviation from the reference over the output grid: all 20 states, plant states, estimates / peak")
    print(f"{'':34}{'time [s]':>10}{'rhs evals':>11}{'ratio':>8}{'dev all':>11}{'dev plant':>11}{'est/peak':>11}  worst state")
    dl = doc["lrctl"]["deviation_from_reference"]
    label = f"lrctl (compiled {doc['lrctl']['integrator']['method']})"
    print(f"{label:34}{doc['lrctl']['median_s']:10.4f}"
          f"{doc['lrctl']['integrator']['rhs_evaluations']:11d}{1.0:8.1f}"
          f"{dl['all_states']:11.3e}{dl['plant_states']:11.3e}{dl['estimates_relative_to_peak']:11.3e}  {dl['worst_state']}")
    for variant, label in (("compiled", "python-control, compiled rhs"), ("python", "python-control, Python rhs")):
        r = pc[variant]
        d = r["deviation_from_reference"]
        print(f"{label:34}{r['median_s']:10.4f}{r['rhs_evaluations']:11d}{r['ratio']:8.1f}"
              f"{d['all_states']:11.3e}{d['plant_states']:11.3e}{d['estimates_relative_to_peak']:11.3e}  {d['worst_state']}")
    print(f"lrctl plant deviation <= {DEVIATION_MAX:g}: {dl['plant_states']:.2e} "
          f"{'ok' if dl['plant_states'] <= DEVIATION_MAX else 'NOT MET'}")
    for variant, what in (("python", "the loop in Python (what a python-control user writes)"),
                          ("compiled", "lrctl's compiled loop inside python-control (integrators only)")):
        r = pc[variant]["ratio"]
        print(f"ratio >= {RATIO_MIN:g} against {what}: {r:.1f} {'ok' if r >= RATIO_MIN else 'NOT MET'}")
    print("PASS" if doc["passed"] else "FAIL")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs of each (median reported)")
    parser.add_argument("--json", action="store_true", help="print a JSON document instead of text")
    opts = parser.parse_args(argv)
    if opts.repeat < 1:
        parser.error("--repeat must be >= 1")
    doc = run(opts.repeat)
    if opts.json:
        print(json.dumps(doc, indent=2))
    else:
        _print(doc)
    return 0 if doc["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
