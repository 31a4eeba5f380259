#!/usr/bin/env python
"""Study: three carrier observer designs in the same closed loop, in numbers.

The platform half of the loop is lrctl's own compiled output feedback
(:func:`lrctl.closed_loop.ehgo_closed_loop`: EHGO (9) on q1, law (10a)-(10c), saturation,
applied force); only the carrier channel differs:

``paper``
    (9)/(10c)-(10d) as lrctl simulates it: an EHGO driven by ``beta - beta^c-hat`` that
    estimates ``(beta~1, beta~2, varsigma_beta = sigma_beta - beta^c'')``, and
    ``u2 = I_Q (-k3 beta~1^ - k4 beta~2^ - varsigma^)``. The platform estimation error enters
    through ``nu = beta^c - beta^c-hat``: ``eps eta_beta' = A0 eta_beta - (rho/eps^2) nu + ...``.
``beta``
    An EHGO on beta itself, measured by beta: states ``(beta^, beta_dot^, sigma_beta^)``,
    whose lumped term is the genuine, slow ``sigma_beta``; ``beta~`` is formed from the
    estimates afterwards, ``beta~1^ = beta^ - beta^c-hat``, ``beta~2^ = beta_dot^ - beta^c-hat'``,
    and ``u2 = I_Q (beta^c-hat'' - k3 beta~1^ - k4 beta~2^ - sigma_beta^)``, with
    ``beta^c-hat', beta^c-hat''`` differentiated exactly (Taylor jets) along the estimated
    model: measured q1 and beta, estimated platform rate and carrier rate, ``sigma_q^`` held
    constant (``lrctl.closed_loop.StateFeedback`` on the estimates).
``filter``
    lrctl's ``observer.carrier = "filter"`` (:mod:`lrctl.closed_loop`, run by
    ``lrctl.simulate``): a command filter on beta^c-hat, ``beta_f'' = w^2 (beta^c-hat - beta_f)
    - 2 w beta_f'`` (critically damped, bandwidth ``w``); the carrier EHGO is driven by
    ``beta - beta_f``, ``beta_f''`` is fed forward to its model and to u2, and its third
    state estimates the genuine ``sigma_beta``, so ``nu`` reaches the carrier channel only
    through the filter. One row per fixed bandwidth (``--omega``) and per eps-scaled one,
    ``w = c / eps`` (``--ratio``, ``observer.carrier_bandwidth_ratio``).

Cases: the default scenario, and a hover (reference held at the origin, no disturbance)
started with the platform disturbance estimate off by sigma~_q(0) = (0.5, 0.5, 0), where
the paper's design peaks. For each design and eps: tracking errors (max after the settle
time), the peak of each carrier estimate, the peak of u2, and the peak of
``nu = beta^c - beta^c-hat`` (beta^c the state-feedback command at the true state). The
``paper`` rows are checked against ``lrctl.simulate`` (same loop, lrctl's integrator).

Then the scaling argument for the paper's design: in the scaled carrier error
``eps eta_beta' = A0 eta_beta - (rho/eps^2) nu + eps B w``, nu is Lipschitz in the platform
errors, ``|nu| <= L_nu |tau^c-hat - tau^c|``, ``|tau^c-hat - tau^c| <= lambda_max(M) |eta_3| + ...``,
with ``L_nu = sup |d beta^c / d tau| = max(1, 1/L) / inf u1^c`` (the allocation: beta^c is the
angle of the thrust vector ``Pi(alpha) tau``); so the coupling's gain relative to A0 is
``|rho| L_nu lambda_max(M) / (eps^2 ||A0||)``, printed at each eps with inf u1^c proven by
``lrctl.intervals``. Last, the largest eps at which the loop linearized at the hover
equilibrium is still Hurwitz, per design (the one-way cascade platform observer -> carrier
observer does not move the spectrum; the filter's own dynamics do).

With ``--certify W1,W2,..``, last, the filter design's certificate on the default scenario at
each bandwidth (:func:`lrctl.stability.carrier.filter_eps_star` on one tight construction):
the lag ``2 sup |beta^c'| / w`` against the room ``(1 - min split) delta``, and the LMI's and
Khalil's eps* with their reasons (about 100 s per bandwidth).

The ``paper`` and ``filter`` rows are :func:`lrctl.reporting.carrier.design_run`, the
numbers of ``lrctl report``'s carrier section; ``beta`` is this study's own loop, and so is
a second ``paper`` run that checks the harness against lrctl's.

Usage: ``python benchmarks/carrier_designs.py [--eps 0.01,0.005] [--omega 20,60,200]
[--ratio 0.25,0.5,1] [--certify 60,150,400]``. Exit 0 when every run finished and the harness's ``paper`` run
matches lrctl's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from lrctl.closed_loop import FILTER_AT, StateFeedback, ehgo_args, ehgo_closed_loop, initial_state
from lrctl.control import carrier_torque
from lrctl.intervals import CommandSpace, ProofDomain, maximize, centred, thrust
from lrctl.reference import ReferenceTrajectory, disturbance_derivatives
from lrctl.reporting.carrier import PAPER, Design, design_run, design_scenario, hover
from lrctl.stability.bisection import log_bisect
from lrctl.scenario import default_scenario
from lrctl.simulation import lyapunov_weights
from lrctl.stability.carrier import FILTER_SPLITS, filter_constants, filter_eps_star, filter_lag, paper_coupling_ratio
from lrctl.stability.construction import tight_construction
from lrctl.stability.domain import DomainSampler
from lrctl.stability.lyapunov import lyapunov_solution

DESIGNS = ("paper", "beta", "filter")


class EstimatedModel(StateFeedback):
    """The state-feedback command and its derivatives along the *estimated* model:
    ``sigma_q`` replaced by its current estimate, held constant."""

    def __init__(self, scenario):
        super().__init__(scenario, disturbance_known=True)
        self.sigma_hat = np.zeros(3)

    def signals(self, t):
        qd, _ = super().signals(t)
        sig = np.zeros((3, 4))
        sig[0, :3] = self.sigma_hat
        return qd, sig


class Loop:
    """The study's closed loop of ``paper`` or ``beta``: plant (8), platform observer (9),
    carrier (3) (``paper`` is lrctl's loop again, as a check of the harness)."""

    def __init__(self, scenario, design: str):
        self.sc, self.design = scenario, design
        self.args = ehgo_args(scenario)
        self.p = self.args.p
        self.k = self.args.k
        self.rho = self.args.rho
        self.eps = self.args.eps
        self.sat = self.args.sat
        self.terms = self.args.terms
        self.model = EstimatedModel(scenario)
        self.ref = ReferenceTrajectory(scenario.reference)
        self._dx = np.zeros(20)

    def x0(self):
        x = initial_state(self.sc, "ehgo")
        if self.design == "beta":  # (beta^, beta_dot^) start at the measured values
            x[17], x[18], x[19] = x[6], x[7], 0.0
        return x

    def clip(self, v, i):
        return min(max(v, -self.sat[i]), self.sat[i])

    def __call__(self, t, x):
        dx = np.zeros_like(x)
        u1, _, u3, beta_c_hat = ehgo_closed_loop(t, x[:20], self.args, self._dx)
        dx[:17] = self._dx[:17]
        sig_beta = disturbance_derivatives(t, self.terms, 0)[0, 3]
        g1, g2, g3 = self.rho / np.array([self.eps, self.eps**2, self.eps**3])
        I_Q, (k3, k4) = self.p[3], self.k[2:]
        if self.design == "paper":
            u2 = carrier_torque(self.clip(x[17], 9), self.clip(x[18], 10), self.clip(x[19], 11), k3, k4, I_Q)
            y = (x[6] - beta_c_hat) - x[17]
        elif self.design == "beta":
            bc, bc_d, bc_dd = self.command(t, x)
            b1 = self.clip(x[17] - bc, 9)
            b2 = self.clip(x[18] - bc_d, 10)
            u2 = I_Q * (bc_dd - k3 * b1 - k4 * b2 - self.clip(x[19], 11))
            y = x[6] - x[17]
        dx[7] = u2 / I_Q + sig_beta
        dx[17] = x[18] + g1 * y
        dx[18] = u2 / I_Q + x[19] + g2 * y
        dx[19] = g3 * y
        self.last = (u1, u2, u3, beta_c_hat)
        return dx

    def command(self, t, x):
        """``beta^c-hat`` and its first two derivatives along the estimated model."""
        qd = self.ref(t)
        q2_hat = np.array([self.clip(x[11 + j], 3 + j) for j in range(3)]) + qd[1]
        self.model.sigma_hat = np.array([self.clip(x[14 + j], 6 + j) for j in range(3)])
        X = np.concatenate([x[0:3], q2_hat, [x[6], x[18]]])
        _, _, bc, bc_d, bc_dd = self.model.carrier_command(t, X)
        return bc, bc_d, bc_dd


def run(scenario, design, carrier):
    """One run's numbers (tracking after the settle time, peaks of u2, of the carrier
    estimates and of nu): ``beta`` by this study's loop, the others by
    :func:`lrctl.reporting.carrier.design_run` (``lrctl.simulate``) of ``carrier`` (a
    :class:`lrctl.reporting.carrier.Design`)."""
    if design == "beta":
        return study_run(scenario, design)
    start = time.perf_counter()
    r = design_run(scenario, carrier, "benchmark")
    wall = time.perf_counter() - start
    if r.errors is None:
        return {"design": design, "ok": False, "message": r.run.message, "wall_s": wall}
    e = r.errors
    return {"design": design, "ok": True, "wall_s": wall, "t": r.run.t, "x": r.run.states[:, 0],
            "err_after": np.array([e["x"], e["y"], e["alpha"]]), "beta_err_after": e["beta"],
            "u2_peak": r.u2_peak, "est_peak": np.array(r.estimate_peaks), "nu_peak": r.nu_peak}


def study_run(scenario, design):
    """:func:`run` of this study's own loop (:class:`Loop`: ``beta``, or ``paper`` as the
    harness check)."""
    loop = Loop(scenario, design)
    t_final = scenario.simulation.t_final
    t_out = np.arange(0.0, t_final + 1e-12, 0.002)
    start = time.perf_counter()
    sol = solve_ivp(loop, (0.0, t_final), loop.x0(), method="LSODA", t_eval=t_out,
                    rtol=1e-7, atol=1e-9, max_step=0.01)
    wall = time.perf_counter() - start
    if not sol.success:
        return {"design": design, "ok": False, "message": sol.message, "wall_s": wall}
    X = sol.y
    qd = loop.ref(sol.t)
    truth = StateFeedback(scenario, disturbance_known=True)
    u = np.array([(loop(ti, X[:, i]), loop.last)[1] for i, ti in enumerate(sol.t)])
    _, _, bc_true, _, _ = truth.carrier_command(sol.t, X[:8])
    after = sol.t >= scenario.simulation.settle_time
    err = np.abs(X[0:3].T - qd[:, 0, :])
    return {
        "design": design, "ok": True, "wall_s": wall, "t": sol.t, "x": X[0], "X": X[:8],
        "err_after": err[after].max(axis=0),
        "u2_peak": float(np.max(np.abs(u[:, 1]))),
        "est_peak": np.max(np.abs(X[17:20]), axis=1),
        "nu_peak": float(np.max(np.abs(bc_true - u[:, 3]))),
        "beta_err_after": float(np.max(np.abs(X[6] - bc_true)[after])),
    }


def coupling_ratio(scenario, eps, u1_inf):
    """``|rho| L_nu lambda_max(M) / (eps^2 ||A0||)`` at ``eps``: the coupling of nu into the
    carrier observer's scaled error against its own A0 (module docstring), as ``lrctl verify``
    reports it (:func:`lrctl.stability.carrier.paper_coupling_ratio`)."""
    return paper_coupling_ratio(scenario.with_(eps=eps), u1_inf)


def hover_spectrum(scenario, design, carrier, eps) -> float:
    """Largest real part of the eigenvalues of the loop linearized at the hover equilibrium
    (central differences of the right-hand side; ``scenario`` must be :func:`hover`-like)."""
    sc = scenario.with_(eps=eps)
    if design == "filter":
        args = ehgo_args(design_scenario(sc, carrier))  # an eps-scaled filter at omega = c / eps

        def loop(t, x):
            dx = np.zeros_like(x)
            ehgo_closed_loop(t, x, args, dx)
            return dx
        n = FILTER_AT + 2
    else:
        loop, n = Loop(sc, design), 20
    x, h = np.zeros(n), 1e-7
    J = np.zeros((n, n))
    for i in range(n):
        d = np.zeros(n)
        d[i] = h
        J[:, i] = (loop(1e3, x + d) - loop(1e3, x - d)) / (2.0 * h)
    return float(np.max(np.linalg.eigvals(J).real))


def hover_threshold(scenario, design, carrier, grid=(0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8)):
    """Largest eps (bisected) below which the linearization at hover is Hurwitz; None if not
    at ``grid[0]``, ``grid[-1]`` if at every point of the grid."""
    lo = None
    for eps in grid:
        if hover_spectrum(scenario, design, carrier, eps) < 0:
            lo = eps
            continue
        if lo is None:
            return None
        return log_bisect(lambda e: hover_spectrum(scenario, design, carrier, e) < 0, lo, eps,
                          rtol=1e-7).lo
    return lo


def certify(scenario, omegas) -> None:
    """Print the filter design's certificate at each bandwidth (module docstring)."""
    P_e = lyapunov_solution(scenario.gains.platform_matrix(), name="A_e")
    P_beta = lyapunov_solution(scenario.gains.carrier_matrix(), name="A_beta")
    construction = tight_construction(scenario, P_e, P_beta, DomainSampler(scenario, P_e.P).grid)
    room = (1.0 - min(FILTER_SPLITS)) * construction.omega.delta
    print(f"\nthe filter design's certificate on {scenario.name} (room for the lag: {room:.4g} rad):")
    for w in omegas:
        sc = design_scenario(scenario, Design(omega=w))
        consts = filter_constants(sc, construction)
        start = time.perf_counter()
        result = filter_eps_star(sc, construction, P_beta.P)
        print(f"  w = {w:g} rad/s: lag 2 sup|beta^c'|/w = {filter_lag(consts.rate_sampled, w):.4g} rad "
              f"(sup |beta^c'| = {consts.rate_sampled:.4g} rad/s sampled, {consts.rate_sup:.4g} "
              f"{consts.rate_method}); eps*_LMI = {result.lmi.eps_star:.4g} "
              f"({result.lmi.reason}); eps*_Khalil = {result.khalil.eps_star:.4g} ({result.khalil.message}); "
              f"{time.perf_counter() - start:.0f} s")


def row_name(design: str, carrier) -> str:
    """``paper``, ``beta``, ``filter 60`` (fixed w) or ``filter 0.5/e`` (w = 0.5 / eps)."""
    if design != "filter":
        return design
    return f"filter {carrier.omega:g}" if carrier.ratio is None else f"filter {carrier.ratio:g}/e"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--eps", default="0.01,0.005", help="comma-separated eps values [s]")
    parser.add_argument("--omega", default="20,60,200", help="comma-separated command filter bandwidths [rad/s]")
    parser.add_argument("--ratio", default="0.25,0.5,1", help="comma-separated eps-scaled filter ratios c (w = c / eps)")
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--certify", default="", help="comma-separated bandwidths [rad/s] to certify the filter design at")
    args = parser.parse_args()
    eps_values = [float(e) for e in args.eps.split(",")]
    omegas = [float(w) for w in args.omega.split(",")]
    runs = ([("paper", PAPER), ("beta", None)] + [("filter", Design(omega=w)) for w in omegas]
            + [("filter", Design(ratio=float(c))) for c in args.ratio.split(",") if c])
    base = default_scenario()
    ok = True

    # inf u1^c on the reference (e = 0), proven: the scale of the coupling's Lipschitz constant.
    P_e, _ = lyapunov_weights(base.gains)
    space = CommandSpace(base, ProofDomain(P_e, 0.0, base.certificate.delta))
    u1_inf = -maximize(lambda x: centred(lambda y: -thrust(space, y), x), space.lo, space.hi,
                       collapsible=space.collapsible, scale=space.scale(), rtol=1e-3).upper

    header = (f"{'case':7s} {'eps':>7s} {'design':13s} {'max|x-xd|':>10s} {'max|y-yd|':>10s} "
              f"{'max|a-ad|':>10s} {'max|b-bc|':>10s} {'peak u2':>9s} {'peak est1':>10s} "
              f"{'peak est2':>10s} {'peak est3':>10s} {'peak nu':>8s} {'wall s':>7s}")
    for case, make in (("default", lambda s: s), ("hover", hover)):
        print(f"\n{case}: errors are max after t = {base.simulation.settle_time} s; est = the carrier observer's 3 states"
              f" (paper: beta~1^, beta~2^, varsigma^; filter: (beta - beta_f)^, its rate, sigma_beta^;"
              f" beta: beta^, beta_dot^, sigma_beta^)")
        print(header)
        for eps in eps_values:
            sc = make(base).with_(eps=eps, t_final=args.t_final)
            for design, carrier in runs:
                r = run(sc, design, carrier)
                name = row_name(design, carrier)
                if not r["ok"]:
                    print(f"{case:7s} {eps:7.4g} {name:13s} FAILED: {r['message']}")
                    ok = False
                    continue
                e, est = r["err_after"], r["est_peak"]
                print(f"{case:7s} {eps:7.4g} {name:13s} {e[0]:10.3e} {e[1]:10.3e} {e[2]:10.3e} "
                      f"{r['beta_err_after']:10.3e} {r['u2_peak']:9.3g} {est[0]:10.3g} {est[1]:10.3g} "
                      f"{est[2]:10.3g} {r['nu_peak']:8.3g} {r['wall_s']:7.1f}")
                if design == "paper":
                    own = study_run(sc, "paper")
                    gap = float(np.max(np.abs(np.interp(own["t"], r["t"], r["x"]) - own["x"])))
                    ok &= own["ok"] and gap < 1e-4
                    print(f"{'':7s} {'':7s} (this study's harness, same loop: max |x - x_lrctl| = {gap:.1e})")
    print(f"\nscaling of the paper's coupling (inf u1^c on e = 0 proven by lrctl.intervals: {u1_inf:.4g} N):")
    for eps in sorted(set(eps_values + [0.02, 0.01, 0.005, 0.0025])):
        print(f"  eps = {eps:<7g} |rho| L_nu lambda_max(M) / (eps^2 ||A0||) = {coupling_ratio(base, eps, u1_inf):10.4g}")
    print("\nlinearization at the hover equilibrium (default plant and gains): Hurwitz for eps below")
    for design, carrier in runs:
        grid = (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8)
        eps = hover_threshold(hover(base), design, carrier, grid)
        text = "not even at 0.01" if eps is None else (f">= {eps:g} (the whole grid)" if eps == grid[-1] else f"{eps:.4g}")
        print(f"  {row_name(design, carrier):13s} {text}")
    if args.certify:
        certify(base, [float(w) for w in args.certify.split(",")])
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
