"""Vectorized branch and bound over boxes (part of :mod:`lrctl.intervals`).

:func:`maximize`
    Vectorized branch and bound: the boxes of largest upper bound are bisected along their
    widest (relative) side, the upper bound is the largest over the live boxes (sound at any
    stopping point), the lower bound the best value at a feasible box centre (a point of the
    domain, so a genuine lower bound on the supremum).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .arithmetic import Interval


@dataclass(frozen=True)
class Maximum:
    """Outcome of :func:`maximize`.

    Attributes
    ----------
    upper : float
        Proven: the function does not exceed it on the feasible part of the box.
    lower : float
        Attained (up to rounding, from below) at ``argmax``, a feasible point; ``-inf`` when
        no box centre was found feasible.
    argmax : tuple of float
    evaluations : int
        Boxes evaluated.
    converged : bool
        ``upper - lower <= max(atol, rtol |lower|)`` was reached within the budget, or
        ``upper <= enough`` (the bound is as good as the caller needs).
    stopped : str
        Why the search stopped: ``"converged"``, ``"enough"``, ``"exceeded"`` (a point beat
        the caller's ``beyond``), ``"boxes"`` (the box budget) or ``"time"`` (the wall-clock
        budget).
    """

    upper: float
    lower: float
    argmax: tuple
    evaluations: int
    converged: bool
    stopped: str = "converged"

    @property
    def gap(self) -> float:
        return self.upper - self.lower


def maximize(f: Callable[[list], Interval], lo, hi, *,
             feasible: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
             contract: Callable[[np.ndarray, np.ndarray], tuple] | None = None,
             project: Callable[[np.ndarray], np.ndarray] | None = None,
             collapsible: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
             scale=None, rtol: float = 1e-3, atol: float = 0.0, max_evaluations: int = 200_000,
             max_seconds: float | None = None, enough: float | None = None,
             beyond: float | None = None, batch: int = 1024) -> Maximum:
    """Bound ``sup f`` over a box (or a union of boxes) by branch and bound.

    Parameters
    ----------
    f : callable
        ``f(x) -> Interval``: ``x`` is a list of one :class:`Interval` per variable, each of
        shape (n,) for n boxes; the result, of shape (n,), must enclose ``f`` over each box.
        It may return ``(Interval, smear)`` as :func:`centred` does; a box is then bisected
        along its side of largest smear, otherwise along its widest side relative to the
        search box.
    lo, hi : array_like, shape (d,) or (k, d)
        The search box, or k initial boxes (e.g. one per segment of the reference).
    feasible : callable, optional
        ``feasible(lo, hi) -> bool array``: False only for boxes proven to hold no point of
        the domain (they are dropped). Default: every box is feasible.
    project : callable, optional
        ``project(x) -> x'`` maps points (n, d) of the search box to points of the domain (the
        lower bound evaluates ``f`` there, so it is attained). Default: the identity, when
        every point of the box is in the domain.
    collapsible : callable, optional
        ``collapsible(lo, hi) -> bool array (n, d)``: True where each face ``x_i = lo_i`` and
        ``x_i = hi_i`` of the box lies in the domain wherever the box does (always, for a
        variable the domain constrains by an interval only). There, a derivative of one sign
        on the box (from :func:`centred`) reduces the box to one face. Default: never.
    scale : array_like, shape (d,), optional
        Size on which each variable matters: a box without a derivative bound is bisected
        along its side widest relative to it. Default: the search box.
    rtol, atol : float
        Stop when ``upper - lower <= max(atol, rtol |lower|)``.
    max_evaluations : int
        Budget of box evaluations; the upper bound is sound whenever it stops.
    max_seconds : float, optional
        Wall-clock budget, checked between rounds (a safety net: the result then depends on
        the machine's speed, so callers that store results set the box budget to bind first).
    enough : float, optional
        Stop as soon as the upper bound is at most this (the caller only needs to know that
        ``sup f <= enough``, e.g. the other side of a ``sup |f|``).
    beyond : float, optional
        Stop as soon as a point of the domain has ``f > beyond``: the caller needs
        ``sup f <= beyond``, which that point disproves (stopped ``"exceeded"``).
    batch : int
        Boxes bisected per round.
    """
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    if lo.shape != hi.shape or np.any(hi < lo):
        raise ValueError("maximize: lo and hi must have the same shape and lo <= hi")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _maximize(f, lo, hi, feasible, contract, project, collapsible, scale, rtol, atol,
                         max_evaluations, max_seconds, enough, beyond, batch)


def _maximize(f, lo, hi, feasible, contract, project, collapsible, scale, rtol, atol, max_evaluations,
              max_seconds, enough, beyond, batch):
    start = time.perf_counter()
    if scale is None:
        scale = hi.max(axis=0) - lo.min(axis=0)
    scale = np.asarray(scale, dtype=float)
    scale = np.where(scale > 0, scale, 1.0)
    feasible = feasible or (lambda a, b: np.ones(a.shape[0], dtype=bool))
    project = project or (lambda x: x)
    collapsible = collapsible or (lambda a, b: np.zeros(a.shape, dtype=bool))

    def bound(a, b):
        if contract is not None:
            a, b = contract(a, b)
            keep = np.all(a <= b, axis=1)
            a, b = a[keep], b[keep]
        keep = feasible(a, b)
        a, b = a[keep], b[keep]
        if not a.shape[0]:
            empty = np.zeros(0)
            return a, b, empty, np.zeros((0, lo.shape[1]))
        out = f([Interval(a[:, j], b[:, j]) for j in range(a.shape[1])])
        if isinstance(out, tuple):
            enclosure, smear, slope = out
            # Monotonicity: where f increases (decreases) in x_i on the whole box, its
            # maximum over the box sits on the face x_i = hi (lo); keep that face, if the
            # face is still part of the domain. The upper bound of the box covers it.
            faces = collapsible(a, b)
            rising = faces & (slope[0] >= 0.0)
            falling = faces & (slope[1] <= 0.0) & ~rising
            a = np.where(rising, b, a)
            b = np.where(falling, a, b)
        else:
            enclosure, smear = out, (b - a) / scale
        smear = np.where(b > a, smear, -1.0)
        blind = np.isnan(smear).any(axis=1)
        smear[blind] = np.where(b > a, (b - a) / scale, -1.0)[blind]
        up = np.where(np.isnan(enclosure.hi), np.inf, enclosure.hi)
        return a, b, up, smear

    centre0 = 0.5 * (lo.min(axis=0) + hi.max(axis=0))

    def centres(a, b):
        # Each box's centre and its vertex farthest from the search box's centre (extremes
        # of these functions often sit on the boundary, e.g. at a vertex of Sigma).
        c = project(np.concatenate([0.5 * (a + b), np.where(a + b >= 2.0 * centre0, b, a)]))
        out = f([Interval(c[:, j]) for j in range(c.shape[1])])
        val = (out[0] if isinstance(out, tuple) else out).lo
        val = np.where(np.isnan(val), -np.inf, val)
        i = int(np.argmax(val))
        return float(val[i]), tuple(float(v) for v in c[i])

    a, b, up, smear = bound(lo, hi)
    evaluations = lo.shape[0]
    best, arg = centres(a, b)
    stopped = "converged"
    while a.shape[0]:
        top = float(up.max())
        if top - best <= max(atol, rtol * abs(best)):
            break
        if enough is not None and top <= enough:
            stopped = "enough"
            break
        if beyond is not None and best > beyond:
            stopped = "exceeded"
            break
        if evaluations >= max_evaluations:
            stopped = "boxes"
            break
        if max_seconds is not None and time.perf_counter() - start > max_seconds:
            stopped = "time"
            break
        # Drop the boxes that cannot hold the maximum, split the most promising ones along
        # the side that widens their enclosure most.
        alive = up >= best
        a, b, up, smear = a[alive], b[alive], up[alive], smear[alive]
        order = np.argsort(-up)
        pick, rest = order[:batch], order[batch:]
        pa, pb = a[pick], b[pick]
        axis = np.argmax(smear[pick], axis=1)
        rows = np.arange(pa.shape[0])
        cut = 0.5 * (pa[rows, axis] + pb[rows, axis])
        la, lb = pa.copy(), pb.copy()
        lb[rows, axis] = cut
        ra, rb = pa.copy(), pb.copy()
        ra[rows, axis] = cut
        ca, cb, cup, csmear = bound(np.concatenate([la, ra]), np.concatenate([lb, rb]))
        evaluations += 2 * pa.shape[0]
        value, where = centres(ca, cb)
        if value > best:
            best, arg = value, where
        a = np.concatenate([a[rest], ca])
        b = np.concatenate([b[rest], cb])
        up = np.concatenate([up[rest], cup])
        smear = np.concatenate([smear[rest], csmear])
    upper = float(up.max()) if up.size else -np.inf
    converged = bool(upper - best <= max(atol, rtol * abs(best)))
    if converged:
        stopped = "converged"
    return Maximum(upper=upper, lower=best, argmax=arg or (), evaluations=int(evaluations),
                   converged=converged or stopped == "enough", stopped=stopped)


def ball_contract(lo, hi, groups) -> tuple:
    """Boxes shrunk to the bounding box of their part inside unit balls (exact, outward).

    For each group of variables constrained to ``|w| <= 1``, a point of the box in the ball
    has ``w_i^2 <= 1 - sum_{j != i} min_box w_j^2``, so each side is clipped to
    ``[-r_i, r_i]`` with that radius (rounded up); a box whose nearest point lies outside
    the ball gets ``lo > hi`` (empty). Without it a box straddling the sphere keeps its
    corners, up to ``sqrt(k)`` away from the centre, where a function may be far from its
    values on the ball.

    Parameters
    ----------
    lo, hi : ndarray (n, d)
    groups : sequence of sequences of int

    Returns
    -------
    (lo, hi) : ndarrays (n, d), new arrays
    """
    lo, hi = lo.copy(), hi.copy()
    for group in groups:
        g = list(group)
        for _ in range(2):
            a, b = lo[:, g], hi[:, g]
            near = np.where(a > 0.0, a, np.where(b < 0.0, -b, 0.0))
            near2 = near * near * (1.0 - 2.0 ** -48)  # rounded down, with its sums below
            for k, i in enumerate(g):
                # 1 - (the others' squares), within 4e-16 absolute: the margin below covers it
                room = 1.0 - np.delete(near2, k, axis=1).sum(axis=1)
                radius = np.sqrt(np.maximum(room, 0.0) + _ROOM_SLACK) * (1.0 + 2.0 ** -50)
                radius = np.where(room < -_ROOM_SLACK, -np.inf, radius)
                lo[:, i] = np.maximum(lo[:, i], -radius)
                hi[:, i] = np.minimum(hi[:, i], radius)
    return lo, hi


#: Absolute slack of :func:`ball_contract`'s ``1 - sum w_j^2`` (a few ulps of 1).
_ROOM_SLACK = 1e-15
