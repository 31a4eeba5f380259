"""Reference trajectory q^d(t) (paper §V) and the disturbance signals.

A segment moves the pose from ``start`` to ``target`` in ``T`` seconds along
``start + (target - start) s(t/T)``, where ``s`` is the rest-to-rest polynomial of degree
``2r + 1`` with ``s(0) = 0``, ``s(1) = 1`` and derivatives ``1..r`` zero at both ends:
``s(tau) = tau^(r+1) sum_{j=0}^{r} C(r+j, j) (1 - tau)^j``. The paper's reference is
``r = 4`` (9th order).

Erratum: the paper asks for a 9th-order polynomial with derivatives 1-5 zero at both ends.
That is 12 conditions on 10 coefficients; degree 9 can zero derivatives 1-4 only (its 5th
derivative jumps at the ends of a segment). ``zero_derivatives = 5`` gives degree 11.

Segments chain: each starts where the previous one ended. Before ``t = 0`` and after the
last segment the pose is held.
"""

from __future__ import annotations

from math import comb

import numpy as np
from .jit import njit, register_jitable
from numpy.polynomial import polynomial as P

#: Derivatives of q^d that are evaluated (the flatness map needs the 4th, beta^d''' the 5th).
N_DERIVATIVES = 5


def rest_to_rest_coefficients(r: int) -> np.ndarray:
    """Monomial coefficients (low to high) of the normalized rest-to-rest polynomial s."""
    one_minus = np.array([1.0, -1.0])
    total = np.zeros(1)
    for j in range(r + 1):
        total = P.polyadd(total, comb(r + j, j) * P.polypow(one_minus, j))
    return P.polymul(np.eye(r + 2)[r + 1], total)


def derivative_table(r: int) -> np.ndarray:
    """Rows k = 0..5: coefficients of d^k s / d tau^k, zero-padded to a common length."""
    coeffs = rest_to_rest_coefficients(r)
    table = np.zeros((N_DERIVATIVES + 1, coeffs.size))
    for k in range(N_DERIVATIVES + 1):
        d = P.polyder(coeffs, k) if k else coeffs
        table[k, : d.size] = d
    return table


class ReferenceTrajectory:
    """Compiled-kernel data of a :class:`lrctl.scenario.Reference`.

    Attributes
    ----------
    starts : ndarray (n, 3)
        Pose at the start of each segment.
    deltas : ndarray (n, 3)
        Target minus start of each segment.
    t0 : ndarray (n + 1,)
        Segment boundaries in time, ``t0[0] = 0``.
    table : ndarray (6, degree + 1)
        :func:`derivative_table` of the normalized polynomial.
    """

    def __init__(self, reference):
        starts, deltas = [], []
        pose = np.array(reference.start, dtype=float)
        for seg in reference.segments:
            target = np.array(seg.target, dtype=float)
            starts.append(pose)
            deltas.append(target - pose)
            pose = target
        self.starts = np.array(starts)
        self.deltas = np.array(deltas)
        self.t0 = np.concatenate([[0.0], np.cumsum([s.duration for s in reference.segments])])
        self.table = derivative_table(reference.zero_derivatives)
        self._every_order = self.packed()

    @property
    def arrays(self):
        return self.starts, self.deltas, self.t0, self.table

    def packed(self, orders: int = N_DERIVATIVES + 1) -> np.ndarray:
        """The four arrays in one (what the compiled kernels read, :func:`packed_sizes`):
        ``[n, ncoef, orders]``, then ``t0``, ``starts``, ``deltas`` and the first ``orders``
        rows of ``table``, flattened. One array rather than four because numba
        reference-counts each array at each call that passes it on, and the closed loop's
        right-hand side passes the reference at every evaluation."""
        n, ncoef = self.starts.shape[0], self.table.shape[1]
        return np.concatenate([[float(n), float(ncoef), float(orders)], self.t0, self.starts.ravel(),
                               self.deltas.ravel(), self.table[:orders].ravel()])

    def __call__(self, t) -> np.ndarray:
        """Derivatives 0..5 of q^d at ``t``: shape (6, 3), or (len(t), 6, 3) for an array."""
        if np.ndim(t) == 0:
            return reference_derivatives(float(t), self._every_order)
        return reference_series(np.ascontiguousarray(t, dtype=float), self._every_order)


@register_jitable
def packed_sizes(ref):
    """``(n, ncoef, orders, starts, deltas, table)`` of a :meth:`ReferenceTrajectory.packed`
    array: its segments, polynomial coefficients and derivative orders, and where its
    starts, deltas and table begin (``t0`` begins at 3)."""
    n, ncoef, orders = int(ref[0]), int(ref[1]), int(ref[2])
    starts = 3 + n + 1
    return n, ncoef, orders, starts, starts + 3 * n, starts + 6 * n


@register_jitable
def reference_segment(t, ref, n):
    """``(i, tau, T)``: the segment ``i`` of the packed reference ``ref`` (``n`` segments)
    that contains ``t`` (``t0[0] < t < t0[n]``), the normalized time ``tau`` in it and its
    duration ``T``."""
    i = 0
    while t >= ref[3 + i + 1]:
        i += 1
    T = ref[3 + i + 1] - ref[3 + i]
    return i, (t - ref[3 + i]) / T, T


@register_jitable
def normalized_derivative(ref, table, ncoef, k, tau):
    """``s^(k)(tau)``, derivative ``k`` of the normalized polynomial (its coefficients at
    ``ref[table + k ncoef:]``), by Horner's rule."""
    s = 0.0
    for c in range(ncoef - 1, -1, -1):
        s = s * tau + ref[table + k * ncoef + c]
    return s


@njit(cache=True)
def reference_derivatives(t, ref):
    """Derivatives of q^d at time t as an array (orders, 3) from the packed reference
    ``ref`` (:meth:`ReferenceTrajectory.packed`; orders 0..5 unless packed with fewer)."""
    n, ncoef, orders, starts, deltas, table = packed_sizes(ref)
    out = np.zeros((orders, 3))
    if t <= ref[3]:
        for j in range(3):
            out[0, j] = ref[starts + j]
        return out
    if t >= ref[3 + n]:
        for j in range(3):
            out[0, j] = ref[starts + 3 * (n - 1) + j] + ref[deltas + 3 * (n - 1) + j]
        return out
    i, tau, T = reference_segment(t, ref, n)
    scale = 1.0
    for k in range(orders):
        s = normalized_derivative(ref, table, ncoef, k, tau)
        for j in range(3):
            out[k, j] = ref[deltas + 3 * i + j] * s * scale
        scale /= T
    for j in range(3):
        out[0, j] += ref[starts + 3 * i + j]
    return out


@register_jitable
def reference_triples(t, ref):
    """``(q^d, q^d', q^d'')`` at ``t``, each a triple: the first three rows of
    :func:`reference_derivatives`, the same numbers, without allocating an array (the
    closed loop evaluates this at every call of its right-hand side)."""
    n, ncoef, _, starts, deltas, table = packed_sizes(ref)
    zero = (0.0, 0.0, 0.0)
    if t <= ref[3]:
        return (ref[starts], ref[starts + 1], ref[starts + 2]), zero, zero
    if t >= ref[3 + n]:
        a, b = starts + 3 * (n - 1), deltas + 3 * (n - 1)
        return (ref[a] + ref[b], ref[a + 1] + ref[b + 1], ref[a + 2] + ref[b + 2]), zero, zero
    i, tau, T = reference_segment(t, ref, n)
    s0 = normalized_derivative(ref, table, ncoef, 0, tau)
    s1 = normalized_derivative(ref, table, ncoef, 1, tau)
    s2 = normalized_derivative(ref, table, ncoef, 2, tau)
    scale1 = 1.0 / T
    scale2 = scale1 / T
    a, b = starts + 3 * i, deltas + 3 * i
    d0, d1, d2 = ref[b], ref[b + 1], ref[b + 2]
    return ((d0 * s0 * 1.0 + ref[a], d1 * s0 * 1.0 + ref[a + 1], d2 * s0 * 1.0 + ref[a + 2]),
            (d0 * s1 * scale1, d1 * s1 * scale1, d2 * s1 * scale1),
            (d0 * s2 * scale2, d1 * s2 * scale2, d2 * s2 * scale2))


@njit(cache=True)
def reference_series(ts, ref):
    """:func:`reference_derivatives` at every time of ``ts``: shape (len(ts), orders, 3),
    one compiled loop (a Python loop over the samples cost more than the simulation)."""
    out = np.empty((ts.shape[0], int(ref[2]), 3))
    for i in range(ts.shape[0]):
        out[i] = reference_derivatives(ts[i], ref)
    return out


@njit(cache=True)
def disturbance_series(ts, terms, order):
    """:func:`disturbance_derivatives` at every time of ``ts``: shape (order + 1, 4, len(ts))."""
    out = np.empty((order + 1, 4, ts.shape[0]))
    for i in range(ts.shape[0]):
        out[:, :, i] = disturbance_derivatives(ts[i], terms, order)
    return out


@register_jitable
def disturbance_term(amp, wk, w, ph, t, k):
    """Derivative ``k`` of one term ``amp sin(w t + ph)`` without its offset (``wk = w^k``)."""
    return amp * wk * np.sin(w * t + ph + 0.5 * np.pi * k)


@njit(cache=True)
def disturbance_derivatives(t, terms, order):
    """Derivatives 0..order of ``(sigma_x, sigma_y, sigma_alpha, sigma_beta)`` at t.

    ``terms`` rows are ``(channel, amplitude, omega, phase, offset)`` and each term is
    ``amplitude sin(omega t + phase) + offset``; returns an array (order + 1, 4).
    """
    out = np.zeros((order + 1, 4))
    for r in range(terms.shape[0]):
        ch = int(terms[r, 0])
        amp, w, ph, off = terms[r, 1], terms[r, 2], terms[r, 3], terms[r, 4]
        out[0, ch] += off
        wk = 1.0
        for k in range(order + 1):
            out[k, ch] += disturbance_term(amp, wk, w, ph, t, k)
            wk *= w
    return out


@register_jitable
def disturbance_values(t, terms):
    """``(sigma_x, sigma_y, sigma_alpha, sigma_beta)`` at t: row 0 of
    :func:`disturbance_derivatives`, the same numbers, without allocating an array (the
    closed loop evaluates this at every call of its right-hand side)."""
    s0 = s1 = s2 = s3 = 0.0
    for r in range(terms.shape[0]):
        ch = int(terms[r, 0])
        off, term = terms[r, 4], disturbance_term(terms[r, 1], 1.0, terms[r, 2], terms[r, 3], t, 0)
        # (sum + offset) + term: disturbance_derivatives' order of additions.
        if ch == 0:
            s0 = s0 + off + term
        elif ch == 1:
            s1 = s1 + off + term
        elif ch == 2:
            s2 = s2 + off + term
        else:
            s3 = s3 + off + term
    return s0, s1, s2, s3
