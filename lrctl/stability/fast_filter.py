"""The command filter at the observer's speed: ``observer.carrier = "filter"`` with
``carrier_bandwidth_ratio = c``, ``w = c / eps`` (:mod:`lrctl.closed_loop`), in the certificate.

With ``w = c / eps`` the filter belongs to the fast subsystem. In ``zeta = (z1, eps z2)``
(``z1 = beta_f - beta^c``, ``z2 = beta_f'``)::

    eps zeta1' = zeta2 - eps beta^c'
    eps zeta2' = -c^2 zeta1 - 2 c zeta2 - c^2 nu

so ``zeta`` joins eta with ``A_zeta = [[0, 1], [-c^2, -2c]]``, independent of eps
(:func:`fast_filter_system`). The couplings:

- ``-c^2 nu``, ``|nu| <= nu_gain |Pi (tau^c-hat - tau^c)|``, is a coupling *inside* the fast
  subsystem at its own rate (a ``fast_rate`` term of :mod:`lrctl.stability.singular`): a
  one-way cascade platform observer -> filter with eps-independent gains
  ``c^2 nu_gain ||Pi M|| (k1 eps^2, k2 eps, 1)`` on the platform's eta components
  (and the Coriolis part; ``||Pi M||`` of
  :func:`~lrctl.stability.carrier_constants.steering_gain`). Unlike the paper's ``rho nu /
  eps^2`` it does not grow as eps shrinks. ``nu_gain = (arcsin r / r) / inf u1^c`` with ``r =
  A / inf u1^c`` is taken at the bound ``A`` on ``|Pi (tau^c-hat - tau^c)|`` that the
  platform errors' a-priori bound below allows (:func:`steered_error_bound`), not at the one
  the saturation levels allow (there ``r >= 1`` and the factor is pi): the bound holds
  along the loop for every eps in ``(0, eps_bar]`` and grows with eps_bar, as the terms'
  gains must. ``inf u1^c`` is the tight floor of :func:`lrctl.intervals.proven_thrust_floor`;
- ``-eps beta^c'`` is an ordinary slow-to-fast input: ``beta^c'_sf`` (constant bound) and
  ``(d beta^c / d q2)(q2' - q2'_sf)`` (the rate terms, as for the fixed filter of
  :mod:`lrctl.stability.carrier`);
- the platform sees ``ell |zeta1|`` (fast to slow, as ``eta3`` does);
- the lag: ``z1 = O(eps)`` in steady state (``zeta1 = -2 eps beta^c' / c - nu``), so it
  vanishes with eps instead of binding (the fixed-bandwidth filter's
  ``2 sup |beta^c'| / w``).

Omega: Omega_e and ``Omega_b = {b^T P_beta b <= delta_b^2 / (P_beta^-1)_11}`` in the LMI,
``b = (beta - beta_f, beta_dot - beta_f')``; and ``|zeta1| <= delta -
delta_b`` (so that ``|beta - beta^c| <= delta``, where the domain's constants hold) by a
bound along the loop, :func:`filter_lag_bound`, not by V: the platform observer's error is
driven by ``sigma'`` and its own Coriolis mismatch only (not by x, nor by zeta), so it has an
a-priori bound ``|eta_{j,k}(t)| <= sup_s |e_k^T e^{A0 s} eta_j(0)| + eps_bar (L1_{k,3} b_j +
L1_{k,2} coriolis |eta_alpha,2|)`` (``L1_{k,m} = int |e_k^T e^{A0 s} e_m| ds``, alpha first),
and the filter is linear: ``zeta1`` from ``-beta^c'`` has the nonnegative impulse response
``(1 + w t) e^{-w t}`` (L1 norm ``2/w = 2 eps/c``), from ``-nu`` ``w^2 t e^{-w t}`` (L1 norm 1),
and from ``zeta(0) = (beta(0) - beta^c(0), 0)`` (the filter starts at rest on the measured
attitude) at most ``|zeta1(0)|``. So ``|zeta1(t)| <= |zeta1(0)| + (2 eps_bar / c) sup |beta^c'|
+ sup |nu|`` with ``sup |beta^c'|`` and ``sup |nu|`` from the terms' gains at those eta bounds;
the bound grows with eps_bar, and eps* is capped where it reaches ``delta - delta_b``
(posing ``|zeta1| <= delta - delta_b`` as a level of ``eta^T P_f eta`` instead needs ``P_f =
O(1)`` and an O(1) ultimate bound from the fast inputs: measured on the default scenario,
``rho`` about 6000 at eps = 1e-3). An initial estimation error that peaks is not covered
(the impulse bound takes the fast part to be ``A_f`` alone): the search says so.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from ..scenario import CHANNELS, Scenario
from .bisection import log_bisect
from .carrier import ACCELERATION_TERMS, N_SLOW_PAPER, PAPER_CARRIER_TERMS, filter_initial, nu_terms
from .carrier_constants import FilterConstants, angle_lipschitz, filter_constants
from .construction import Construction
from .plant_eps import (E2_ROWS, EPS_HI, LMI_TOL, PlantEpsStar, comparison_system, constant_inputs,
                        domain_factors, eta_index, excluded_terms)
from .singular import (ConstantBound, InitialCondition, LMICertificate, NormBound, SingularSystem,
                       khalil_eps_star, lmi_eps_star)
from .tight import impulse_response, l1_of_response

__all__ = ["FAST_FILTER_SPLITS", "QUADRATURE_PAD", "FilterLagBound", "fast_filter_eps_star", "fast_filter_system",
           "filter_lag_bound", "platform_error_bounds", "steered_error_bound"]

#: Fractions of delta given to ``|beta - beta_f|`` (the rest to ``|beta_f - beta^c|``, which
#: the lag bound needs most of). Each split is a full search (about 13 s of CPU on the default), so one
#: is tried, and one more only when its lag bound leaves most of the room unused
#: (:func:`_unused_room_split`): on the default scenario at c = 2 (proven sup |beta^c'| 15.5,
#: before the filter's constants were tightened) the split 0.0625 certified 3.27e-3, 0.125
#: 3.36e-3 and 0.25 3.05e-3, the LMI binding at each; at c = 10 today 0.125 and 0.25 certify
#: 9.60e-3 and 9.62e-3 (before the tighter ell).
FAST_FILTER_SPLITS = (0.125,)


def _padded(M: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """``M`` in the top-left corner of a rows x cols zero matrix."""
    out = np.zeros((rows, cols))
    out[:M.shape[0], :M.shape[1]] = M
    return out


def fast_filter_system(scenario: Scenario, construction: Construction, P_beta: np.ndarray,
                       consts: FilterConstants, ratio: float, split: float) -> SingularSystem:
    """The comparison system of the filter at ``w = ratio / eps`` (module docstring), with
    ``delta_b = split delta``: slow ``(s e, b)`` (8), fast ``(eta, zeta)`` (14)."""
    plant, om = construction.plant, construction.omega
    # ell of e_beta (on b1 and on zeta1) at the filter constants' tighter sup u1^c
    b = dataclasses.replace(plant.bounds, lipschitz=consts.lipschitz)
    s, c = plant.weight, float(ratio)
    delta_b = split * om.delta
    c_b = delta_b**2 / float(np.linalg.inv(P_beta)[0, 0])
    base = comparison_system(scenario, b, weight=s)
    n, N = base.n, base.N + 2
    z1, z2 = base.N, base.N + 1
    A_f = _padded(base.A_f, N, N)
    A_f[z1, z2], A_f[z2, z1], A_f[z2, z2] = 1.0, -c * c, -2.0 * c
    zeta1_row, zeta2_row = np.eye(N)[:, [z1]], np.eye(N)[:, [z2]]
    e2_in = s * np.eye(n)[:, list(E2_ROWS)]

    def on_eta(t: NormBound) -> NormBound:
        """A term of the 8 + 12 system on the 8 + 14 one (zeta appended to eta)."""
        G = t.input_matrix if t.enters == "slow" else _padded(t.input_matrix, N, t.input_matrix.shape[1])
        S = t.selector if t.acts_on == "x" else _padded(t.selector, t.selector.shape[0], N)
        return dataclasses.replace(t, input_matrix=G, selector=S)

    def nu_gain(eps_bar: float, base_terms) -> tuple[float, float]:
        """``(|nu| / |Pi (tau^c-hat - tau^c)|, its bound)``: the angle's Lipschitz constant at
        the steered force error the platform errors' a-priori bound allows (nondecreasing in
        eps_bar), not at the one the saturation levels allow (``consts.nu_gain``), when
        smaller."""
        coriolis = next(t.gain for t in base_terms if t.label == "observer_model")
        eta = platform_error_bounds(base.A_f[:3, :3], sigma_bounds, platform_eta0, coriolis, eps_bar)
        force = steered_error_bound(b, consts.steering, eta, eps_bar)
        return min(consts.nu_gain, angle_lipschitz(consts.u1_inf, force)), force

    def terms(eps_bar: float):
        base_terms = base.terms_at(eps_bar)
        paper = [on_eta(t) for t in base_terms]
        out = list(paper)
        gain, force = nu_gain(eps_bar, base_terms)
        nu = c * c * gain
        how = (f"eps zeta2' gets -c^2 nu, c = {c:g}, |nu| <= {gain:.6g} |Pi (tau^c-hat - tau^c)| (angle "
               f"of the allocation at the steered force error {force:.4g} N of the platform errors' "
               f"a-priori bound, inf u1^c {consts.u1_method})")
        out.append(NormBound(
            "e_beta_filter", "slow", e2_in, "eta", zeta1_row.T, b.lipschitz,
            "|e_beta| <= ell |beta - beta^c| <= ell |b1| + ell |zeta1|, zeta1 = beta_f - beta^c",
            "analytic"))
        out += [NormBound(
            f"rate_{t.label}", "fast", zeta1_row, t.acts_on, t.selector, consts.rate_gain * t.gain,
            f"eps zeta1' gets -eps (d beta^c/d q2)(q2' - q2'_sf), |d beta^c/d q2| <= "
            f"{consts.rate_gain:.6g} (inf u1^c {consts.u1_method}) times [{t.formula}]",
            "sampled" if "sampled" in (t.method, consts.u1_method) else "analytic")
            for t in paper if t.label.startswith(ACCELERATION_TERMS)]
        return out + nu_terms("fast_rate", zeta2_row, N, nu, b, consts.steering, eps_bar, how, consts.u1_method)

    sigma_inputs = tuple(dataclasses.replace(cb, input_matrix=_padded(cb.input_matrix, N, 1))
                         for cb in constant_inputs(scenario, 0.0)[:len(CHANNELS)])
    sigma_bounds = {cb.label: cb.bound for cb in sigma_inputs}
    platform = [eta_index(ch, k) for ch in range(3) for k in range(3)]
    inputs = sigma_inputs + (ConstantBound(
        "b0_command_rate", "fast", zeta1_row, consts.rate_sup,
        f"eps zeta1' gets -eps beta^c'_sf: sup |beta^c'| = {consts.rate_sup:.6g} along the "
        f"state-feedback field on the domain ({consts.rate_text()})", consts.rate_method),)
    _, paper_initial = filter_initial(scenario, s)
    zeta0 = paper_initial.x0[N_SLOW_PAPER:]       # (beta_f - beta^c, beta_f') at t = 0
    if zeta0[1] != 0.0:
        raise ValueError("the fast filter's zeta2(0) = eps beta_f'(0) must be 0 (the filter starts at rest)")
    eta0 = tuple(np.concatenate([v, [zeta0[0] if k == 0 else 0.0, 0.0]])
                 for k, v in enumerate(paper_initial.eta0))
    platform_eta0 = tuple(v[platform] for v in paper_initial.eta0)
    labels = paper_initial.labels + (("zeta1 (beta_f - beta^c)", "zeta2 (eps beta_f')")
                                     if paper_initial.labels else ())
    initial = InitialCondition(x0=paper_initial.x0[:N_SLOW_PAPER], eta0=eta0, labels=labels)
    domain = domain_factors(om.rule.P, om.c_e, P_beta, c_b, s)
    return SingularSystem(A_x=base.A_x, A_f=A_f, terms=terms,
                          name=f"plant with the command filter at w = {c:g}/eps",
                          constant_inputs=inputs, domain=domain, initial=initial)


@dataclass(frozen=True)
class FilterLagBound:
    """``|zeta1(t)| = |beta_f - beta^c| <= total`` along the loop for every eps in ``(0, eps_bar]``
    while x stays in Omega (module docstring, :func:`filter_lag_bound`).

    Attributes
    ----------
    eps_bar, ratio : float
    initial : float
        ``|zeta1(0)| = |beta(0) - beta^c(0)|``.
    lag : float
        ``(2 eps_bar / c) sup |beta^c'|``.
    nu : float
        ``sup |nu|`` from the platform observer's a-priori error bound.
    room : float
        ``delta - delta_b``.
    eta : ndarray (9,)
        The a-priori bounds on ``|eta|`` of the platform channels (x, y, alpha; three each).
    """

    eps_bar: float
    ratio: float
    initial: float
    lag: float
    nu: float
    room: float
    eta: np.ndarray

    @property
    def total(self) -> float:
        return self.initial + self.lag + self.nu

    @property
    def holds(self) -> bool:
        return self.total <= self.room


#: Terms that enter the platform observer's error equations (rows of eta of x, y, alpha).
_PLATFORM_FAST_TERMS = ("observer_model",)


def _abs_norm(selector: np.ndarray, bounds: np.ndarray) -> float:
    """A bound on ``|S v|`` for ``|v_i| <= bounds_i``: ``|| |S| bounds ||`` (inf where an
    unbounded entry is reached)."""
    A = np.abs(selector)
    return float(np.linalg.norm([sum(a * b for a, b in zip(row, bounds) if a > 0.0) for row in A]))


#: Relative pad on a sampled L1 norm or peak of an impulse response (4001 samples over 40
#: time constants, :func:`~lrctl.stability.tight.impulse_response`): the trapezoid's O(dt^2)
#: error, measured 2.8e-6 on the default observer's responses whose exact L1 is known (and
#: a simulation reached one of those bounds to 1e-8, tests/test_fast_filter.py).
QUADRATURE_PAD = 1e-3


def _l1_norms(A0: np.ndarray, times: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``L1[k, m] = int |e_k^T e^{A0 s} e_m| ds``: exactly ``|(A0^-1)_km|`` for a response of
    one sign on the samples (its integral is ``-(A0^-1)_km``; between samples of one sign a
    response of the form polynomial times exponential keeps it), else the trapezoid padded
    by :data:`QUADRATURE_PAD`."""
    exact = np.abs(np.linalg.inv(A0))
    out = np.empty((3, 3))
    for k in range(3):
        for m in range(3):
            h = X[:, k, m]
            if np.all(h >= 0.0) or np.all(h <= 0.0):
                out[k, m] = exact[k, m]
            else:
                out[k, m] = (1.0 + QUADRATURE_PAD) * float(
                    l1_of_response(times, X[:, :, [m]], np.eye(3)[[k]], per_row=False)[0])
    return out


@functools.lru_cache(maxsize=8)
def _responses(A0: bytes) -> tuple:
    """``(times, X, L1)`` of the 3 x 3 observer matrix ``A0`` (its bytes): the impulse
    responses and :func:`_l1_norms`, the same at every eps_bar, so computed once (a search
    asks for the bounds about 50 times)."""
    A = np.frombuffer(A0, dtype=float).reshape(3, 3)
    times, X = impulse_response(A, np.eye(3))
    times.flags.writeable = X.flags.writeable = False
    L1 = _l1_norms(A, times, X)
    L1.flags.writeable = False
    return times, X, L1


def platform_error_bounds(A0: np.ndarray, inputs: dict, eta0: tuple, coriolis: float,
                          eps_bar: float) -> np.ndarray:
    """The a-priori bounds on ``|eta|`` of the platform observers (x, y, alpha; three each,
    in eta's order) for every eps in ``(0, eps_bar]`` and every t while x stays in Omega
    (module docstring): ``inputs`` the bounds ``b0_x, b0_y, b0_alpha`` on ``sigma'``,
    ``eta0`` the platform part of the initial condition by power of ``1/eps`` (a part that
    peaks makes the bounds infinite), ``coriolis`` the gain of the observer-model term on
    ``eta_alpha,2``."""
    times, X, L1 = _responses(np.asarray(A0, dtype=float).tobytes())
    peaks = any(np.any(v) for v in eta0[1:])
    eta = np.zeros(9)
    for ch in (2, 0, 1):                     # alpha first: x and y see its eta2
        rows = [eta_index(ch, k) for k in range(3)]
        v0 = eta0[0][rows]
        hom = np.full(3, np.inf) if peaks else (1.0 + QUADRATURE_PAD) * np.max(np.abs(X @ v0), axis=0).reshape(-1)
        drive = L1[:, 2] * inputs[f"b0_{CHANNELS[ch]}"]
        if ch < 2:
            drive = drive + L1[:, 1] * coriolis * eta[eta_index(2, 1)]
        eta[rows] = hom + eps_bar * drive
    return eta


def steered_error_bound(bounds, steering: float, eta: np.ndarray, eps_bar: float) -> float:
    """``|Pi (tau^c-hat - tau^c)| <= ||Pi M|| |k1 x~1 + k2 x~2 + x~3| + a (|w_hat| + |w|)
    |w_hat - w|`` (``steering = ||Pi M||``,
    :func:`~lrctl.stability.carrier_constants.steering_gain`) at the platform error bounds
    ``eta`` (:func:`platform_error_bounds`), for every eps in ``(0, eps_bar]``."""
    k1, k2 = bounds.k[0], bounds.k[1]
    per_channel = [k1 * eps_bar**2 * eta[eta_index(ch, 0)] + k2 * eps_bar * eta[eta_index(ch, 1)]
                   + eta[eta_index(ch, 2)] for ch in range(3)]
    return float(steering * np.linalg.norm(per_channel)
                 + bounds.a * (bounds.rate_hat + bounds.rate_true) * eps_bar * eta[eta_index(2, 1)])


def filter_lag_bound(system: SingularSystem, consts: FilterConstants, ratio: float,
                     room: float, eps_bar: float) -> FilterLagBound:
    """:class:`FilterLagBound` of :func:`fast_filter_system` at ``eps_bar`` (module docstring).

    Raises ValueError when a term other than ``observer_model`` enters the platform
    observer's error equations (the a-priori bound would not cover it)."""
    terms = system.terms_at(eps_bar)
    platform = [eta_index(ch, k) for ch in range(3) for k in range(3)]
    for t in terms:
        if t.enters != "slow" and np.any(t.input_matrix[platform]) and t.label not in _PLATFORM_FAST_TERMS:
            raise ValueError(f"{t.label} enters the platform observer's errors: the filter's lag bound does not cover it")
    om = next(t for t in terms if t.label == "observer_model")
    eta = np.full(system.N, np.inf)
    eta[platform] = platform_error_bounds(system.A_f[:3, :3], {c.label: c.bound for c in system.constant_inputs},
                                          tuple(v[platform] for v in system.initial.eta0), om.gain, eps_bar)
    rate = consts.rate_sup + sum(t.gain * _abs_norm(t.selector, eta) for t in terms if t.label.startswith("rate_"))
    nu = sum(t.gain * _abs_norm(t.selector, eta) for t in terms if t.enters == "fast_rate") / ratio**2
    zeta1 = abs(float(system.initial.eta0[0][system.N - 2]))
    return FilterLagBound(eps_bar=eps_bar, ratio=ratio, initial=zeta1, lag=2.0 * eps_bar * rate / ratio,
                          nu=nu, room=room, eta=eta[platform])


def _lag_cap(system, consts, ratio, room, eps_hi) -> tuple[float, FilterLagBound]:
    """The largest eps_bar <= eps_hi whose :func:`filter_lag_bound` holds (0.0 when none
    does down to 1e-9 eps_hi), and the bound there (at 1e-9 eps_hi when none holds)."""
    def bound(e):
        return filter_lag_bound(system, consts, ratio, room, e)

    top = bound(eps_hi)
    if top.holds:
        return eps_hi, top
    lo = 1e-9 * eps_hi
    bottom = bound(lo)
    if not bottom.holds:
        return 0.0, bottom
    cap = log_bisect(lambda e: bound(e).holds, lo, eps_hi, rtol=1e-4).lo
    return cap, bound(cap)


def _unused_room_split(lag: FilterLagBound, delta: float) -> float | None:
    """The split that keeps twice the lag bound's ``total`` for ``|zeta1|`` and gives the rest
    to Omega_b, when that is larger than the split ``lag`` was computed with (None else).

    An LMI that stopped with the lag bound far below its room may certify more with a
    larger Omega_b: on the default at c = 0.5, 0.25 certified 5.54e-4 where 0.125 certified
    3.19e-4, whose lag bound used 0.022 of its 0.0875 rad."""
    if not 2.0 * lag.total < lag.room:
        return None
    return 1.0 - 2.0 * lag.total / delta


def fast_filter_eps_star(scenario: Scenario, construction: Construction, P_beta: np.ndarray,
                         ratio: float, *, splits=FAST_FILTER_SPLITS, eps_hi: float = EPS_HI,
                         tol: float = LMI_TOL) -> tuple[PlantEpsStar, FilterLagBound]:
    """eps* of :func:`fast_filter_system` (the family ``w = ratio / eps``, every eps in
    ``(0, eps*]``): the LMI's best over ``splits`` of delta, each capped where its
    :func:`filter_lag_bound` stops holding, and Khalil's on that split; with the lag bound at
    eps* (at the cap when nothing is certified).

    When the best certificate's lag bound uses less than half its room, one more split is
    tried (:func:`_unused_room_split`): the room it leaves goes to Omega_b."""
    consts = filter_constants(scenario, construction)
    best = None
    queue = list(splits)
    while queue:
        split = queue.pop(0)
        system = fast_filter_system(scenario, construction, P_beta, consts, ratio, split)
        cap, lag = _lag_cap(system, consts, ratio, (1.0 - split) * construction.omega.delta, eps_hi)
        if cap == 0.0:
            lmi = LMICertificate(0.0, False, False, f"not certified: the filter's lag bound |beta_f - beta^c| <= {lag.total:.4g} rad "
                                 f"exceeds delta - delta_b = {lag.room:.4g} rad at every eps",
                                 0.0, "", None, None, (), None, None, None, (), (), bounded=True)
        else:
            lmi = lmi_eps_star(system, eps_hi=cap, tol=tol, eps_check=scenario.observer.eps, balanced=True)
            if lmi.capped and cap < eps_hi:
                lmi = dataclasses.replace(lmi, capped=False, reason=(
                    f"capped by the filter's lag bound: |beta_f - beta^c| <= {lag.total:.4g} rad "
                    f"reaches delta - delta_b = {lag.room:.4g} rad at eps = {cap:.6g}"))
        if lmi.feasible:
            lag = filter_lag_bound(system, consts, ratio, lag.room, lmi.eps_star)
        if best is None or (lmi.feasible and (not best[1].feasible or lmi.eps_star > best[1].eps_star)):
            best = (system, lmi, lag, cap)
        if not queue and split in splits and best[1].feasible:
            queue = [x for x in [_unused_room_split(best[2], construction.omega.delta)] if x is not None]
    system, lmi, lag, cap = best
    khalil = khalil_eps_star(system, eps_hi=cap if cap > 0.0 else eps_hi)
    if cap == 0.0:   # no eps keeps the lag bound, so Khalil's constants hold at none either
        khalil = dataclasses.replace(khalil, eps_star=0.0, feasible=False, capped=False,
                                     message=lmi.reason)
    errors, _ = filter_initial(scenario, construction.plant.weight)
    excluded = tuple(t for t in excluded_terms(scenario) if t.label not in PAPER_CARRIER_TERMS)
    plant = PlantEpsStar(khalil=khalil, lmi=lmi, bounds=construction.plant.bounds,
                         weight=construction.plant.weight,
                         terms=tuple(lmi.terms if lmi.feasible else khalil.terms), excluded=excluded,
                         inputs=system.constant_inputs, domain=system.domain, initial=system.initial,
                         errors=errors, jerk=None, system=system)
    return plant, lag
