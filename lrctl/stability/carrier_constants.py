"""The constants of the command filter's couplings (``observer.carrier = "filter"``) on a
certificate's domain: :func:`filter_constants` and its :class:`FilterConstants`, the
comparison system's inputs of :mod:`lrctl.stability.carrier` (where their formulas are
derived, in its module docstring).

``sup |beta^c'|`` along the state-feedback field is interval-proven
(:func:`lrctl.intervals.proven_command_rate`), with the sampled value beside it; ``inf u1^c``
is the domain's interval bound when it is proven positive (:func:`thrust_floor`), raised to
the tighter one of :func:`lrctl.intervals.proven_thrust_floor` (the couplings divide by it:
5.419 N against 4.458 N on the default scenario).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..intervals import Maximum, proven_command_rate, proven_thrust_floor, proven_thrust_sup
from ..model import mass_matrix
from ..scenario import Scenario
from ..simulation import StateFeedback
from .construction import Construction
from .domain import DomainSampler, lipschitz_from_thrust

__all__ = ["RATE_POINTS", "FilterConstants", "angle_lipschitz", "command_rate_gain", "steering_gain",
           "thrust_floor", "filter_constants"]

#: Domain points behind the sampled ``sup |beta^c'|``.
RATE_POINTS = 4000


@dataclass(frozen=True)
class FilterConstants:
    """The constants of the filter's couplings (:mod:`lrctl.stability.carrier`).

    Attributes
    ----------
    omega : float
        Filter bandwidth [rad/s].
    pi_norm : float
        ``||Pi|| = max(1, 1/L)``.
    steering : float
        ``sup_alpha ||Pi(alpha) M(alpha)||`` (:func:`steering_gain`).
    lipschitz : float
        ell of ``|e_beta| <= ell |beta - beta^c|`` for the filter's couplings: the smaller of the
        domain's (analytic) one and :func:`~lrctl.stability.domain.lipschitz_from_thrust` at
        :func:`lrctl.intervals.proven_thrust_sup`'s bound (the same mean-value argument with a
        tighter ``sup u1^c``).
    u1_inf : float
        ``inf u1^c`` on the domain: the larger of the domain's interval bound and
        :func:`lrctl.intervals.proven_thrust_floor` (``u1_method`` "interval"), or sampled.
    nu_gain : float
        ``|nu| <= nu_gain |Pi (tau^c-hat - tau^c)|``, at the force error the saturation
        levels allow.
    rate_gain : float
        ``|d beta^c / d q2| <= rate_gain``.
    rate_sup : float
        ``sup |beta^c'|`` along the state-feedback field on the domain, as the certificate
        uses it: the interval bound when it is finite, else the sampled value.
    rate_points : int
        Domain points behind ``rate_sampled``.
    u1_method : str
        ``"interval"`` or ``"sampled"``: how ``u1_inf`` was obtained.
    rate_sampled : float
        The sampled ``sup |beta^c'|`` (a lower estimate, beside the bound).
    rate_method : str
        ``"interval"`` or ``"sampled"``: how ``rate_sup`` was obtained.
    rate_proven : lrctl.intervals.Maximum or None
        The branch and bound of :func:`lrctl.intervals.proven_command_rate` (None: not run).
    """

    omega: float
    pi_norm: float
    steering: float
    lipschitz: float
    u1_inf: float
    nu_gain: float
    rate_gain: float
    rate_sup: float
    rate_points: int
    u1_method: str = "sampled"
    rate_sampled: float = math.nan
    rate_method: str = "sampled"
    rate_proven: Maximum | None = None

    def rate_text(self) -> str:
        """How ``rate_sup`` was obtained, with the sampled value beside the bound."""
        sampled = f"sampled {self.rate_sampled:.6g} over {self.rate_points} points (jets)"
        m = self.rate_proven
        if self.rate_method == "interval":
            return (f"interval (branch and bound, {m.evaluations} boxes, "
                    f"{'converged' if m.converged else 'stopped on ' + m.stopped}; best point "
                    f"{m.lower:.6g}; {sampled})")
        why = "" if m is None else f"; the interval bound is {m.upper:.6g}, unusable"
        return f"{sampled}{why}"


def angle_lipschitz(u1_inf: float, steered_error_max: float) -> float:
    """``|nu| / |Pi (tau^c-hat - tau^c)|`` bound: ``(arcsin r / r) / inf u1^c``, ``r =
    A / inf u1^c`` with ``A >= |Pi (tau^c-hat - tau^c)|`` (``pi`` for ``arcsin r / r`` when
    ``r >= 1``), the docstring of :mod:`lrctl.stability.carrier`: the command is the angle of
    ``v = Pi tau``, and the force error moves ``v`` by ``Pi`` of it."""
    r = steered_error_max / u1_inf
    factor = 1.0 if r == 0.0 else (math.asin(r) / r if r < 1.0 else math.pi)
    return factor / u1_inf


def steering_gain(plant: np.ndarray) -> float:
    """``sup_alpha ||Pi(alpha) M(alpha)||``, exactly: the gain from an error in ``v`` (the
    stabilizing input, ``tau = M v + bias``) to the error in ``Pi tau`` that turns the command.

    ``Pi(alpha) = U(alpha) E T(alpha)^T`` with ``U = [[s, c], [c, -s]]`` orthogonal, ``E =
    [[0, 1, 0], [0, 0, 1/L]]`` and ``T = diag(R(alpha), 1)``; ``M(alpha) = T M(0) T^T``
    (:func:`~lrctl.stability.domain.lipschitz_from_thrust`). So ``Pi M = U E M(0) T^T`` and its
    norm is ``||E M(0)||`` for every alpha, at most ``||Pi|| lambda_max(M)`` (1.49x smaller on the
    default plant: 2.128 against 3.162). The Coriolis direction ``(s, -c, 0)`` has ``|Pi (s, -c,
    0)| = 1`` exactly (``T^T (s, -c, 0) = (0, -1, 0)``)."""
    E = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / plant[2]]])
    return float(np.linalg.norm(E @ mass_matrix(0.0, plant), 2))


def command_rate_gain(steering: float, k2: float, a: float, rate: float, u1_inf: float) -> float:
    """``|d beta^c / d q2| <= (k2 ||Pi M|| + 2 a |alpha_dot|) / u1^c`` (the docstring of
    :mod:`lrctl.stability.carrier`: ``d tau^c / d q2 = -k2 M + 2 a alpha_dot (s, -c, 0) e3^T``,
    ``|Pi (s, -c, 0)| = 1``) for ``|alpha_dot| <= rate``, ``u1^c >= u1_inf`` and ``steering =
    ||Pi M||`` (:func:`steering_gain`)."""
    return (k2 * steering + 2.0 * a * rate) / u1_inf


def thrust_floor(construction: Construction) -> tuple[float, str]:
    """``(inf u1^c, how)`` on the domain: the interval bound when it is proven positive,
    else the sampled infimum."""
    proven = construction.domain.proven
    if proven is not None and proven.u1_inf.value > 0.0:
        return float(proven.u1_inf.value), "interval"
    return float(construction.domain.evaluation.u1_inf), "sampled"


def filter_constants(scenario: Scenario, construction: Construction, *,
                     prove: bool = True) -> FilterConstants:
    """:class:`FilterConstants` on the domain of ``construction``.

    ``sup |beta^c'|`` is :func:`lrctl.intervals.proven_command_rate`'s bound over the
    domain, ``[0, t_final] x Omega_e x {|beta - beta^c| <= delta}`` (with the proven ``inf
    u1^c`` as its thrust floor when there is one), and the sampled supremum over
    :data:`RATE_POINTS` points of the same domain beside it; the sampled one alone when the
    bound is unbounded or ``prove`` is False. ``inf u1^c``, when the domain's bound proves it
    positive, is raised to :func:`lrctl.intervals.proven_thrust_floor`'s, and ell lowered to
    the one of :func:`lrctl.intervals.proven_thrust_sup`'s bound when smaller (unless
    ``prove`` is False).
    """
    b = construction.plant.bounds
    om = construction.omega
    u1_inf, how = thrust_floor(construction)
    lipschitz = b.lipschitz
    if how == "interval" and prove:   # the couplings divide by it: the tighter floor, same domain
        u1_inf = max(u1_inf, -float(proven_thrust_floor(scenario, om.rule.P, om.c_e, om.delta).upper))
    if prove and math.isfinite(om.c_e):   # and multiply by ell: a tighter sup u1^c, same domain
        u1_sup = float(proven_thrust_sup(scenario, om.rule.P, om.c_e, om.delta).upper)
        lipschitz = min(lipschitz, lipschitz_from_thrust(u1_sup, scenario, direction=True))
    pi_norm = max(1.0, 1.0 / scenario.plant.L)
    steering = steering_gain(scenario.plant.as_array())
    samples = DomainSampler(scenario, om.rule.P)(om.c_e, om.delta)
    take = np.linspace(0, samples.n - 1, min(RATE_POINTS, samples.n)).astype(int)
    # The certificate is the model's: the state-feedback loop on [plant], as the bound's.
    loop = StateFeedback(scenario.with_(true_plant=None), disturbance_known=True)
    X = np.zeros((8, take.size))
    X[0:3], X[3:6] = samples.q1[take].T, samples.q2[take].T
    t = samples.t[take].astype(float)
    # beta^c does not depend on beta; beta^c' does (through q2'): place beta, then read it.
    X[6] = loop.carrier_command(t, X)[2] + samples.beta_tilde1[take]
    sampled = float(np.abs(loop.carrier_command(t, X)[3]).max())
    proven = None
    if prove and math.isfinite(om.c_e):
        proven = proven_command_rate(scenario, om.rule.P, om.c_e, om.delta,
                                     u1_inf if how == "interval" else 0.0)
    usable = proven is not None and math.isfinite(proven.upper)
    return FilterConstants(
        omega=float(scenario.observer.filter_bandwidth), pi_norm=pi_norm, steering=steering, lipschitz=lipschitz,
        u1_inf=u1_inf,
        nu_gain=angle_lipschitz(u1_inf, pi_norm * b.force_error_max),
        rate_gain=command_rate_gain(steering, b.k[1], b.a, b.rate_true, u1_inf),
        rate_sup=float(proven.upper) if usable else sampled, rate_points=int(take.size),
        u1_method=how, rate_sampled=sampled, rate_method="interval" if usable else "sampled",
        rate_proven=proven)
