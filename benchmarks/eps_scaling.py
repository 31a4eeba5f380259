"""How the cost of the ehgo simulation grows as eps -> 0: lrctl against SUNDIALS and LSODA.

For eps in {1e-2, 3e-3, 1e-3, 3e-4, 1e-4} on the default scenario (10 s, the scenario's
tolerances), integration only (compilation and cache loading excluded):

* lrctl: :func:`lrctl.simulate` (compiled Radau IIA on the integrated state, the platform
  chains of the observer in scaled error coordinates, per-state absolute tolerances in the
  observer's scale, ``Simulation.simulate_s``), the best of a few runs;
* SUNDIALS CVODE (scikit-sundae, BDF, dense linear solver): the stiff solver a user would
  pick, on the same compiled right-hand side (``ehgo_integrated_loop``) called from
  Python, in the same coordinates, with the same rtol and the same per-state atol;
* scipy's LSODA (``solve_ivp``), likewise.

Each is compared with a tight reference: lrctl's compiled Dormand-Prince (an explicit
method, so no Newton iteration is shared with the solver under test) at rtol 1e-10 and
atol 1e-12 (in the observer's scale) where it costs under a minute (eps >= 3e-4), and a
Radau run at rtol 1e-10 below (the methods are then also compared with each other). The
deviations printed are the largest over the output samples, in the raw estimates: plant
states absolute, estimates relative to each estimate's peak.

``--raw`` runs lrctl on the raw estimates instead (the loop before the scaled
coordinates, ``ehgo_closed_loop``, with the same tolerances mapped to them), for the
before/after table.

The peers pay for a Python call per evaluation (about 5 us here); lrctl's solver is
compiled with the loop. That is the comparison a user faces (the loop exists in lrctl
only as a numba function), but it is not a comparison of the methods alone, which is
why the evaluation counts are printed too. A peer that runs past ``--peer-budget``
seconds is stopped and reported as such.

Exits 0 only if lrctl meets the targets of issue 14: eps = 1e-4 under 3 s, eps = 1e-3
under 0.05 s, plant deviation <= 1e-4 at every eps, and at eps = 1e-2 no more
evaluations than the Radau port used before (12 281).

    python benchmarks/eps_scaling.py [--no-peers] [--peer-budget S] [--raw]
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from typing import NamedTuple

import numpy as np

EPS = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4)
#: rhs evaluations of the Radau port at eps = 1e-2 before issue 14 (README, issue 2).
EVALS_BEFORE_AT_1E_2 = 12_281
TARGETS_S = {1e-4: 3.0, 1e-3: 0.05}
PLANT_DEVIATION_MAX = 1e-4


class OverBudget(Exception):
    """A peer solver ran past its time budget at this eps (its row reads 'stopped')."""


def _peer_rhs(args, deadline):
    from lrctl.closed_loop import ehgo_integrated_loop

    calls = [0]

    def rhs(t, x, dx):
        calls[0] += 1
        if calls[0] % 1000 == 0 and time.perf_counter() > deadline:
            raise OverBudget
        ehgo_integrated_loop(t, x, args, dx)

    return rhs, calls


def run_cvode(sc, args, x0, t_out, atol, budget):
    from sksundae.cvode import CVODE

    rhs, calls = _peer_rhs(args, time.perf_counter() + budget)
    solver = CVODE(lambda t, y, yp: rhs(t, y, yp), method="BDF", linsolver="dense",
                   rtol=sc.simulation.rtol, atol=atol, max_step=0.05, max_num_steps=10**8)
    start = time.perf_counter()
    try:
        sol = solver.solve(t_out, x0)
    except OverBudget:
        return None, time.perf_counter() - start, calls[0]
    elapsed = time.perf_counter() - start
    return (sol.y if sol.success else None), elapsed, calls[0]


def run_lsoda(sc, args, x0, t_out, atol, budget):
    from scipy.integrate import solve_ivp

    rhs, calls = _peer_rhs(args, time.perf_counter() + budget)

    def fun(t, x):
        dx = np.empty(x.size)
        rhs(t, x, dx)
        return dx

    start = time.perf_counter()
    try:
        sol = solve_ivp(fun, (t_out[0], t_out[-1]), x0, method="LSODA", t_eval=t_out,
                        rtol=sc.simulation.rtol, atol=atol, max_step=0.05)
    except OverBudget:
        return None, time.perf_counter() - start, calls[0]
    elapsed = time.perf_counter() - start
    return (sol.y.T if sol.success else None), elapsed, calls[0]


def raw_args_class():
    """A NamedTuple class with the fields of ``EhgoArgs``, registered with the ehgo loop on
    the raw estimates (``ehgo_closed_loop``), as integrated before the scaled coordinates:
    the same arrays, another model for the integrator."""
    from lrctl.jit import njit

    from lrctl import integrator
    from lrctl.closed_loop import BETA_INDEX, EhgoArgs, domain_code, ehgo_closed_loop

    raw_args = collections.namedtuple("RawArgs", EhgoArgs._fields)

    @njit
    def raw_rhs(t, x, args, dx):
        return domain_code(x[BETA_INDEX], ehgo_closed_loop(t, x, args, dx)[0])

    integrator.register_model(raw_args, raw_rhs)
    return raw_args


def raw_run(sc):
    """A :class:`Run` of lrctl's Radau on the raw estimates, with the same tolerances on them."""
    from lrctl.jit import njit

    from lrctl import integrator, simulation
    from lrctl.closed_loop import ESTIMATE_LEVELS, absolute_tolerances, ehgo_args, initial_state
    from lrctl.radau5 import radau5
    from lrctl.tableau import RADAU5

    if not hasattr(raw_run, "solver"):
        raw_run.args_class, raw_run.solver = raw_args_class(), njit(radau5)
    eps, atol = sc.observer.eps, sc.simulation.atol
    tol = absolute_tolerances(sc, "ehgo")  # the integrated state's; on the raw estimates:
    tol[8:20] = [atol / eps ** (k - 1) for k in ESTIMATE_LEVELS]
    t_out = simulation.output_times(sc)
    sol = integrator.integrate(raw_run.solver, raw_run.args_class(*ehgo_args(sc)), initial_state(sc, "ehgo"), t_out,
                               rtol=sc.simulation.rtol, atol=tol, max_step=simulation.MAX_STEP,
                               max_steps=simulation.MAX_STEPS, tableau=RADAU5)
    return Run(sol.status == integrator.STATUS_OK, sol.status, "radau5 (raw)", sol.elapsed_s, sol.counts,
               sol.x[:, :8], sol.x[:, 8:20])


class Run(NamedTuple):
    """The parts of a run the table reads (a :class:`lrctl.Simulation` has them too)."""

    ok: bool
    message: object
    integrator: str
    simulate_s: float
    counts: dict
    states: np.ndarray
    estimates: np.ndarray


def reference(sc, args, x0, t_out, atol):
    """``(name, samples)`` of the tight reference at this eps (see the module docstring)."""
    from lrctl.jit import njit

    from lrctl import integrator, simulation
    from lrctl.closed_loop import raw_state
    from lrctl.dopri5 import dopri5
    from lrctl.tableau import DOPRI5, RADAU5

    tight = atol * (1e-12 / sc.simulation.atol)
    if sc.observer.eps >= 3e-4:
        name, solver, tableau, rtol = "DOPRI5 rtol 1e-10", njit(dopri5), DOPRI5, 1e-10
    else:
        name, solver, tableau, rtol = "Radau rtol 1e-10", simulation._ehgo_radau5, RADAU5, 1e-10
    sol = integrator.integrate(solver, args, x0, t_out, rtol=rtol, atol=tight, max_step=simulation.MAX_STEP,
                               max_steps=simulation.MAX_STEPS, tableau=tableau)
    assert sol.status == integrator.STATUS_OK, sol.status
    return name, raw_state(sc, sol.x, t_out)


def deviations(x, ref):
    """(plant max abs, estimates max relative to each one's peak)."""
    if x is None:
        return np.nan, np.nan
    plant = np.abs(x[:, :8] - ref[:, :8]).max()
    peak = np.maximum(np.abs(ref[:, 8:]).max(axis=0), 1e-300)
    return plant, (np.abs(x[:, 8:] - ref[:, 8:]).max(axis=0) / peak).max()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--no-peers", dest="peers", action="store_false", help="lrctl and the reference only")
    parser.add_argument("--peer-budget", type=float, default=60.0, metavar="S",
                        help="stop a peer after S seconds (default 60)")
    parser.add_argument("--raw", action="store_true", help="lrctl on the raw estimates (the loop before)")
    opts = parser.parse_args(argv)

    import lrctl
    from lrctl.closed_loop import absolute_tolerances, ehgo_args, initial_state, integrated_state, raw_state
    from lrctl.simulation import output_times

    base = lrctl.default_scenario()
    rows, failures = [], []
    print(f"default scenario, t_final {base.simulation.t_final:g} s, rtol {base.simulation.rtol:g}, "
          f"atol {base.simulation.atol:g} (estimates of level k: atol / eps^(k-1))")
    header = f"{'eps':>7} {'solver':<22}{'time [s]':>10}{'evals':>10}{'plant dev':>11}{'est dev/peak':>14}"
    print(header)
    for eps in EPS:
        sc = base.with_(eps=eps)
        t_out = output_times(sc)
        args, x0 = ehgo_args(sc), integrated_state(sc, initial_state(sc, "ehgo"))
        atol = absolute_tolerances(sc, "ehgo")
        runs = [lrctl.simulate(sc) for _ in range(3 if eps >= 1e-3 else 1)] if not opts.raw else [raw_run(sc)]
        best = min(runs, key=lambda r: r.simulate_s)
        assert best.ok, best.message
        ref_name, ref = reference(sc, args, x0, t_out, atol)
        x = np.column_stack([best.states, best.estimates])
        plant, est = deviations(x, ref)
        results = [(f"lrctl {best.integrator}", best.simulate_s, best.counts["rhs_evaluations"], plant, est)]
        if opts.peers:
            for name, run in (("CVODE BDF (sksundae)", run_cvode), ("scipy LSODA", run_lsoda)):
                try:
                    xp, elapsed, calls = run(sc, args, x0, t_out, atol, opts.peer_budget)
                except ImportError as err:
                    print(f"{eps:7.0e} {name:<22} not installed ({err.name})")
                    continue
                label = name if xp is not None else f"{name} [stopped]"
                results.append((label, elapsed, calls, *deviations(None if xp is None else raw_state(sc, xp, t_out), ref)))
        for name, elapsed, calls, d_plant, d_est in results:
            print(f"{eps:7.0e} {name:<22}{elapsed:>10.4f}{calls:>10d}{d_plant:>11.2e}{d_est:>14.2e}")
        print(f"{'':7} {'(reference: ' + ref_name + ')'}")
        rows.append((eps, best, plant))
        if eps in TARGETS_S and best.simulate_s >= TARGETS_S[eps]:
            failures.append(f"eps = {eps:g}: {best.simulate_s:.3f} s >= {TARGETS_S[eps]:g} s")
        if not plant <= PLANT_DEVIATION_MAX:
            failures.append(f"eps = {eps:g}: plant deviation {plant:.2e} > {PLANT_DEVIATION_MAX:g}")
        if eps == 1e-2 and best.counts["rhs_evaluations"] > EVALS_BEFORE_AT_1E_2:
            failures.append(f"eps = 1e-2: {best.counts['rhs_evaluations']} evaluations > {EVALS_BEFORE_AT_1E_2} before")
        sys.stdout.flush()
    cost = {eps: best.counts["rhs_evaluations"] for eps, best, _ in rows}
    print("lrctl evaluations relative to eps = 1e-2: "
          + ", ".join(f"{eps:g}: {cost[eps] / cost[EPS[0]]:.1f}x" for eps in EPS))
    for failure in failures:
        print(f"MISSED: {failure}")
    print("PASS" if not failures else "FAIL")
    return 0 if not failures else 1


if __name__ == "__main__":
    raise SystemExit(main())
