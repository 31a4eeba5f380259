"""The reference trajectory enclosed over intervals of time (part of :mod:`lrctl.intervals`).

The bounds cover every ``t`` in ``[0, t_final]``, not the points of a grid: time is one of
the branch and bound's variables, and :class:`IntervalReference` encloses ``q^d`` and its
derivatives over a time box.
"""

from __future__ import annotations

import math

import numpy as np

from ..reference import ReferenceTrajectory
from .arithmetic import Interval
from .dual import Dual

#: Longest time box a branch and bound starts from [s]: the reference moves on a ~1 s scale,
#: and a box without a derivative bound (its u1 enclosure touching 0) is bisected blindly.
TIME_PIECE = 1.0
#: Time boxes whose enclosures :class:`IntervalReference` keeps (see its ``_memo``).
_MEMO_SIZE = 8


class IntervalReference:
    """Enclosures of the reference ``q^d`` and its derivatives over intervals of time.

    The same polynomial segments as :class:`lrctl.reference.ReferenceTrajectory` (its
    coefficient table holds small integers, exact in floating point), evaluated in interval
    arithmetic. A time box must not straddle a segment boundary: :attr:`pieces` (each
    segment cut into pieces of at most :data:`TIME_PIECE`) are the boxes to start a branch
    and bound from, and bisection keeps every box inside one of them. After the last segment
    the pose is held (derivatives 0).

    Parameters
    ----------
    reference : lrctl.scenario.Reference
    t_final : float
        End of the horizon [s].
    """

    def __init__(self, reference, t_final: float):
        self.starts, self.deltas, self.t0, self.table = ReferenceTrajectory(reference).arrays
        n = self.starts.shape[0]
        cuts = [0.0] + [float(c) for c in self.t0[1:] if 0.0 < c < t_final] + [float(t_final)]
        pieces = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b > a:
                k = max(1, int(np.ceil((b - a) / TIME_PIECE)))
                edges = np.linspace(a, b, k + 1)
                edges[-1] = b
                pieces += list(zip(edges[:-1], edges[1:]))
        self.pieces = np.array(pieces)
        self._n = n
        # The last few enclosures, by the identity of their time box: the mean-value form
        # evaluates a function once per variable on the same time box (only the seeded
        # variable changes), and the reference is most of the cost of each pass. The entry
        # holds the box itself, so its id cannot be reused while it is cached.
        self._memo = {}

    def __call__(self, t, order: int) -> list:
        """``out[k][j]``: enclosure of ``d^k q^d_j / dt^k`` over ``t`` for ``k <= order``.

        ``t`` is an :class:`Interval`, or a :class:`~lrctl.intervals.dual.Dual` of one (its
        ``d`` the rate of the time variable; a dual of duals for several directions): then
        each entry is a dual whose ``d`` is the next derivative of the reference times
        ``t.d``, which is what a mean-value enclosure in the time direction, or a derivative
        along the flow, needs.
        """
        if isinstance(t, Dual):
            q = self(t.v, order + 1)
            return [[Dual(q[k][j], q[k + 1][j] * t.d, t.level) for j in range(3)]
                    for k in range(order + 1)]
        hit = self._memo.get(id(t))
        if hit is not None and hit[0] is t and hit[1] >= order:
            return hit[2][:order + 1]
        out = self._enclose(t, order)
        if len(self._memo) >= _MEMO_SIZE:
            self._memo.clear()
        self._memo[id(t)] = (t, order, out)
        return out

    def _enclose(self, t: Interval, order: int) -> list:
        seg = np.searchsorted(self.t0, t.mid, side="right") - 1
        held = seg >= self._n
        seg = np.clip(seg, 0, self._n - 1)
        t_start = self.t0[seg]
        T = self.t0[seg + 1] - t_start
        tau = (t - t_start) / T
        # Centred (Taylor) form: s(tau) = sum_i a_i h^i with h = tau - tau_m in [-r, r] and
        # a_i = s^(i)(tau_m)/i!, enclosed by repeated synthetic division at the point tau_m;
        # then s^(k)(tau) = sum_i a_(i+k) (i+k)!/i! h^i (integer factors, exact). Much
        # tighter than Horner's rule on tau itself for a wide box.
        tau_m = Interval(tau.mid)
        h = tau - tau_m
        coeffs = [Interval(np.full_like(t.lo, c)) for c in self.table[0]]
        taylor = []
        while coeffs:
            acc = Interval(np.zeros_like(t.lo))
            quotient = []
            for c in reversed(coeffs):
                acc = acc * tau_m + c
                quotient.append(acc)
            taylor.append(quotient[-1])
            coeffs = list(reversed(quotient[:-1]))
        out = []
        inv_T = Interval(1.0)
        for k in range(order + 1):
            s = Interval(np.zeros_like(t.lo))
            for i in range(len(taylor) - 1 - k, -1, -1):
                s = s * h + taylor[i + k] * float(math.perm(i + k, k))
            row = []
            for j in range(3):
                value = s * inv_T * self.deltas[seg, j]
                if k == 0:
                    value = value + self.starts[seg, j]
                    final = self.starts[-1, j] + self.deltas[-1, j]
                    row.append(Interval(np.where(held, final, value.lo),
                                        np.where(held, final, value.hi)))
                else:
                    row.append(Interval(np.where(held, 0.0, value.lo), np.where(held, 0.0, value.hi)))
            out.append(row)
            inv_T = inv_T / T
        return out
