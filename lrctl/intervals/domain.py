"""The proof's domain and the variables of the allocation over it (part of
:mod:`lrctl.intervals`): :class:`ProofDomain`, the compact set the suprema run over, and
:class:`CommandSpace`, the few variables the allocation (6) depends on there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..exceptions import ConfigError
from ..scenario import Scenario
from .allocation import polar_allocation, polar_parts
from .arithmetic import Interval
from .branch_and_bound import ball_contract
from .dual import innermost
from .reference import TIME_PIECE, IntervalReference


@dataclass(frozen=True)
class ProofDomain:
    """The compact set of paper §IV-A the suprema run over.

    ``[0, t_final] x Omega_e x {|beta~1| <= delta} x Sigma`` with
    ``Omega_e = {e : e^T P_e e <= c_e}`` and Sigma the box of declared bounds of sigma_q
    (:meth:`lrctl.scenario.Disturbance.bound`).

    Attributes
    ----------
    P_e : ndarray (6, 6)
        Symmetric positive definite.
    c_e : float
        Level of Omega_e, >= 0 (0: the reference itself, ``e = 0``).
    delta : float
        Bound on ``|beta~1|`` [rad], in ``(0, pi/2)``.
    force_error_max : float or None
        Largest ``|tau^c-hat - tau^c|`` the saturation allows [N, N, N m]: the range of the
        attitude allocation's K_c. None: K_c is not bounded.
    P_beta : ndarray (2, 2) or None
        ``Omega_beta = {beta~^T P_beta beta~ <= c_beta}``, symmetric positive definite: the
        domain of the carrier command's derivatives (:mod:`lrctl.intervals.carrier`). None:
        they are not bounded.
    c_beta : float
        Level of Omega_beta, >= 0.
    """

    P_e: np.ndarray
    c_e: float
    delta: float
    force_error_max: float | None = None
    P_beta: np.ndarray | None = None
    c_beta: float = 0.0

    def __post_init__(self):
        P = np.array(self.P_e, dtype=float)
        if P.shape != (6, 6):
            raise ConfigError("P_e", f"has shape {P.shape}; allowed: (6, 6)")
        if not np.allclose(P, P.T, rtol=1e-10, atol=0.0) or np.linalg.eigvalsh(0.5 * (P + P.T))[0] <= 0:
            raise ConfigError("P_e", "is not symmetric positive definite")
        object.__setattr__(self, "P_e", 0.5 * (P + P.T))
        if not (math.isfinite(self.c_e) and self.c_e >= 0):
            raise ConfigError("c_e", f"{self.c_e!r} is not allowed; allowed: a finite number >= 0")
        if not (math.isfinite(self.delta) and 0 < self.delta < math.pi / 2):
            raise ConfigError("delta", f"{self.delta!r} is not allowed; allowed: 0 < delta < pi/2 rad")
        if self.force_error_max is not None and not (
                math.isfinite(self.force_error_max) and self.force_error_max >= 0):
            raise ConfigError("force_error_max", f"{self.force_error_max!r} is not allowed; "
                              "allowed: a finite number >= 0 (N) or None")
        object.__setattr__(self, "c_e", float(self.c_e))
        object.__setattr__(self, "delta", float(self.delta))
        if self.P_beta is not None:
            Pb = np.array(self.P_beta, dtype=float)
            if Pb.shape != (2, 2) or not np.allclose(Pb, Pb.T, rtol=1e-10, atol=0.0) \
                    or np.linalg.eigvalsh(0.5 * (Pb + Pb.T))[0] <= 0:
                raise ConfigError("P_beta", "is not a symmetric positive definite 2x2 matrix")
            object.__setattr__(self, "P_beta", 0.5 * (Pb + Pb.T))
        if not (math.isfinite(self.c_beta) and self.c_beta >= 0):
            raise ConfigError("c_beta", f"{self.c_beta!r} is not allowed; allowed: a finite number >= 0")
        object.__setattr__(self, "c_beta", float(self.c_beta))

    def key(self) -> dict:
        key = {"P_e": self.P_e.tolist(), "c_e": self.c_e, "delta": self.delta,
               "force_error_max": self.force_error_max}
        if self.P_beta is not None:
            key.update(P_beta=self.P_beta.tolist(), c_beta=self.c_beta)
        return key


#: Names of the branch-and-bound variables of the attitude allocation's inputs.
COMMAND_VARIABLES = ("t", "w1", "w2", "w3", "w4", "sigma_x", "sigma_y", "sigma_alpha")
#: The columns of ``w`` among :data:`COMMAND_VARIABLES` (the unit ball).
COMMAND_BALL = (1, 2, 3, 4)


class CommandSpace:
    """The variables the allocation (6) depends on, over the domain, and their geometry.

    ``tau^c = M(alpha) v + C q2 q2 + G`` depends on the error only through
    ``alpha = alpha^d + e1_alpha``, ``alpha_dot = alpha_dot^d + e2_alpha`` and
    ``v = q_ddot^d - k1 e1 - k2 e2 - sigma_q``, i.e. through
    ``z = S e = (e1_alpha, e2_alpha, k1 e1_x + k2 e2_x, k1 e1_y + k2 e2_y)`` (the alpha entry
    of ``k1 e1 + k2 e2`` is a combination of the first two). The image of Omega_e is the
    ellipsoid ``{z : z^T G^-1 z <= c_e}``, ``G = S P_e^-1 S^T``, which is
    ``z = sqrt(c_e) R w`` with ``G = R R^T`` (Cholesky) and ``|w| <= 1``. The variables are
    :data:`COMMAND_VARIABLES`: ``t``, ``w`` in ``[-1, 1]^4`` (a box proven outside the unit
    ball, ``min |w| > 1``, is dropped: an exact test) and ``sigma_q`` in its box of declared
    bounds.
    """

    def __init__(self, scenario: Scenario, domain: ProofDomain):
        self.scenario, self.domain = scenario, domain
        self.p = scenario.plant.as_array()
        g = scenario.gains
        self.k1, self.k2 = g.k1, g.k2
        S = np.zeros((4, 6))
        S[0, 2] = S[1, 5] = 1.0
        S[2, 0], S[2, 3] = g.k1, g.k2
        S[3, 1], S[3, 4] = g.k1, g.k2
        G = S @ np.linalg.inv(domain.P_e) @ S.T
        self.R = np.sqrt(domain.c_e) * np.linalg.cholesky(0.5 * (G + G.T))
        self.sigma = np.array([scenario.disturbance.bound(ch) for ch in ("x", "y", "alpha")])
        self.reference = IntervalReference(scenario.reference, scenario.simulation.t_final)
        w = 1.0 if domain.c_e > 0 else 0.0
        half = np.array([w, w, w, w, *self.sigma])
        pieces = self.reference.pieces
        self.lo = np.column_stack([pieces[:, 0], np.tile(-half, (len(pieces), 1))])
        self.hi = np.column_stack([pieces[:, 1], np.tile(half, (len(pieces), 1))])
        self._centre = None

    def scale(self) -> np.ndarray:
        """Sizes for blind bisection: :data:`TIME_PIECE` / 10 in t, the whole range elsewhere
        (the reference moves the command more than any other variable)."""
        return np.concatenate([[TIME_PIECE / 10.0], self.hi[0, 1:] - self.lo[0, 1:]])

    @staticmethod
    def feasible(lo, hi) -> np.ndarray:
        """False for boxes whose ``w`` part lies outside the unit ball (exact)."""
        nearest = np.clip(0.0, lo[:, 1:5], hi[:, 1:5])
        return np.einsum("ij,ij->i", nearest, nearest) <= 1.0

    @staticmethod
    def contract(lo, hi) -> tuple:
        """Boxes shrunk to their part's bounding box in the unit ball of ``w`` (exact,
        :func:`~lrctl.intervals.branch_and_bound.ball_contract`)."""
        return ball_contract(lo, hi, (COMMAND_BALL,))

    @staticmethod
    def collapsible(lo, hi) -> np.ndarray:
        """The faces of t and sigma_q always stay in the domain; those of w only when the
        box is inside the unit ball."""
        out = np.ones(lo.shape, dtype=bool)
        far = np.maximum(np.abs(lo[:, 1:5]), np.abs(hi[:, 1:5]))
        out[:, 1:5] = (np.einsum("ij,ij->i", far, far) <= 1.0)[:, None]
        return out

    @staticmethod
    def project(x) -> np.ndarray:
        """Points with their ``w`` part scaled into the unit ball."""
        out = x.copy()
        norm = np.sqrt(np.einsum("ij,ij->i", x[:, 1:5], x[:, 1:5]))
        out[:, 1:5] /= np.maximum(norm, 1.0)[:, None]
        return out

    def error_image(self, w: Sequence) -> list:
        """``z = sqrt(c_e) R w`` (R lower triangular), entry by entry."""
        return [sum((w[j] * float(self.R[i, j]) for j in range(1, i + 1)), w[0] * float(self.R[i, 0]))
                for i in range(4)]

    def inputs(self, x: Sequence[Interval]) -> tuple:
        """``(alpha, alpha_dot, v0, v1, v2)`` over boxes of the variables: the arguments of
        :func:`~lrctl.intervals.allocation.polar_allocation`, with ``v = q_ddot^d - k1 e1 -
        k2 e2 - sigma_q`` (the x and y errors enter only through ``k1 e1 + k2 e2``)."""
        t, sx, sy, sa = x[0], x[5], x[6], x[7]
        e1a, e2a, zx, zy = self.error_image(x[1:5])
        q = self.reference(t, 2)
        return (q[0][2] + e1a, q[1][2] + e2a, q[2][0] - zx - sx, q[2][1] - zy - sy,
                q[2][2] - self.k1 * e1a - self.k2 * e2a - sa)

    def command(self, x: Sequence[Interval]) -> tuple:
        """``(u1, u3, beta^c)`` of the allocation (6) over boxes of the variables, in the
        platform's frame (:mod:`lrctl.intervals.allocation`: the same numbers as
        :func:`lrctl.control.allocate` of :func:`lrctl.control.commanded_force`, with
        enclosures several times narrower)."""
        return polar_allocation(*self.inputs(x), self.p)

    def thrust_parts(self, x: Sequence[Interval]) -> tuple:
        """``(A, B)`` with ``u1^c = |(A, B)|`` (:func:`~lrctl.intervals.allocation.polar_parts`)."""
        return polar_parts(*self.inputs(x), self.p)[:2]

    def centre_thrust(self, x: Sequence) -> tuple:
        """``(A, B)`` at the centre of each box (floats), for boxes given as intervals or as
        duals of intervals (their innermost interval is the box). Kept for the last boxes
        seen: the mean-value form asks for the same boxes once per variable."""
        boxes = [innermost(xi) for xi in x]
        key = tuple(id(b) for b in boxes)
        if self._centre is not None and self._centre[0] == key:
            return self._centre[2]
        centre = [Interval(b.mid) for b in boxes]
        parts = tuple(Interval.lift(v).mid for v in self.thrust_parts(centre))
        self._centre = (key, boxes, parts)  # the boxes held, so that their ids stay theirs
        return parts

    def world_thrust(self, x: Sequence[Interval]) -> tuple:
        """``u1^c (-sin beta^c, cos beta^c)``, the thrust vector in the world frame: ``(A, B)``
        turned by ``alpha`` (``(s A + c B, c A - s B)``)."""
        alpha = self.inputs(x)[0]
        A, B = self.thrust_parts(x)
        c, s = np.cos(alpha), np.sin(alpha)
        return s * A + c * B, c * A - s * B
