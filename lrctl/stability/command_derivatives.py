"""The carrier attitude command's derivatives over the domain: the sampled
``sup |beta^c''|`` and the ``beta^c'''`` bounds (reference part and sector gains) from the
simulator's jets, along the state-feedback vector field, at points of
:class:`lrctl.stability.domain.DomainSampler`.

These are sampled suprema (lower estimates), marked ``sampled``; ``lrctl verify`` uses the
interval bounds of :func:`lrctl.intervals.carrier_bounds` in their place and keeps them
beside those as a check.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..intervals import CARRIER_EVALUATIONS, proven_jerk_residual
from ..reference import ReferenceTrajectory
from ..scenario import Scenario
from ..simulation import StateFeedback
from .domain import KIND_REFERENCE, DomainSamples, ellipsoid_root

#: Relative tolerance of the residual's branch and bound (the budget, not this, ends it on
#: certifiable.toml: 1000 starting boxes, one pass).
RESIDUAL_RTOL = 0.05

#: How the beta^c''' bounds of a :class:`CarrierJerk` were obtained, by the method of each part.
JERK_HOW = {
    "sampled": "sampled over {points} points of the domain, central differences of the exact "
               "beta^c'' of the jets along the state-feedback vector field",
    "interval": "interval branch and bound over the domain, time included: d/dt beta^c'' along "
                "the vector field by dual numbers (lrctl.intervals.carrier_bounds)",
}

#: Points at which beta^c'' and beta^c''' are evaluated with jets (vectorized over points).
JET_POINTS = 1000
#: Time step of the central difference that turns the exact beta^c'' into beta^c''' [s].
FD_STEP = 1e-4


def _carrier_points(scenario: Scenario, samples: DomainSamples, P_beta, c_beta: float,
                    points: int):
    """``(loop, t, X, chosen, tilde)``: ``points`` states of the domain, beta on Omega_beta.

    Half on the reference grid (``e = 0``, ``beta~ = 0``), half taken evenly from the
    boundary and interior blocks of ``samples``, with ``beta~`` drawn in
    ``Omega_beta = {beta~^T P_beta beta~ <= c_beta}`` (seeded from ``samples.seed``).
    ``X`` has shape (8, k): ``beta = beta^c + beta~1``, ``beta_dot = beta^c' + beta~2`` with
    ``beta^c'`` exact along the state-feedback vector field; ``chosen`` indexes ``samples``
    and ``tilde`` (k, 2) is ``beta~``.
    """
    # The certificate is the model's: the state-feedback loop on [plant], not [true_plant].
    loop = StateFeedback(scenario.with_(true_plant=None), disturbance_known=True)
    rng = np.random.default_rng([samples.seed, 2])  # a stream apart from the sampler's
    reference = np.flatnonzero(samples.kind == KIND_REFERENCE)
    others = np.flatnonzero(samples.kind != KIND_REFERENCE)
    half = points // 2
    chosen = np.concatenate([reference[np.linspace(0, reference.size - 1, half).astype(int)],
                             others[np.linspace(0, others.size - 1, points - half).astype(int)]
                             if others.size else np.zeros(0, dtype=int)])
    z = rng.standard_normal((chosen.size, 2))
    z *= (np.sqrt(rng.random(chosen.size)) / np.linalg.norm(z, axis=1))[:, None]
    tilde = np.sqrt(max(c_beta, 0.0)) * z @ ellipsoid_root(np.asarray(P_beta, dtype=float)).T
    tilde[samples.kind[chosen] == KIND_REFERENCE] = 0.0
    t = samples.t[chosen].astype(float)
    X = _place_carrier(loop, t, samples.q1[chosen].T, samples.q2[chosen].T, tilde)
    return loop, t, X, chosen, tilde


def _place_carrier(loop, t, q1, q2, tilde):
    """States (8, k) with ``beta = beta^c + tilde_1``, ``beta_dot = beta^c' + tilde_2``."""
    X = np.zeros((8, t.size))
    X[0:3], X[3:6] = q1, q2
    # beta^c does not depend on beta, beta^c' depends on beta (through q2'), and beta^c''
    # on beta_dot as well: two passes put beta and beta_dot where they belong.
    X[6] = loop.carrier_command(t, X)[2] + tilde[:, 0]
    X[7] = loop.carrier_command(t, X)[3] + tilde[:, 1]
    return X


def beta_c_ddot_sup(scenario: Scenario, samples: DomainSamples, P_beta, c_beta: float, *,
                    points: int = JET_POINTS) -> tuple[float, int]:
    """Sampled ``sup |beta^c''|`` along the state-feedback vector field.

    ``beta^c''`` depends on the closed loop (through ``q2''``), so it is evaluated exactly
    with the simulator's Taylor jets (:meth:`lrctl.simulation.StateFeedback.carrier_command`,
    vectorized over the points) at the points of :func:`_carrier_points`. It uses the
    scenario's disturbance signal ``sigma(t)`` and its derivatives, not the box of bounds
    (the box bounds no derivative). A lower estimate of the supremum.

    Returns
    -------
    sup : float
    n : int
        Points used.
    """
    loop, t, X, _, _ = _carrier_points(scenario, samples, P_beta, c_beta, points)
    return float(np.max(np.abs(loop.carrier_command(t, X)[4]))), int(t.size)


@dataclass(frozen=True)
class CarrierJerk:
    """Sampled bounds on ``beta^c'''`` along the state-feedback vector field.

    ``beta^c'''`` is the part of ``varsigma_beta' = sigma_beta' - beta^c'''`` (the derivative
    of the carrier channel's extended state) that the disturbance bound does not cover. On
    the domain it is split as ::

        beta^c'''(t, e, beta~) = beta^c'''(t, 0, 0) + Delta_e + Delta_beta,
        Delta_e = beta^c'''(t, e, 0) - beta^c'''(t, 0, 0),
        Delta_beta = beta^c'''(t, e, beta~) - beta^c'''(t, e, 0)

    and each part gets its own bound, in the Omega-normalized coordinates
    ``zeta_e = P_e^{1/2} e / sqrt(c_e)`` and ``zeta_beta = P_beta^{1/2} beta~ / sqrt(c_beta)``
    (each of norm <= 1 on Omega). Two separate sector gains matter: Omega_beta is far smaller
    than Omega_e, and one gain on ``|(zeta_e, zeta_beta)|`` would charge the small carrier
    error with the large growth in e.

    Attributes
    ----------
    reference : float
        ``sup_t |beta^c'''(t, 0, 0)|``: the attitude command's own jerk along the reference
        (with the disturbance), which does not vanish at the origin of the error coordinates.
    sector_e, sector_beta : float
        ``sup |Delta_e| / |zeta_e|`` and ``sup |Delta_beta| / |zeta_beta|`` over the points.
    domain : float
        ``sup |beta^c'''|`` over the points (the constant bound one would get without the
        split, for comparison; always sampled).
    points : int
    methods : tuple of str
        How ``reference``, ``sector_e`` and ``sector_beta`` (in that order) were obtained:
        ``"sampled"`` (over the points) or ``"interval"``
        (:func:`lrctl.intervals.carrier_bounds`, see :meth:`proven`).
    """

    reference: float
    sector_e: float
    sector_beta: float
    domain: float
    points: int
    methods: tuple = ("sampled", "sampled", "sampled")

    PARTS = ("reference", "sector_e", "sector_beta")

    def method(self, part: str) -> str:
        """The provenance tag of one part (a name of :attr:`PARTS`)."""
        return self.methods[self.PARTS.index(part)]

    def proven(self, bounds) -> "CarrierJerk":
        """The same split with each part whose interval bound in ``bounds``
        (:class:`lrctl.intervals.Bounds` with the carrier bounds) was proven taken from it;
        the others, ``domain`` and ``points`` stay the sampled ones."""
        values, methods = {}, []
        for part, method in zip(self.PARTS, self.methods):
            bound = getattr(bounds, f"jerk_{part}")
            if bound is not None:
                values[part], method = bound.value, "interval"
            methods.append(method)
        return replace(self, **values, methods=tuple(methods))

    def sampled_values(self) -> dict:
        """The three parts by the names of :func:`lrctl.intervals.carrier_bounds`."""
        return {"jerk_reference": self.reference, "jerk_sector_e": self.sector_e,
                "jerk_sector_beta": self.sector_beta}


def carrier_jerk(scenario: Scenario, samples: DomainSamples, P_e, c_e: float, P_beta,
                 c_beta: float, *, points: int = JET_POINTS, step: float = FD_STEP) -> CarrierJerk:
    """:class:`CarrierJerk` on the points of :func:`_carrier_points`.

    The jets stop at ``beta^c''``, so the third derivative is a central difference of the
    exact ``beta^c''`` along the closed-loop flow,
    ``(beta^c''(t + h, X + h X') - beta^c''(t - h, X - h X')) / 2h`` with ``X'`` the
    state-feedback vector field (error O(h^2)); times are kept in ``[h, t_final - h]``. Each
    point ``(t, e, beta~)`` is paired with ``(t, e, 0)`` and ``(t, 0, 0)`` at its own time. A
    sampled supremum is a lower estimate of the true one.
    """
    loop, t, X, chosen, tilde = _carrier_points(scenario, samples, P_beta, c_beta, points)
    t = np.clip(t, step, max(scenario.simulation.t_final - step, step))
    q_d = samples.q_d[chosen]
    X_ref = _place_carrier(loop, t, q_d[:, 0].T, q_d[:, 1].T, np.zeros_like(tilde))
    X_e = _place_carrier(loop, t, X[0:3], X[3:6], np.zeros_like(tilde))

    def jerk(states):
        return carrier_jerk_at(loop, t, states, step)

    at, at_e, on_reference = jerk(X), jerk(X_e), jerk(X_ref)
    e = samples.e[chosen]
    zeta_e = np.sqrt(np.einsum("ij,jk,ik->i", e, np.asarray(P_e, dtype=float), e) / c_e)
    zeta_b = np.sqrt(np.einsum("ij,jk,ik->i", tilde, np.asarray(P_beta, dtype=float), tilde)
                     / c_beta)

    def ratio(delta, zeta):
        moved = zeta > 1e-9
        return float(np.max(np.abs(delta)[moved] / zeta[moved])) if moved.any() else 0.0

    return CarrierJerk(reference=float(np.max(np.abs(on_reference))),
                       sector_e=ratio(at_e - on_reference, zeta_e),
                       sector_beta=ratio(at - at_e, zeta_b),
                       domain=float(np.max(np.abs(at))), points=int(t.size))


#: Steps of the central differences behind :func:`jerk_jacobian` (in beta~, rad and rad/s)
#: and behind its derivative in e (m, rad, m/s, rad/s).
JACOBIAN_STEP = 1e-5
E_STEP = 1e-3


def carrier_jerk_at(loop, t, states, step: float = FD_STEP) -> np.ndarray:
    """The carrier command's jerk at the points ``(t, states)`` (vectorized): the central
    difference of the exact second derivative of the jets along the state-feedback vector
    field (see :func:`carrier_jerk`)."""
    dX = np.empty_like(states)
    loop.closed_loop(t, states, dX)
    plus = loop.carrier_command(t + step, states + step * dX)[4]
    minus = loop.carrier_command(t - step, states - step * dX)[4]
    return (plus - minus) / (2.0 * step)


def jerk_jacobian(loop, t, q1, q2, step: float = FD_STEP, h: float = JACOBIAN_STEP) -> np.ndarray:
    """The gradient in ``beta~`` of the carrier command's jerk at ``(t, q1, q2, beta~ = 0)``,
    shape (k, 2) for ``t`` (k,), ``q1``, ``q2`` (3, k): central differences of
    :func:`carrier_jerk_at` in ``beta~ = (beta - beta^c, beta_dot - beta^c')``, placed as on
    the domain (:func:`_place_carrier`)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    k = t.size
    offsets = np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
    tilde = np.repeat(offsets, k, axis=0)
    T = np.tile(t, 4)
    X = _place_carrier(loop, T, np.tile(q1, 4), np.tile(q2, 4), tilde)
    J = carrier_jerk_at(loop, T, X, step).reshape(4, k)
    return np.stack([(J[0] - J[1]) / (2.0 * h), (J[2] - J[3]) / (2.0 * h)], axis=1)


@dataclass(frozen=True)
class JerkLinearPart:
    """``Delta_beta = h0 beta~ + r``: the linear part of the carrier jerk's dependence on
    ``beta~`` (kept exactly by the comparison system) and a bound on the residual ``r``.

    With ``h(t, e)`` the gradient in ``beta~`` at ``(t, e, 0)`` (:func:`jerk_jacobian`) and
    ``H(t) = dh/de`` at ``e = 0``, ``r = (h(t, 0) + H(t) e - h0) beta~ + q`` with ``q`` of
    second order in ``(e, beta~)``, and on Omega (``|P_e^1/2 e| <= sqrt(c_e)``,
    ``|P_beta^1/2 beta~| = sqrt(c_beta) |zeta_beta|``) ::

        |r| <= sqrt(c_beta) (|P_beta^-1/2 (h(t, 0) - h0)|
                             + sqrt(c_e) ||P_beta^-1/2 H(t) P_e^-1/2||) |zeta_beta| + |q|

    exact in the directions of ``e`` and ``beta~`` (no sampling of them). The first part is
    evaluated at the sample times, the second-order rest ``|q| / |zeta_beta|`` at the
    sample points: both sampled, ``sector = linear + remainder``.

    ``proven`` is the interval bound of :func:`lrctl.intervals.jerk_residual_bound` (mean
    value theorem in ``beta~``, every time and the whole domain); :attr:`bound` is the number
    the comparison system uses: ``proven`` when it is finite, else the sampled ``sector``.

    Attributes
    ----------
    jacobian : ndarray (2,)
        ``h0``: the gradient at the start of the reference (``t = FD_STEP``, ``e = 0``).
        Any ``h0`` is sound (the residual carries the rest); this one is the gradient where
        the manoeuvre starts.
    sector : float
        The bound on ``|r| / |zeta_beta|``.
    linear, remainder : float
        Its two parts.
    points : int
    proven : float or None
        The interval bound on ``|r| / |zeta_beta|`` (None: not computed; inf: unbounded).
    proven_lower : float or None
        The largest value the branch and bound attained at a point (a lower estimate).
    evaluations : int
        Boxes of that branch and bound.
    """

    jacobian: np.ndarray
    sector: float
    linear: float
    remainder: float
    points: int
    proven: float | None = None
    proven_lower: float | None = None
    evaluations: int = 0

    @property
    def method(self) -> str:
        """``"interval"`` when :attr:`bound` is the proven one, else ``"sampled"``."""
        return "interval" if self.proven is not None and np.isfinite(self.proven) else "sampled"

    @property
    def proven_text(self) -> str:
        """:attr:`proven` for a reader: ``"not computed"`` for None, else 6 digits."""
        return "not computed" if self.proven is None else f"{self.proven:.6g}"

    @property
    def bound(self) -> float:
        """The residual's gain the comparison system uses (see the class docstring)."""
        return float(self.proven) if self.method == "interval" else self.sector


def jerk_linear_part(scenario: Scenario, samples: DomainSamples, P_e, c_e: float, P_beta,
                     c_beta: float, *, points: int = JET_POINTS, step: float = FD_STEP,
                     prove_below: float | None = None) -> JerkLinearPart:
    """:class:`JerkLinearPart` on the points of :func:`_carrier_points`.

    ``prove_below``: the residual is also bounded by interval arithmetic
    (:func:`lrctl.intervals.jerk_residual_bound`, :data:`CARRIER_EVALUATIONS` boxes; cached by
    :func:`lrctl.intervals.proven_jerk_residual`) when the
    sampled bound is below it (the sector gain the split replaces; above it the split is not
    used, and the proof's time is not spent).
    """
    loop, t, X, chosen, tilde = _carrier_points(scenario, samples, P_beta, c_beta, points)
    t = np.clip(t, step, max(scenario.simulation.t_final - step, step))
    q_d = samples.q_d[chosen]
    ref = ReferenceTrajectory(scenario.reference)(step)
    h0 = jerk_jacobian(loop, [step], ref[0][:, None], ref[1][:, None], step)[0]
    q1, q2 = q_d[:, 0].T, q_d[:, 1].T
    h = jerk_jacobian(loop, t, q1, q2, step)
    H = np.zeros((t.size, 2, 6))
    for j in range(6):
        d = np.zeros((6, 1))
        d[j] = E_STEP
        plus = jerk_jacobian(loop, t, q1 + d[:3], q2 + d[3:], step)
        minus = jerk_jacobian(loop, t, q1 - d[:3], q2 - d[3:], step)
        H[:, :, j] = (plus - minus) / (2.0 * E_STEP)
    Pb_inv_root = np.linalg.inv(ellipsoid_root(np.asarray(P_beta, dtype=float)))
    Pe_inv_root = np.linalg.inv(ellipsoid_root(np.asarray(P_e, dtype=float)))
    shift = np.linalg.norm((h - h0) @ Pb_inv_root.T, axis=1)
    growth = np.linalg.norm(np.einsum("ij,kjl,lm->kim", Pb_inv_root, H, Pe_inv_root), ord=2,
                            axis=(1, 2))
    linear = float(np.sqrt(c_beta) * np.max(shift + np.sqrt(c_e) * growth))
    X_e = _place_carrier(loop, t, X[0:3], X[3:6], np.zeros_like(tilde))
    delta = carrier_jerk_at(loop, t, X, step) - carrier_jerk_at(loop, t, X_e, step)
    e = samples.e[chosen]
    q = delta - np.einsum("ki,ki->k", h + np.einsum("kij,kj->ki", H, e), tilde)
    zeta_b = np.sqrt(np.einsum("ij,jk,ik->i", tilde, np.asarray(P_beta, dtype=float), tilde)
                     / c_beta)
    moved = zeta_b > 1e-9
    remainder = float(np.max(np.abs(q[moved]) / zeta_b[moved])) if moved.any() else 0.0
    part = JerkLinearPart(jacobian=h0, sector=linear + remainder, linear=linear,
                          remainder=remainder, points=int(t.size))
    if prove_below is None or not part.sector < prove_below:
        return part
    found = proven_jerk_residual(scenario, P_e, c_e, P_beta, c_beta, h0,
                                 max_evaluations=CARRIER_EVALUATIONS, rtol=RESIDUAL_RTOL)
    return replace(part, proven=float(found.upper), proven_lower=float(found.lower),
                   evaluations=int(found.evaluations))
