"""The joint (e, beta~) certificate: one invariant ellipsoid of the reduced system.

The cascade (:mod:`lrctl.stability.tight`) bounds ``e`` for a *persistent* input
``|e_beta| <= ell delta`` and ``beta~`` on its own. But on the domain the input obeys the
sector condition ``|e_beta| <= ell |beta~1|``, and ``beta~`` decays (``beta~' = A_beta beta~``
in the reduced system), so the input is a transient. One quadratic function of the joint
state ``z = (e, beta~)`` sees that::

    e' = A_e e + B_e w,   beta~' = A_beta beta~,   |w| <= ell |C z|,   C z = beta~1.

``V = z^T P z`` does not increase along any such trajectory when, for some ``tau >= 0``
(the S-procedure, lossless for one quadratic constraint),
``[[A^T P + P A + tau ell^2 C^T C, P B], [B^T P, -tau I]] <= 0``. With ``Q = P^-1`` and
``sigma = 1/tau`` (Schur complement, congruence with ``diag(Q, I)``) that is

    [[A Q + Q A^T + sigma B B^T, ell Q C^T], [ell C Q, -sigma]] <= 0,

linear in ``(Q, sigma)``. ``A`` commutes with ``T = diag(ell I_6, I_2)``, ``T B = ell B`` and
``C T = C``, so ``(T Q_1 T, ell^2 sigma_1)`` solves it for ``ell`` exactly when
``(Q_1, sigma_1)`` solves it for ``ell = 1``: one SDP serves every ``ell`` and ``delta``. With
``(Q_1)_{beta~1 beta~1} = 1`` the set ::

    Omega_joint(ell, delta) = {z^T (T Q_1 T)^-1 z <= delta^2}

has ``sup |beta~1| = delta`` exactly, and its projections are
``{e^T (Q_1,ee)^-1 e <= (ell delta)^2}`` and ``{beta~^T (Q_1,bb)^-1 beta~ <= delta^2}``. The
e projection is an :class:`~lrctl.stability.invariant.OmegaERule` of gain 1, so the fixed
point of ``ell`` and the level and ``delta_max`` are those of :mod:`lrctl.stability.invariant`,
unchanged. The product of the two projections contains ``Omega_joint``; bounds computed on
the product hold on it.

The shape is chosen, at ``ell = delta = 1``, to minimize the sum of the squared extents of
the three linear functionals of ``e`` that the analytic thrust bound reads
(:class:`~lrctl.stability.domain.ThrustBound`: ``k1 e1 + k2 e2`` in the plane, the same in
alpha, and ``e2_alpha``). That is a proxy for the thrust bound, not the bound itself.
Strictness is written ``Q >> m I`` and the derivative matrix ``<< -m I``, with ``m`` =
:data:`MARGIN` in that normalization; the answer is re-checked with ``numpy.linalg.eigvalsh``
in the P form above (``P = Q^-1``, ``tau = 1/sigma``), whatever status CLARABEL gave it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import SolverError
from ..scenario import Scenario
from .domain import ReferenceGrid, ellipsoid_extent
from .invariant import DeltaMax, FixedPoint, OmegaERule, delta_max, fixed_point
from .matrices import check_matrix
from .tight import platform_input_matrix

__all__ = ["JOINT_SOLVER", "MARGIN", "JointCertificate", "JointEllipsoid", "joint_certificate",
           "joint_ellipsoid", "sector_derivative_matrix", "thrust_functionals"]

#: Strictness of the SDP: ``Q >> MARGIN I`` and the derivative matrix ``<< -MARGIN I``, in
#: the normalization ``Q[beta~1, beta~1] = 1`` (``ell = delta = 1``).
MARGIN = 1e-6
JOINT_SOLVER = "CLARABEL"
_ACCEPTED = ("optimal", "optimal_inaccurate")


@dataclass(frozen=True)
class JointEllipsoid:
    """The joint invariant ellipsoid at ``ell = delta = 1`` (see the module docstring).

    Attributes
    ----------
    Q : ndarray (n + m, n + m)
        ``Omega_joint(1, 1) = {z^T Q^-1 z <= 1}``, ``Q[n, n] = 1`` (``n`` the size of e).
    sigma : float
        The S-procedure multiplier ``1/tau``.
    status : str
        CLARABEL's status.
    objective : float
        Sum of the squared extents of the functionals per unit ``ell delta``.
    max_eig_derivative : float
        ``max eig`` of the P-form matrix of :func:`sector_derivative_matrix` (re-check; < 0).
    min_eig_Q : float
        ``min eig(Q)`` (re-check; > 0).
    n_e : int
        Size of ``e``.
    """

    Q: np.ndarray
    sigma: float
    status: str
    objective: float
    max_eig_derivative: float
    min_eig_Q: float
    n_e: int

    @property
    def valid(self) -> bool:
        """The re-check passed: ``Q > 0`` and the derivative matrix ``< 0``."""
        return self.min_eig_Q > 0.0 and self.max_eig_derivative < 0.0

    @property
    def P(self) -> np.ndarray:
        """``Q^-1``: ``V = z^T P z`` at ``ell = 1``."""
        return _sym(np.linalg.inv(self.Q))

    @property
    def e_shape(self) -> np.ndarray:
        """``(Q_ee)^-1``: the e projection is ``{e^T e_shape e <= (ell delta)^2}``."""
        return _sym(np.linalg.inv(self.Q[:self.n_e, :self.n_e]))

    @property
    def beta_shape(self) -> np.ndarray:
        """``(Q_bb)^-1``: the beta~ projection is ``{b^T beta_shape b <= delta^2}``."""
        return _sym(np.linalg.inv(self.Q[self.n_e:, self.n_e:]))

    def P_at(self, lipschitz: float) -> np.ndarray:
        """``(T Q T)^-1``, ``T = diag(ell I, I)``: ``Omega_joint(ell, delta) = {z^T P z <= delta^2}``."""
        t = np.concatenate([np.full(self.n_e, float(lipschitz)), np.ones(self.Q.shape[0] - self.n_e)])
        return _sym(np.linalg.inv(self.Q * np.outer(t, t)))


def _sym(M):
    return 0.5 * (M + M.T)


def _joint_matrices(A_e, A_beta, B_e):
    n, m = A_e.shape[0], A_beta.shape[0]
    A = np.zeros((n + m, n + m))
    A[:n, :n], A[n:, n:] = A_e, A_beta
    B = np.zeros((n + m, B_e.shape[1]))
    B[:n] = B_e
    C = np.zeros((1, n + m))
    C[0, n] = 1.0
    return A, B, C


def sector_derivative_matrix(A_e, A_beta, B_e, P, tau, lipschitz: float = 1.0) -> np.ndarray:
    """``[[A^T P + P A + tau ell^2 C^T C, P B], [B^T P, -tau I]]``: ``z^T.. `` of it bounds
    ``V' + tau (ell^2 beta~1^2 - |w|^2)`` for ``V = z^T P z``; ``<= 0`` means V does not grow
    while ``|w| <= ell |beta~1|``."""
    A, B, C = _joint_matrices(np.asarray(A_e, float), np.asarray(A_beta, float),
                              np.asarray(B_e, float))
    P = np.asarray(P, dtype=float)
    top = A.T @ P + P @ A + tau * lipschitz**2 * C.T @ C
    return _sym(np.block([[top, P @ B], [B.T @ P, -tau * np.eye(B.shape[1])]]))


def joint_ellipsoid(A_e, A_beta, B_e, functionals, *, margin: float = MARGIN) -> JointEllipsoid:
    """Solve the joint SDP at ``ell = delta = 1`` and re-check it.

    Parameters
    ----------
    A_e : array_like (n, n)
        Hurwitz.
    A_beta : array_like (m, m)
        Hurwitz; its first state is the one the sector bounds the input by.
    B_e : array_like (n, p)
        Input matrix of the coupling ``w`` in ``e' = A_e e + B_e w``.
    functionals : sequence of array_like (k, n)
        Each contributes ``lambda_max(G Q_ee G^T)`` (its squared extent) to the objective.
    margin : float, optional
        ``Q >> margin I`` and the derivative matrix ``<< -margin I``.

    Returns
    -------
    JointEllipsoid
        Check :attr:`JointEllipsoid.valid`; the solver's status is in ``status``.

    Raises
    ------
    lrctl.exceptions.SolverError
        When the solver returned no point at all (the message gives its status or error).
    """
    import cvxpy as cp  # here only: importing the stability package stays light

    A_e = check_matrix(A_e, "A_e", hurwitz=True)
    A_beta = check_matrix(A_beta, "A_beta", hurwitz=True)
    B_e = np.asarray(B_e, dtype=float)
    A, B, C = _joint_matrices(A_e, A_beta, B_e)
    n, N = A_e.shape[0], A.shape[0]
    Q = cp.Variable((N, N), symmetric=True)
    sigma = cp.Variable(nonneg=True)
    M = cp.bmat([[A @ Q + Q @ A.T + sigma * (B @ B.T), Q @ C.T], [C @ Q, -sigma * np.eye(1)]])
    extents = [cp.lambda_max(np.atleast_2d(G) @ Q[:n, :n] @ np.atleast_2d(G).T)
               for G in functionals]
    prob = cp.Problem(cp.Minimize(sum(extents)),
                      [0.5 * (M + M.T) << -margin * np.eye(N + 1), Q >> margin * np.eye(N),
                       Q[n, n] == 1.0])
    try:
        prob.solve(solver=JOINT_SOLVER)
    except cp.error.SolverError as exc:
        # Feasible in exact arithmetic for any Hurwitz pair, but at gains near the ends of the
        # tested ranges (1e-3, 1e6) the SDP is too ill-conditioned for the solver.
        raise SolverError(f"joint (e, beta~) SDP: {JOINT_SOLVER} found no point ({exc})") from exc
    if prob.status not in _ACCEPTED or Q.value is None:
        raise SolverError(f"joint (e, beta~) SDP: solver status {prob.status!r}; allowed: "
                         f"{', '.join(_ACCEPTED)} (a Hurwitz A_e, A_beta is always feasible)")
    Qv = _sym(np.array(Q.value))
    s = float(sigma.value)
    q_min = float(np.linalg.eigvalsh(Qv)[0])
    d_max = (float(np.linalg.eigvalsh(sector_derivative_matrix(A_e, A_beta, B_e,
                                                               np.linalg.inv(Qv), 1.0 / s))[-1])
             if q_min > 0.0 and s > 0.0 else float("inf"))
    obj = float(sum(np.linalg.eigvalsh(np.atleast_2d(G) @ Qv[:n, :n] @ np.atleast_2d(G).T)[-1]
                    for G in functionals))
    return JointEllipsoid(Q=Qv, sigma=s, status=prob.status, objective=obj,
                          max_eig_derivative=d_max, min_eig_Q=q_min, n_e=n)


def thrust_functionals(scenario: Scenario) -> tuple:
    """The functionals of e that :class:`~lrctl.stability.domain.ThrustBound` reads:
    ``k1 e1 + k2 e2`` in the plane (2 rows), in alpha, and ``e2_alpha``."""
    g = scenario.gains
    S = np.zeros((3, 6))
    for j in range(3):
        S[j, j], S[j, j + 3] = g.k1, g.k2
    return S[:2], S[2:3], np.eye(6)[5:6]


@dataclass(frozen=True)
class JointCertificate:
    """The joint certificate of a scenario, beside the cascade's.

    Attributes
    ----------
    ellipsoid : JointEllipsoid
    rule : OmegaERule
        The e projection (``"joint"``, gain 1).
    fixed_point : FixedPoint
        At the scenario's delta, with the direction-exact ell.
    delta_max : DeltaMax
        The largest delta for which it converges.
    e_extent : tuple of float
        ``(max_j sup |e1_j|, max_j sup |e2_j|)`` over the e projection at the fixed point
        (the one-shot level when it diverged).
    initial_level : float
        ``z(0)^T P z(0) / delta^2`` with ``P`` of ``Omega_joint(ell, delta)``: < 1 puts the
        initial state inside the joint set.
    """

    ellipsoid: JointEllipsoid
    rule: OmegaERule
    fixed_point: FixedPoint
    delta_max: DeltaMax
    e_extent: tuple
    initial_level: float

    @property
    def beta_shape(self) -> np.ndarray:
        return self.ellipsoid.beta_shape


def joint_certificate(scenario: Scenario, grid: ReferenceGrid, initial_state) -> JointCertificate:
    """The joint ellipsoid of ``scenario``, its fixed point at ``certificate.delta`` and its
    ``delta_max`` (direction-exact ell), and where ``initial_state = (e(0), beta~(0))`` lies."""
    g = scenario.gains
    ell = joint_ellipsoid(g.platform_matrix(), g.carrier_matrix(), platform_input_matrix(),
                          thrust_functionals(scenario))
    rule = OmegaERule("joint", ell.e_shape, 1.0,
                      "c_e = ell^2 delta^2 for the e projection {e^T (Q_ee)^-1 e <= c_e} of the "
                      "joint (e, beta~) ellipsoid (sector |e_beta| <= ell |beta~1|, S-procedure)")
    delta = scenario.certificate.delta
    fp = fixed_point(scenario, rule, delta, grid=grid, direction=True)
    c_e = fp.c_e if fp.converged else fp.first.c_e_out
    lip = fp.lipschitz if fp.converged else fp.first.lipschitz
    eye = np.eye(6)
    extent = tuple(float(np.max(ellipsoid_extent(rule.P, c_e, eye[rows])))
                   for rows in (slice(0, 3), slice(3, 6)))
    z0 = np.asarray(initial_state, dtype=float)
    level = float(z0 @ ell.P_at(lip) @ z0 / delta**2)
    return JointCertificate(ellipsoid=ell, rule=rule, fixed_point=fp,
                            delta_max=delta_max(scenario, rule, grid=grid, direction=True),
                            e_extent=extent, initial_level=level)
