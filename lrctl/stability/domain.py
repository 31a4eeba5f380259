"""The compact domain of the proof (paper §IV-A) and what is computed over it.

The domain is ::

    D = [0, t_final] x Omega_e x {|beta~1| <= delta} x Sigma,
    Omega_e = {e : e^T P_e e <= c_e},   Sigma = {|sigma_q,j| <= bound_j, j = x, y, alpha}

(the declared disturbance bounds, :meth:`lrctl.scenario.Disturbance.bound`). On it the
state-feedback command (6) with true values,
``tau^c = M (q_ddot^d - k1 e1 - k2 e2 - sigma_q) + C q2 q2 + G`` with
``q1 = q^d + e1``, ``q2 = q_dot^d + e2``, is evaluated by the package's own kernels
(:func:`lrctl.control.commanded_force`, :func:`lrctl.control.allocate`), which run
elementwise on arrays.

Sampling is reproducible (:class:`DomainSampler`, a numpy Generator seeded with
``certificate.seed``). It draws normalized points once and scales them to ``(c_e, delta)``
on every call, so that the fixed point of :mod:`lrctl.stability.invariant` sees the same
points at every iterate and is a deterministic function of ``c_e``. Three blocks:

``reference``
    one point per time of a deterministic grid, at ``e = 0`` and ``sigma_q = 0`` (the
    reference itself), ``beta~1 = +-delta`` alternately;
``boundary``
    ``e`` on the ellipsoid ``e^T P_e e = c_e`` (a quarter of them at the maximizers of
    ``+-e_j`` and of ``+-(k1 e1_j + k2 e2_j)``, where the extremes of the command sit),
    ``sigma_q`` at a vertex of Sigma, ``beta~1 = +-delta``;
``interior``
    uniform in the ellipsoid, the box and ``[-delta, delta]``.

Times of the random blocks are drawn from the same grid (the reference is evaluated once).
A sampled supremum is a lower estimate of the true one; :class:`ThrustBound` is an
analytic upper bound of ``sup u1^c`` to hold it against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control import allocate, commanded_force
from ..model import generalized_force, lambda_min_mass, mass_matrix, mass_solve, mass_terms
from ..reference import ReferenceTrajectory
from ..scenario import Scenario

KIND_REFERENCE, KIND_BOUNDARY, KIND_INTERIOR = 0, 1, 2
#: One grid time per this many samples (20 000 samples: a 0.01 s grid on 10 s).
SAMPLES_PER_GRID_TIME = 20
#: Suggested saturation level = this margin times the supremum over the domain. The
#: margin is the toolbox's choice: it leaves room for the O(eps) estimation error.
SATURATION_MARGIN = 1.5
PLATFORM_CHANNELS = ("x", "y", "alpha")


@dataclass(frozen=True)
class ReferenceGrid:
    """The reference on a deterministic time grid, and enclosed between its points.

    Attributes
    ----------
    t : ndarray (n,)
        ``linspace(0, t_final, n)`` [s].
    q_d : ndarray (n, 6, 3)
        Derivatives 0..5 of q^d at ``t``.
    hull_lo, hull_hi : ndarray (m, 3, 3) or None
        Enclosures of derivatives 0..2 of q^d over the time boxes between consecutive grid
        times (cut again at the reference's segment boundaries), by interval arithmetic
        (:class:`lrctl.intervals.IntervalReference`): the boxes cover ``[0, t_final]``, so a
        bound built from them holds at every time, not only at the grid's points.
    """

    t: np.ndarray
    q_d: np.ndarray
    hull_lo: np.ndarray | None = None
    hull_hi: np.ndarray | None = None


def reference_grid(scenario: Scenario, points: int) -> ReferenceGrid:
    """Evaluate the reference of ``scenario`` at ``points`` equally spaced times, and enclose
    it over the boxes between them."""
    from ..intervals import Interval, IntervalReference

    t_final = scenario.simulation.t_final
    t = np.linspace(0.0, t_final, int(points))
    reference = IntervalReference(scenario.reference, t_final)
    edges = np.unique(np.concatenate([t, reference.pieces.ravel()]))
    box = Interval(edges[:-1], edges[1:]) if edges.size > 1 else Interval(edges)
    q = reference(box, 2)
    hull_lo = np.stack([[q[k][j].lo for j in range(3)] for k in range(3)]).transpose(2, 0, 1)
    hull_hi = np.stack([[q[k][j].hi for j in range(3)] for k in range(3)]).transpose(2, 0, 1)
    return ReferenceGrid(t=t, q_d=ReferenceTrajectory(scenario.reference)(t),
                         hull_lo=hull_lo, hull_hi=hull_hi)


def _magnitude(lo, hi):
    """``sup |x|`` over ``[lo, hi]``."""
    return np.maximum(np.abs(lo), np.abs(hi))


def attitude_rate_sup(grid: ReferenceGrid) -> float:
    """``sup_t |alpha_dot^d|``: over every time when the grid has its enclosures, else at its
    points."""
    if grid.hull_lo is None:
        return float(np.max(np.abs(grid.q_d[:, 1, 2])))
    return float(np.max(_magnitude(grid.hull_lo[:, 1, 2], grid.hull_hi[:, 1, 2])))


def sigma_bounds(scenario: Scenario) -> np.ndarray:
    """Declared bounds ``sup |sigma_q,j|`` of the platform channels (x, y, alpha)."""
    return np.array([scenario.disturbance.bound(ch) for ch in PLATFORM_CHANNELS])


def ellipsoid_root(P: np.ndarray) -> np.ndarray:
    """``P^{-1/2}``: maps the unit ball onto ``{e : e^T P e <= 1}``."""
    w, V = np.linalg.eigh(P)
    return (V / np.sqrt(w)) @ V.T


def ellipsoid_extent(P: np.ndarray, c: float, S: np.ndarray) -> np.ndarray:
    """``sup |S_i e|`` over ``e^T P e <= c`` for each row (or row block) of ``S``.

    ``S`` of shape (k, n) gives the k row-wise maxima ``sqrt(c s_i^T P^{-1} s_i)``.
    """
    S = np.atleast_2d(S)
    Pinv = np.linalg.inv(P)
    return np.sqrt(np.maximum(c, 0.0) * np.einsum("ij,jk,ik->i", S, Pinv, S))


@dataclass(frozen=True)
class DomainSamples:
    """Points of the domain for one ``(c_e, delta)``.

    Attributes
    ----------
    c_e, delta : float
        The level of Omega_e and the bound on ``|beta~1|`` the points were scaled to.
    t : ndarray (n,)
    q_d : ndarray (n, 3, 3)
        ``q^d``, ``q_dot^d``, ``q_ddot^d`` at ``t``.
    e : ndarray (n, 6)
        ``(e1, e2)`` with ``e^T P_e e <= c_e``.
    sigma : ndarray (n, 3)
        ``sigma_q`` in the box of declared bounds.
    beta_tilde1 : ndarray (n,)
        ``|beta~1| <= delta``.
    kind : ndarray (n,) of int
        :data:`KIND_REFERENCE`, :data:`KIND_BOUNDARY` or :data:`KIND_INTERIOR`.
    seed : int
    """

    c_e: float
    delta: float
    t: np.ndarray
    q_d: np.ndarray
    e: np.ndarray
    sigma: np.ndarray
    beta_tilde1: np.ndarray
    kind: np.ndarray
    seed: int

    @property
    def n(self) -> int:
        """Number of points."""
        return int(self.t.size)

    @property
    def q1(self) -> np.ndarray:
        """Platform pose ``q^d + e1`` (n, 3)."""
        return self.q_d[:, 0] + self.e[:, :3]

    @property
    def q2(self) -> np.ndarray:
        """Platform velocity ``q_dot^d + e2`` (n, 3)."""
        return self.q_d[:, 1] + self.e[:, 3:]


class DomainSampler:
    """Reproducible points of the domain, drawn once and scaled on each call.

    Parameters
    ----------
    scenario : Scenario
    P_e : ndarray (6, 6)
        The matrix of ``Omega_e`` (the Lyapunov equation's or a sharpened one).
    samples, seed : int, optional
        Default ``scenario.certificate.samples`` and ``.seed``.

    Attributes
    ----------
    grid : ReferenceGrid
        The deterministic time grid, ``samples // 20 + 1`` points.
    """

    def __init__(self, scenario: Scenario, P_e, *, samples: int | None = None,
                 seed: int | None = None):
        cert = scenario.certificate
        self.samples = int(cert.samples if samples is None else samples)
        self.seed = int(cert.seed if seed is None else seed)
        self.P_e = np.array(P_e, dtype=float)
        self.grid = reference_grid(scenario, self.samples // SAMPLES_PER_GRID_TIME + 1)
        self._root = ellipsoid_root(self.P_e)
        self._sigma_bounds = sigma_bounds(scenario)
        self._draw(scenario)

    def _draw(self, scenario: Scenario) -> None:
        rng = np.random.default_rng(self.seed)
        n_t = self.grid.t.size
        n_rest = max(self.samples - n_t, 0)
        n_b = n_rest // 2
        n_i = n_rest - n_b

        # Boundary: a quarter at the maximizers of the linear functionals that drive the
        # command, the rest uniform on the sphere (in the coordinates z, e = sqrt(c) W z).
        g = scenario.gains
        functionals = [np.eye(6)[j] for j in range(6)]
        functionals += [g.k1 * np.eye(6)[j] + g.k2 * np.eye(6)[j + 3] for j in range(3)]
        extremes = np.array([self._root @ c / np.linalg.norm(self._root @ c) for c in functionals])
        extremes = np.concatenate([extremes, -extremes])
        n_x = n_b // 4
        z_b = rng.standard_normal((n_b, 6))
        z_b /= np.linalg.norm(z_b, axis=1, keepdims=True)
        z_b[:n_x] = extremes[np.arange(n_x) % len(extremes)]

        z_i = rng.standard_normal((n_i, 6))
        z_i *= (rng.random(n_i) ** (1.0 / 6.0) / np.linalg.norm(z_i, axis=1))[:, None]

        self._z = np.concatenate([np.zeros((n_t, 6)), z_b, z_i])
        self._s = np.concatenate([np.zeros((n_t, 3)), rng.choice([-1.0, 1.0], size=(n_b, 3)),
                                  rng.uniform(-1.0, 1.0, size=(n_i, 3))])
        self._r = np.concatenate([np.where(np.arange(n_t) % 2 == 0, 1.0, -1.0),
                                  rng.choice([-1.0, 1.0], size=n_b), rng.uniform(-1.0, 1.0, size=n_i)])
        self._index = np.concatenate([np.arange(n_t), rng.integers(0, n_t, size=n_b + n_i)])
        self.kind = np.concatenate([np.full(n_t, KIND_REFERENCE), np.full(n_b, KIND_BOUNDARY),
                                    np.full(n_i, KIND_INTERIOR)])
        self._q_d = self.grid.q_d[self._index, :3]

    def __call__(self, c_e: float, delta: float) -> DomainSamples:
        """The points of ``[0, t_final] x {e^T P_e e <= c_e} x {|beta~1| <= delta} x Sigma``."""
        return DomainSamples(
            c_e=float(c_e), delta=float(delta), t=self.grid.t[self._index], q_d=self._q_d,
            e=np.sqrt(max(float(c_e), 0.0)) * self._z @ self._root.T,
            sigma=self._s * self._sigma_bounds, beta_tilde1=float(delta) * self._r,
            kind=self.kind, seed=self.seed,
        )


# --------------------------------------------------------------------------- evaluation


def state_feedback_command(samples: DomainSamples, scenario: Scenario):
    """``(u1^c, u3^c, beta^c)`` of (6) with true values at every point (arrays (n,))."""
    p = scenario.plant.as_array()
    g = scenario.gains
    q1, q2, e, s, qdd = samples.q1, samples.q2, samples.e, samples.sigma, samples.q_d[:, 2]
    tau = commanded_force(q1[:, 2], q2[:, 2], *e.T, *s.T, *qdd.T, g.k1, g.k2, p)
    return allocate(*tau, q1[:, 2], p)


def attitude_coupling(u1, u3, beta, beta_c, alpha, p):
    """``e_beta = M^{-1} (tau(u1, u3, beta) - tau(u1, u3, beta^c))`` of (7a), an (n, 3) array."""
    tau = generalized_force(u1, u3, beta, alpha, p)
    tau_c = generalized_force(u1, u3, beta_c, alpha, p)
    return np.stack(mass_solve(alpha, *(a - b for a, b in zip(tau, tau_c)), p), axis=-1)


@dataclass(frozen=True)
class DomainEvaluation:
    """Sampled suprema over one set of domain points.

    Attributes
    ----------
    u1_sup, u1_inf : float
        Extremes of the carrier thrust command ``u1^c`` [N].
    beta_c_sup : float
        ``sup |beta^c|`` [rad].
    lipschitz : float
        ``max |e_beta(beta^c + b) - e_beta(beta^c)| / |b|`` over the points with ``b != 0``
        (``b = beta~1``, ``|b| <= delta``).
    n : int
        Number of points.
    c_e, delta : float
    """

    u1_sup: float
    u1_inf: float
    beta_c_sup: float
    lipschitz: float
    n: int
    c_e: float
    delta: float

    @property
    def method(self) -> str:
        return f"sampled ({self.n} points)"


def evaluate_domain(samples: DomainSamples, scenario: Scenario) -> DomainEvaluation:
    """Sampled ``sup u1^c``, ``inf u1^c``, ``sup |beta^c|`` and Lipschitz estimate of e_beta."""
    p = scenario.plant.as_array()
    u1, u3, beta_c = state_feedback_command(samples, scenario)
    alpha = samples.q1[:, 2]
    b = samples.beta_tilde1
    moved = b != 0.0
    e_beta = attitude_coupling(u1[moved], u3[moved], beta_c[moved] + b[moved], beta_c[moved],
                               alpha[moved], p)
    ratio = np.linalg.norm(e_beta, axis=1) / np.abs(b[moved])
    return DomainEvaluation(
        u1_sup=float(np.max(u1)), u1_inf=float(np.min(u1)),
        beta_c_sup=float(np.max(np.abs(beta_c))),
        lipschitz=float(np.max(ratio)) if ratio.size else 0.0,
        n=samples.n, c_e=samples.c_e, delta=samples.delta,
    )


class ThrustBound:
    """An analytic upper bound of ``sup u1^c`` over the domain, as a function of ``c_e``.

    The allocation (6) gives ``u1 = |(n_perp . tau_12, tau_3 / L)|`` with
    ``n = (cos alpha, sin alpha)``, ``n_perp = (-sin alpha, cos alpha)``. With
    ``v = q_ddot^d - k1 e1 - k2 e2 - sigma_q``, ``v~ = (v_x, v_y + g)`` and
    ``w = alpha_dot``, (6) and (2) give exactly ::

        u1 = |(m n_perp . v~ - a w^2,  (J v_alpha - a n . v~) / L)|
           <= max(m, a/L) |v~| + sqrt(a^2 w^4 + (J |v_alpha| / L)^2),

    and on the domain, at each time of the grid,
    ``|v~| <= |(qdd_x, qdd_y + g)| + sup_Omega_e |k1 e1_xy + k2 e2_xy| + |(s_x, s_y)|``,
    ``|v_alpha| <= |qdd_alpha| + sup_Omega_e |k1 e1_alpha + k2 e2_alpha| + s_alpha``,
    ``|w| <= |alpha_dot^d| + sup_Omega_e |e2_alpha|``; the suprema over the ellipsoid are
    exact and scale with ``sqrt(c_e)``. Analytic in ``(e, sigma_q)``; the reference enters
    through its enclosures over the grid's time boxes (:attr:`ReferenceGrid.hull_lo`), so
    the bound holds at every time of ``[0, t_final]`` (on a grid without them: at its points
    only).

    Parameters
    ----------
    scenario : Scenario
    P_e : ndarray (6, 6)
    grid : ReferenceGrid
    """

    def __init__(self, scenario: Scenario, P_e, grid: ReferenceGrid):
        p = scenario.plant.as_array()
        self._m, self._a, self._J = mass_terms(p)
        self._L = p[2]
        k1, k2 = scenario.gains.k1, scenario.gains.k2
        P_e = np.asarray(P_e, dtype=float)
        S = np.zeros((3, 6))
        for j in range(3):
            S[j, j], S[j, j + 3] = k1, k2
        Pinv = np.linalg.inv(P_e)
        # Extents over {e^T P_e e <= 1}; over Omega_e they are sqrt(c_e) times these.
        self._kappa_xy = float(np.sqrt(np.linalg.eigvalsh(S[:2] @ Pinv @ S[:2].T)[-1]))
        self._kappa_alpha = float(ellipsoid_extent(P_e, 1.0, S[2])[0])
        self._kappa_w = float(ellipsoid_extent(P_e, 1.0, np.eye(6)[5])[0])
        s = sigma_bounds(scenario)
        if grid.hull_lo is None:
            qdd_x, qdd_y = np.abs(grid.q_d[:, 2, 0]), np.abs(grid.q_d[:, 2, 1] + p[5])
            qdd_a, qd_a = np.abs(grid.q_d[:, 2, 2]), np.abs(grid.q_d[:, 1, 2])
        else:
            lo, hi = grid.hull_lo, grid.hull_hi
            qdd_x = _magnitude(lo[:, 2, 0], hi[:, 2, 0])
            qdd_y = _magnitude(lo[:, 2, 1] + p[5], hi[:, 2, 1] + p[5])
            qdd_a, qd_a = _magnitude(lo[:, 2, 2], hi[:, 2, 2]), _magnitude(lo[:, 1, 2], hi[:, 1, 2])
        self._v_xy = np.hypot(qdd_x, qdd_y) + np.hypot(s[0], s[1])
        self._v_alpha = qdd_a + s[2]
        self._w = qd_a

    def __call__(self, c_e: float) -> float:
        """The bound on ``sup u1^c`` over the domain with level ``c_e`` [N]."""
        r = np.sqrt(max(float(c_e), 0.0))
        m, a, J, L = self._m, self._a, self._J, self._L
        v_xy = self._v_xy + r * self._kappa_xy
        v_alpha = self._v_alpha + r * self._kappa_alpha
        w = self._w + r * self._kappa_w
        return float(np.max(max(m, a / L) * v_xy + np.sqrt(a**2 * w**4 + (J * v_alpha / L) ** 2)))


def lipschitz_from_thrust(u1_sup: float, scenario: Scenario, *, direction: bool = False) -> float:
    """A bound on the Lipschitz constant of e_beta in beta~1 from a bound on ``u1^c``.

    ``d e_beta / d beta = M^{-1} u1 (-cos beta, -sin beta, L cos(beta - alpha))``, and u1^c
    does not depend on beta, so the mean value theorem in beta~1 gives (14) with any bound
    on the norm of this derivative. ``L`` is the rod length ``plant.L`` here, not the
    paper's Lipschitz constant.

    Parameters
    ----------
    u1_sup : float
        A bound on ``sup u1^c`` over the domain [N].
    scenario : Scenario
    direction : bool, optional
        False (default): the norm bound of docs/theory.md §5, ``u1 sqrt(1 + L^2) / lambda_min(M)``.
        True: the exact supremum over alpha and beta of the derivative's norm per unit
        thrust. ``M(alpha) = T M(0) T^T`` with ``T = diag(R(alpha), 1)`` and the direction
        is ``T (-cos g, -sin g, L cos g)``, ``g = beta - alpha``, so the factor is
        ``sqrt(lambda_max(B^T M(0)^-2 B))`` with ``B = [[-1, 0], [0, -1], [L, 0]]``. Also
        analytic, and much smaller: the direction of the thrust torque is far from M's
        softest eigenvector.
    """
    p = scenario.plant.as_array()
    rod_length = scenario.plant.L
    if not direction:
        return float(u1_sup * np.sqrt(1.0 + rod_length**2) / lambda_min_mass(p))
    M0_inv = np.linalg.inv(mass_matrix(0.0, p))
    B = np.array([[-1.0, 0.0], [0.0, -1.0], [rod_length, 0.0]])
    return float(u1_sup * np.sqrt(np.linalg.eigvalsh(B.T @ M0_inv @ M0_inv @ B)[-1]))


# --------------------------------------------------------------------------- saturation


@dataclass(frozen=True)
class SaturationBound:
    """Sup over the domain of one estimated quantity, against its saturation level.

    Attributes
    ----------
    name : str
        Field of :class:`lrctl.scenario.Saturation`: the clip level.
    sup : float
        Supremum of the true quantity over the domain.
    suggested : float
        ``SATURATION_MARGIN * sup``.
    level : float
        The scenario's clip level.
    formula : str
    method : str
    estimate : str, optional
        The quantity the level clips the estimate of, when it is not ``name``: the filter
        design's third carrier estimate is of ``"sigma_beta"``, under the level
        ``varsigma_beta`` (:func:`saturation_bounds`). Default: ``name``.
    """

    name: str
    sup: float
    suggested: float
    level: float
    formula: str
    method: str
    estimate: str = ""

    def __post_init__(self):
        if not self.estimate:
            object.__setattr__(self, "estimate", self.name)

    @property
    def inactive(self) -> bool:
        """True when the clip level contains the domain (saturation inactive inside it)."""
        return bool(self.level >= self.sup)


def saturation_bounds(scenario: Scenario, P_e, c_e: float, P_beta, c_beta: float,
                      beta_c_ddot: float, beta_c_ddot_method: str) -> tuple[SaturationBound, ...]:
    """Derived saturation levels: the sup of each estimated quantity over the domain.

    ``|e1_j|``, ``|e2_j|``, ``|beta~1|``, ``|beta~2|``: exact extents of the ellipsoids
    (analytic). ``|sigma_q,j|``: the declared bounds. The third carrier estimate depends on
    the carrier design (``observer.carrier``):

    - ``"paper"``: ``varsigma_beta = sigma_beta - beta^c''``, so ``|varsigma_beta| <=
      bound(beta) + sup |beta^c''|`` with ``beta_c_ddot`` (its method ``beta_c_ddot_method``);
    - ``"filter"``: the EHGO on ``beta - beta_f`` with ``beta_f''`` fed forward to its model
      (:mod:`lrctl.closed_loop`) estimates the lumped term of ``(beta - beta_f)'' = beta'' -
      beta_f''`` beyond ``u2 / I_Q - beta_f''``, which on the model (``[plant]``, the
      certificate's) is ``beta'' - u2 / I_Q = sigma_beta``: the declared carrier
      disturbance itself, bounded by :meth:`lrctl.scenario.Disturbance.bound` (analytic, every
      time). Same level field (``varsigma_beta``), ``estimate = "sigma_beta"``.
    """
    sat = scenario.observer.saturation
    eye6, eye2 = np.eye(6), np.eye(2)
    e1 = float(np.max(ellipsoid_extent(P_e, c_e, eye6[:3])))
    e2 = float(np.max(ellipsoid_extent(P_e, c_e, eye6[3:])))
    b1, b2 = (float(v) for v in ellipsoid_extent(P_beta, c_beta, eye2))
    sigma = float(np.max(sigma_bounds(scenario)))
    sigma_beta = scenario.disturbance.bound("beta")
    if scenario.observer.carrier == "filter":
        third = ("varsigma_beta", sigma_beta,
                 "sup_t |sigma_beta| = sum |amplitude| + |sum of offsets| of the declared beta "
                 "disturbance (the filter design's third carrier estimate is sigma_beta itself, "
                 "clipped by the level varsigma_beta)", "analytic", "sigma_beta")
    else:
        third = ("varsigma_beta", sigma_beta + beta_c_ddot, "bound(sigma_beta) + sup |beta^c''|",
                 beta_c_ddot_method, "varsigma_beta")
    rows = [
        ("e1", e1, "max_j sqrt(c_e (P_e^-1)_jj), j = e1 components", "analytic"),
        ("e2", e2, "max_j sqrt(c_e (P_e^-1)_jj), j = e2 components", "analytic"),
        ("sigma_q", sigma, "max_j declared bound of sigma_q,j", "analytic"),
        ("beta1", b1, "sqrt(c_beta (P_beta^-1)_11)", "analytic"),
        ("beta2", b2, "sqrt(c_beta (P_beta^-1)_22)", "analytic"),
    ]
    rows = [row + (row[0],) for row in rows] + [third]  # each of these clips its own quantity
    return tuple(SaturationBound(name, value, SATURATION_MARGIN * value, getattr(sat, name),
                                 formula, method, estimate)
                 for name, value, formula, method, estimate in rows)
