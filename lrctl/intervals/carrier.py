"""The carrier attitude command's derivatives over the domain, enclosed (part of
:mod:`lrctl.intervals`).

``beta^c''`` and ``beta^c'''`` along the state-feedback closed loop are functions of
``(t, e, beta~)`` (:class:`CarrierSpace`). The simulator's laws run on intervals as they are
(:class:`lrctl.closed_loop.StateFeedback`) give enclosures 10^3-10^6 times too wide: the
plant's ``M^-1 (tau(u1, u3, beta) - C q2 - G)`` recomputes ``tau^c`` from ``(u1, u3,
beta^c)``, and ``beta`` and ``beta^c`` enclosed apart lose that their difference is
``beta~1``. :class:`IntervalLoop` is the same closed loop written in error coordinates, where
those cancellations are exact:

- ``q2' = q_ddot^d - k1 e1 - k2 e2 + e_beta`` (the known disturbance cancels), with
  ``e_beta = M^-1 (tau(u1, u3, beta^c + beta~1) - tau(u1, u3, beta^c))`` written with
  ``sin(b + h) - sin b = 2 cos(b + h/2) sin(h/2)`` (and the same for cos), so it is
  proportional to ``sin(beta~1 / 2)`` in interval arithmetic too;
- ``beta~' = A_beta beta~`` (``beta~2' = -k3 beta~1 - k4 beta~2``: the state-feedback carrier
  law cancels ``beta^c''`` and ``sigma_beta`` exactly).

``beta^c`` and its derivatives come from the controller's law
(:meth:`lrctl.closed_loop.StateFeedback.command`) with its allocation written in the
platform's frame (:mod:`lrctl.intervals.allocation`: the same numbers, narrower
enclosures), on :class:`lrctl.jets.Jet` (time derivatives along the trajectory);
``beta^c''' = d/dt beta^c''`` along
the closed-loop vector field is exact forward differentiation, ``beta^c''`` of a
:class:`~lrctl.intervals.dual.Dual` of level :data:`~lrctl.intervals.dual.FLOW` seeded with
the vector field (:meth:`CarrierSpace.third`), not a finite difference. The tests hold both
against the simulator's :class:`~lrctl.closed_loop.StateFeedback` at points.

The error coordinates are the unit balls of the proof's ellipsoids:
``e = sqrt(c_e) R_e w_e`` with ``R_e R_e^T = P_e^-1`` and ``beta~ = sqrt(c_beta) R_b w_b``, so
``|w_e| = |zeta_e|`` and ``|w_b| = |zeta_beta|`` for the normalized coordinates of
:class:`lrctl.stability.command_derivatives.CarrierJerk`: a bound on the gradient norm in
``w`` is a sector gain in ``zeta`` (mean value theorem along the segment from 0).
"""

from __future__ import annotations

import numpy as np

from ..closed_loop import StateFeedback
from ..jets import Jet
from ..model import mass_solve
from ..scenario import Scenario
from .allocation import polar_allocation
from .arithmetic import Interval, centred_partial
from .dual import FLOW, Dual, innermost
from .reference import IntervalReference

#: Names of the branch-and-bound variables of the carrier command's derivatives.
CARRIER_VARIABLES = ("t", "we1", "we2", "we3", "we4", "we5", "we6", "wb1", "wb2")
#: Groups of :data:`CARRIER_VARIABLES` each in its unit ball.
CARRIER_BALLS = ((1, 2, 3, 4, 5, 6), (7, 8))
#: Longest time box the carrier bounds start from [s]. Their enclosures are dominated by the
#: time dependence on longer boxes, and one vectorized pass over a thousand boxes costs
#: about three passes over ten.
CARRIER_TIME_PIECE = 0.01


def _rotations(arg, order: int) -> list:
    """``sin^(k)(arg)`` for k = 0..order, exactly: the derivatives cycle (s, c, -s, -c)."""
    s, c = np.sin(arg), np.cos(arg)
    return [(s, c, -s, -c)[k % 4] for k in range(order + 1)]


class IntervalLoop(StateFeedback):
    """The state-feedback loop in error coordinates (module docstring), with the reference
    and the disturbance enclosed over time boxes; the controller's law
    (:meth:`~lrctl.closed_loop.StateFeedback.command`) is inherited and runs on intervals,
    jets and duals unchanged."""

    #: Derivatives of the disturbance the laws read (``sig[0..2]``).
    SIGNAL_ORDER = 2

    def __init__(self, scenario: Scenario, t_final: float):
        super().__init__(scenario, disturbance_known=True)
        self.interval_reference = IntervalReference(scenario.reference, t_final)

    def signals(self, t):
        """``(qd, sig)`` as object arrays of enclosures over the time box ``t`` (an
        :class:`Interval`, or a dual of one): ``qd[k, j]`` the k-th derivative of ``q^d_j``
        (k <= 4), ``sig[k, ch]`` of ``sigma_ch`` (k <= 2)."""
        q = self.interval_reference(t, 4)
        qd = np.empty((5, 3), dtype=object)
        for k in range(5):
            for j in range(3):
                qd[k, j] = q[k][j]
        sig = np.zeros((self.SIGNAL_ORDER + 1, 4), dtype=object)
        for ch, amp, w, phase, offset in self.terms:
            ch = int(ch)
            for k, rot in enumerate(_rotations(w * t + phase, self.SIGNAL_ORDER)):
                sig[k, ch] = sig[k, ch] + amp * w ** k * rot
            sig[0, ch] = sig[0, ch] + offset
        return qd, sig

    def tracking(self, qd, q1, q2, *, order) -> tuple:
        """``(q_ddot^d, e1, e2)``, three entries each: values (order 0) or jets (order 2)."""
        if order == 0:
            return ([qd[2, j] for j in range(3)], [q1[j] - qd[0, j] for j in range(3)],
                    [q2[j] - qd[1, j] for j in range(3)])
        return ([Jet(qd[2, j], qd[3, j], qd[4, j]) for j in range(3)],
                [q1[j] - Jet(qd[0, j], qd[1, j], qd[2, j]) for j in range(3)],
                [q2[j] - Jet(qd[1, j], qd[2, j], qd[3, j]) for j in range(3)])

    def command(self, qd, sig, q1, q2, *, order):
        """``(u1, u3, beta^c)`` of the state-feedback law (6), as
        :meth:`~lrctl.closed_loop.StateFeedback.command` computes them, with the allocation
        in the platform's frame (:func:`~lrctl.intervals.allocation.polar_allocation`: the
        same numbers, enclosures of the carrier command's derivatives 1.3-1.4 times narrower)."""
        ref, e1, e2 = self.tracking(qd, q1, q2, order=order)
        s = [sig[0, j] if order == 0 else Jet(sig[0, j], sig[1, j], sig[2, j]) for j in range(3)]
        k1, k2 = self.k[0], self.k[1]
        v = [ref[j] - k1 * e1[j] - k2 * e2[j] - s[j] for j in range(3)]
        return polar_allocation(q1[2], q2[2], *v, self.p)

    def error_acceleration(self, qd, sig, q1, q2, b1, *, order):
        """``q2'`` of the state-feedback loop at ``beta = beta^c + b1`` in error form
        (module docstring); ``q1``, ``q2``, ``b1`` values (order 0) or jets (order 2)."""
        u1, u3, beta_c = self.command(qd, sig, q1, q2, order=order)
        alpha, p = q1[2], self.p
        half = 0.5 * b1
        step = 2.0 * np.sin(half)
        shifted = beta_c + half
        r0 = -u1 * np.cos(shifted) * step
        r1 = -u1 * np.sin(shifted) * step
        r2 = u1 * p[2] * np.cos(shifted - alpha) * step
        e_beta = mass_solve(alpha, r0, r1, r2, p)
        ref, e1, e2 = self.tracking(qd, q1, q2, order=order)
        k1, k2 = self.k[0], self.k[1]
        return [ref[j] - k1 * e1[j] - k2 * e2[j] + e_beta[j] for j in range(3)]

    def command_derivatives(self, t, q1, q2, b):
        """``(beta^c, beta^c', beta^c'', q2')`` at time ``t`` and state ``(q1, q2,
        beta~ = b)``, exactly along the state-feedback vector field."""
        qd, sig = self.signals(t)
        acc = self.error_acceleration(qd, sig, q1, q2, b[0], order=0)
        q1j = [Jet(q1[j], q2[j], acc[j]) for j in range(3)]
        q2j = [Jet(q2[j], acc[j], 0.0) for j in range(3)]
        jerk = [a.d1 for a in self.error_acceleration(qd, sig, q1j, q2j, Jet(b[0], b[1], 0.0),
                                                      order=2)]
        q2j = [Jet(q2[j], acc[j], jerk[j]) for j in range(3)]
        beta_c = self.command(qd, sig, q1j, q2j, order=2)[2]
        return beta_c.v, beta_c.d1, beta_c.d2, acc

    def flow(self, q2, acc, b) -> list:
        """The closed loop's vector field on ``(q1, q2, beta~)`` (8 entries)."""
        k3, k4 = self.k[2], self.k[3]
        return list(q2) + list(acc) + [b[1], -k3 * b[0] - k4 * b[1]]


class CarrierSpace:
    """``beta^c''`` and ``beta^c'''`` over boxes of :data:`CARRIER_VARIABLES`, and the
    domain's geometry (two unit balls).

    Parameters
    ----------
    scenario : Scenario
    P_e, c_e : ndarray (6, 6), float
        ``Omega_e = {e^T P_e e <= c_e}`` (``e = (e1, e2)``, x y alpha each).
    P_beta, c_beta : ndarray (2, 2), float
        ``Omega_beta``.
    """

    def __init__(self, scenario: Scenario, P_e, c_e: float, P_beta, c_beta: float):
        # The certificate is the model's: the state-feedback loop on [plant], not [true_plant].
        self.loop = IntervalLoop(scenario.with_(true_plant=None), scenario.simulation.t_final)
        self.R_e = np.sqrt(max(c_e, 0.0)) * np.linalg.cholesky(np.linalg.inv(P_e))
        self.R_b = np.sqrt(max(c_beta, 0.0)) * np.linalg.cholesky(np.linalg.inv(P_beta))
        pieces = np.concatenate([time_pieces(a, b) for a, b in self.loop.interval_reference.pieces])
        half = np.array([1.0 if c_e > 0 else 0.0] * 6 + [1.0 if c_beta > 0 else 0.0] * 2)
        self.lo = np.column_stack([pieces[:, 0], np.tile(-half, (len(pieces), 1))])
        self.hi = np.column_stack([pieces[:, 1], np.tile(half, (len(pieces), 1))])

    # ------------------------------------------------------------------ geometry

    def scale(self) -> np.ndarray:
        """Sizes for blind bisection: :data:`CARRIER_TIME_PIECE` in t, the ball elsewhere."""
        return np.concatenate([[CARRIER_TIME_PIECE], np.full(8, 2.0)])

    @staticmethod
    def feasible(lo, hi) -> np.ndarray:
        """False for boxes whose ``w_e`` or ``w_b`` part lies outside its unit ball (exact)."""
        ok = np.ones(lo.shape[0], dtype=bool)
        for group in CARRIER_BALLS:
            near = np.clip(0.0, lo[:, group], hi[:, group])
            ok &= np.einsum("ij,ij->i", near, near) <= 1.0
        return ok

    @staticmethod
    def collapsible(lo, hi) -> np.ndarray:
        """The faces of t always stay in the domain; those of a ball's variables when the
        box's part of that ball is inside it."""
        out = np.ones(lo.shape, dtype=bool)
        for group in CARRIER_BALLS:
            far = np.maximum(np.abs(lo[:, group]), np.abs(hi[:, group]))
            out[:, group] = (np.einsum("ij,ij->i", far, far) <= 1.0)[:, None]
        return out

    @staticmethod
    def project(x) -> np.ndarray:
        """Points with each ball's part scaled into its unit ball."""
        out = x.copy()
        for group in CARRIER_BALLS:
            norm = np.sqrt(np.einsum("ij,ij->i", x[:, group], x[:, group]))
            out[:, group] /= np.maximum(norm, 1.0)[:, None]
        return out

    # ------------------------------------------------------------------ the functions

    def state(self, x):
        """``(t, q1, q2, beta~)`` at the point ``(t, w_e, w_b)`` of the variables."""
        t = x[0]
        e = _lower_times(self.R_e, x[1:7])
        b = _lower_times(self.R_b, x[7:9])
        q = self.loop.interval_reference(t, 1)
        return t, [q[0][j] + e[j] for j in range(3)], [q[1][j] + e[3 + j] for j in range(3)], b

    def second(self, x):
        """``beta^c''`` over boxes of :data:`CARRIER_VARIABLES`."""
        t, q1, q2, b = self.state(x)
        beta_c, _, second, _ = self.loop.command_derivatives(t, q1, q2, b)
        return _cut_guard(second, beta_c)

    def third(self, x):
        """``beta^c'''`` along the state-feedback vector field over boxes of
        :data:`CARRIER_VARIABLES`."""
        t, q1, q2, b = self.state(x)
        acc = self.loop.command_derivatives(t, q1, q2, b)[3]
        z = [Dual(v, dv, FLOW) for v, dv in zip(q1 + q2 + b, self.loop.flow(q2, acc, b))]
        beta_c, _, second, _ = self.loop.command_derivatives(Dual(t, 1.0, FLOW), z[0:3], z[3:6],
                                                             z[6:8])
        return _cut_guard(second.d, beta_c)

    def jerk_gradient(self, x, group, shift=None) -> tuple:
        """``|(D_i beta^c''')_(i in group) - shift|`` over boxes of :data:`CARRIER_VARIABLES`.

        Each partial derivative by its mean-value form (:func:`centred_partial`: second
        derivatives by nested duals), then the Euclidean norm of the shifted vector. On
        certifiable.toml the gradient varies by parts in 10^4 of its size over a time box
        while its natural enclosure is some 6 % wide (the dependency of a long formula over
        a thin domain), so the mean-value form is tens of times narrower on the same boxes.

        Parameters
        ----------
        x : list of Interval
        group : sequence of int
            The variables of the gradient (one of :data:`CARRIER_BALLS`).
        shift : array_like, optional
            Subtracted from the gradient before the norm (``len(group)`` entries; default 0).

        Returns
        -------
        enclosure : Interval
        smear : ndarray (n, 9)
            Summed over the partials: how much each variable widens them (the branch and
            bound bisects the largest).
        slope : ndarray (2, n, 9)
            nan: a norm has no sign to keep a face by.
        """
        shift = np.zeros(len(group)) if shift is None else np.asarray(shift, dtype=float)
        n = x[0].lo.size
        total = Interval(np.zeros(n))
        smear = np.zeros((n, len(x)))
        for k, i in enumerate(group):
            d, part, _ = centred_partial(self.third, x, i, balls=CARRIER_BALLS)
            total = total + (d - float(shift[k])).square()
            smear = smear + part
        return total.sqrt(), smear, np.full((2, n, len(x)), np.nan)


def time_pieces(a: float, b: float, piece: float = CARRIER_TIME_PIECE) -> np.ndarray:
    """``[a, b]`` cut into pieces of at most ``piece`` [s], rows ``(lo, hi)``; the edges are
    shared and the last is ``b`` itself (a box must not leave its segment)."""
    edges = np.linspace(a, b, max(1, int(np.ceil((b - a) / piece))) + 1)
    edges[0], edges[-1] = a, b
    return np.column_stack([edges[:-1], edges[1:]])


def _lower_times(R: np.ndarray, w) -> list:
    """``R w`` for lower-triangular R, entry by entry (no product with a zero entry)."""
    return [sum((w[j] * float(R[i, j]) for j in range(1, i + 1)), w[0] * float(R[i, 0]))
            for i in range(R.shape[0])]


def _cut_guard(value, beta_c):
    """``value`` made unbounded on boxes where ``beta^c = atan2(...)`` may touch its branch
    cut (the interval atan2 then returns ``[-pi, pi]``): the derivative formulas of the jets
    hold only where the angle is continuous."""
    b = innermost(beta_c)
    jump = (b.lo <= -np.pi) | (b.hi >= np.pi)
    if not np.any(jump):
        return value
    return _unbounded(value, jump)


def _unbounded(value, where):
    if isinstance(value, Dual):
        return Dual(_unbounded(value.v, where), _unbounded(value.d, where), value.level)
    v = Interval.lift(value)
    return Interval(np.where(where, -np.inf, v.lo), np.where(where, np.inf, v.hi))
