"""eps* for a singularly perturbed comparison system with norm-bounded couplings.

Modules
-------
problem
    The types: :class:`NormBound`, :class:`ConstantBound`, :class:`DomainFactor`,
    :class:`InitialCondition`, :class:`SingularSystem`, and the level of a quadratic form
    inside the domain.
khalil
    :func:`khalil_eps_star`, global and bounded.
global_lmi
    :func:`lmi_eps_star` (the global LMI; a bounded system goes to ``bounded_lmi``).
bounded_lmi
    The invariance LMI and the search over eps.
bounded_recheck
    The numpy re-check of a bounded-mode answer and the input scalings it shares with the LMI.
rate_search
    The search over the rate alpha at one eps.
configured
    The bounded LMI solved at the scenario's eps when it lies inside the search's bracket.
cross_term
    The bounded LMI with an x-eta cross term, ``V_eps = x^T P x + 2 eps x^T N eta +
    eps eta^T Q eta``, on an interval ``[a, b]`` of eps beyond the block-diagonal eps*
    (three LMIs at the Bernstein vertices of ``(eps, eps^2)``); opt-in, see its docstring.
bridge
    Khalil's bounded certificate as a point of the bounded LMI.
lmi_form
    :class:`LMICertificate` and the derivative form both LMI families are re-checked with.

The system (Khalil, *Nonlinear Systems*, 3rd ed., §11.5) is::

    slow:   x'       = A_x x   + sum_i G_i phi_i          x in R^n   (e.g. n = 8: e, beta~)
    fast:   eps eta' = A_f eta + eps sum_j F_j psi_j      eta in R^N (e.g. N = 12: 4 channels)

with Hurwitz ``A_x`` and ``A_f`` (block-diagonal ``A0`` per observer channel for the
plant). Every coupling is a :class:`NormBound` ``|phi_i| <= k_i |S_i x|`` or
``|phi_i| <= k_i |S_i eta|``: ``S_i`` is a selector or weighting matrix acting on one of the
two states. A bound ``|w| <= b_x |x| + b_eta |eta|`` is written as two terms (``w`` split
into a part bounded by each), each with its own S-procedure multiplier.

*Couplings at the fast rate.* A coupling inside the fast subsystem that is as fast as
``A_f`` itself (``enters="fast_rate"``: ``eps eta' += E phi``, ``|phi| <= k |S eta|``; e.g. a
one-way cascade of two fast subsystems whose link is nonlinear) goes with ``A_f``: in
``F(mu) = F0 + mu F1`` its block (with the multiplier ``tau / eps``) is part of ``F1``,
``F1 = [[P_f A_f + A_f^T P_f + t k^2 S^T S, P_f E], [E^T P_f, -t I]]`` on ``(eta, phi)``
(:func:`~.lmi_form.fast_part`). ``F1 <= 0`` is then a small-gain condition on the fast
subsystem; it is implied by ``M(mu_bar) << 0`` as before and re-checked. Khalil's bound
charges it to ``alpha2 = 1 - sum 2 ||P_f E|| k ||S||``. The impulse split of a peaking
initial error and the cross-term LMI take the fast part to be ``A_f`` alone and refuse
such a system, saying why.

The bounds may depend on eps (the slow system sees ``eta`` through ``(k1 eps^2, k2 eps, 1)``
in the validation case). A :class:`SingularSystem` therefore carries a callable
``terms(eps_bar)`` that returns terms valid for *every* ``eps`` in ``(0, eps_bar]``; the
gains must be nondecreasing in ``eps_bar`` (true whenever each gain is the supremum of the
bound over ``(0, eps_bar]``).

Two lower bounds on the true eps*:

- :func:`khalil_eps_star`: the scalar composite-Lyapunov bound
  ``eps* = alpha1 alpha2 / (alpha1 gamma + beta1 beta2)`` (Theorems 11.3/11.4);
- :func:`lmi_eps_star`: an S-procedure LMI with ``V = x^T P_x x + eta^T P_f eta`` whose
  feasibility at ``eps_bar`` certifies the whole interval ``(0, eps_bar]``.

Non-vanishing inputs and the domain (the *bounded* mode)
--------------------------------------------------------
For the real plant the bounds hold only on a set ``Omega`` of the slow state, and some
inputs do not vanish at the origin (the disturbance derivatives)::

    x'       = A_x x   + sum_i G_i phi_i       + sum_k G0_k w_k
    eps eta' = A_f eta + eps sum_j F_j psi_j   + eps sum_k F0_k w_k,     |w_k| <= b_k
    Omega    = intersection over l of {x : (S_l x)^T W_l (S_l x) <= c_l}

(:class:`ConstantBound`, :class:`DomainFactor`). Exponential stability of the vanishing
part is then not enough for Theorem 1: the trajectory has to *stay in Omega*, where the
bounds hold, although the ``w_k`` keep pushing it. A :class:`SingularSystem` with a
``domain`` (and then an ``initial`` condition, :class:`InitialCondition`) is certified in
this sense by both engines, and only in this sense; without a domain nothing changes (the
validation case of :mod:`lrctl.stability.validation` takes exactly the old code path).

*The LMI* (:func:`lmi_eps_star`). A certificate at ``eps_bar`` (``mu_bar = 1/eps_bar``) is
``(P_x, P_f, tau_i >= 0, sigma_k >= 0)`` and a rate ``alpha > 0`` with ::

    M(mu_bar) = [ F(mu_bar) + alpha diag(P_x, P_f, 0)    C_w              ]  <= 0
                [ C_w^T                                  -diag(sigma_k I) ]
    P_x >= S_l^T W_l S_l / c_l                  for every l
    V(0) = x0^T P_x x0 + sup_{eps in (0, eps_bar]} eta0(eps)^T P_f eta0(eps) < 1
    gamma_w = sum_k sigma_k b_k^2 < alpha

where ``F`` is the derivative form of :func:`derivative_form` and ``C_w`` holds
``P_x G0_k`` in the x rows and ``P_f F0_k`` in the eta rows (the ``eps`` of ``eps eta'``
cancels). Along the system, with ``z = (x, eta, phi, w)``,
``z^T M z = V' + alpha V - sum_k sigma_k |w_k|^2 + sum_i tau_i (k_i^2 |S_i v|^2 - |phi_i|^2)``,
so while ``x`` is in Omega (where the S-procedure terms are >= 0 and ``|w_k| <= b_k``)::

    V' <= -alpha V + gamma_w,    hence    V(t) <= max(V(0), gamma_w / alpha) < 1

(comparison lemma). The second condition says ``{x^T P_x x <= 1}`` lies in Omega, and
``x^T P_x x <= V``, so ``x(t)`` stays in the closed set ``{x^T P_x x <= max(...)}`` strictly
inside Omega: by continuity it never reaches Omega's boundary, and the bounds hold for all
``t``. ``V`` then enters ``{V <= gamma_w / alpha}`` at rate ``alpha``: the O(eps) ultimate
bound (``gamma_w`` is O(eps) for a fast input, since ``sigma_k`` must dominate
``|P_f F0_k|^2 / (mu ...)``).

It is still affine in ``mu`` with ``M(mu) = M0 + mu M1``, ``M1 = diag(0, P_f A_f + A_f^T P_f,
0, 0) <= 0`` (with the fast_rate blocks above; implied by the eta block of ``M <= 0`` and
re-checked), so
``M(mu) <= M(mu_bar)`` for every ``eps <= eps_bar``; ``terms(eps_bar)`` bounds every such
eps, ``b_k`` and Omega do not depend on eps, and ``V(0)`` is a sup over the interval. One
certificate covers ``(0, eps_bar]``, and the certified set is an interval (bisection is
exact). ``alpha`` multiplies ``P`` (bilinear), so it is searched over seven decades below
``alpha_max = 2 min(-Re eig(A_x))`` (necessary: the x block of ``M <= 0`` makes
``A_x + alpha/2 I`` Hurwitz) on ``rho = max(V(0), gamma_w/alpha)/c_max``: locally from the
rate the neighbouring candidates predict (parabolas in ``ln rho``, until the predicted
gain is below a fixed tolerance, so "not certified" does not depend on where the search
started), globally (a log grid, then a bounded Brent minimization) without a
prediction; Khalil's certificate,
written as an LMI point, is tried first so that ``khalil <= lmi``. Over eps, ``ln rho``
(smooth, growing like a power of eps near eps*) steers a regula falsi that keeps the
bisection's bracket. A solver answer is kept whenever it passes the eigenvalue re-check,
whatever status the solver gave it (CLARABEL calls many of these answers inaccurate); the
solver is asked for ten times the margin the re-check demands, so that its reduced
accuracy does not fail the re-check.

This contains the simpler form ``F(mu_bar) <= -diag(m_x I, mu_bar m_f I, 0)``,
``P_f A_f + A_f^T P_f <= -m_f I``, which gives
``V' <= -m_x |x|^2 - mu m_f |eta|^2 + 2 |P_f F0 w| |eta| <= -V/nu + eps K`` with
``nu = max(lambda_max(P_x)/m_x, 2 eps lambda_max(P_f)/m_f)``, ``K = 2 b^2 ||P_f F0||^2 / m_f``:
it is the point ``alpha = 1/nu`` with ``sigma`` from Young's inequality, and the S-procedure
does not lose Young's factor 2.

*Shape of P_x.* There is no objective. The containment ``{x^T P_x x <= 1}`` in Omega is a
constraint of the LMI, not a consequence checked afterwards, so a ``P_x`` that is badly
shaped for Omega (``r_l = lambda_max(P_x^{-1/2} S_l^T W_l S_l P_x^{-1/2})`` large) is
simply infeasible, and every ``P_x`` the solver may return is as good as any other. The
answer is re-checked by eigenvalues: ``c_max = min_l c_l / r_l`` from the returned ``P_x``,
and the certificate is held to ``max(V(0), gamma_w / alpha) < c_max``. (The LMI is solved in
coordinates ``x = R z``, ``R = (sum_l S_l^T W_l S_l / c_l)^{-1/2}``, in which Omega is O(1)
in every direction; the certificate is coordinate-free.)

*The initial fast state.* ``eta0(eps) = sum_k eps^{-k} eta0_k``: for an EHGO channel
``eta = (x~1/eps^2, x~2/eps, x~3)``. Its quadratic form is a polynomial in ``1/eps`` whose
leading coefficient ``eta0_K^T P_f eta0_K`` is > 0, so the sup over ``(0, eps_bar]`` is
infinite as soon as some ``eta0_k`` with ``k >= 1`` is nonzero (an initial estimation error
in ``x1`` or ``x2``: peaking), and no level set holds it. The bounded LMI then splits
``eta = zeta + eta_h`` (Remark 1 in numbers): ``eta_h(t) = e^{A_f t/eps} eta(0)`` is the
homogeneous fast solution and ``zeta(0) = 0``. The certificate is posed for ``(x, zeta)``;
what ``eta_h`` injects through a coupling ``|phi_i| <= k_i |S_i eta|`` has the L1 norm
``k_i int |S_i eta_h| dt = k_i int |S_i e^{A_f s} eps eta0(eps)| ds``, bounded uniformly in
eps when only ``eta0_0`` and ``eta0_1`` reach ``S_i``
(:meth:`InitialCondition.impulse`). With ``W = sqrt(V)``,
``W(t) <= max(W(0), sqrt(gamma_w/alpha)) + sum_i ||P^1/2 G_i|| m_i``, and that level must
lie below ``c_max``. An error in ``x1`` (``eta0_2``) is not covered. Khalil's scalar
bound has no such term. Without peaking ``V(0)`` does not depend on eps and is used as is.

*Khalil* (:func:`khalil_eps_star`). ``V = x^T P_x x``, ``W = eta^T P_f eta`` from the
Lyapunov equations, ``nu = (1-d) V + d W``, ``xi = (|x|, |eta|)``::

    nu' <= -xi^T Lambda xi + 2 g^T xi,   nu <= xi^T D xi,
    Lambda = [[(1-d) alpha1, -((1-d) beta1 + d beta2)/2], [., d (alpha2/eps - gamma)]],
    D = diag((1-d) lambda_max(P_x), d lambda_max(P_f)),   g = ((1-d) b_x, d b_eta)

with ``b_x >= |P_x sum_k G0_k w_k|`` and ``b_eta >= |P_f sum_k F0_k w_k|`` (the smaller of the
triangle bound ``sum_k b_k ||P M_k||`` and ``||P [M_1 ...]|| |b|``). For ``a > 0`` with
``Lambda - a D > 0``: ``nu' + a nu <= g^T (Lambda - a D)^{-1} g =: s``, so
``nu(t) <= max(nu(0), s/a)``; and ``{nu <= (1-d) c_max} ⊂ {x^T P_x x <= c_max} ⊂ Omega`` with
``c_max = min_l c_l / r_l(P_x)``. Certified at eps iff some ``(d, a)`` (searched on a grid)
has ``(1-d) V(0) + d sup W(0) < (1-d) c_max`` and ``s/a < (1-d) c_max``. With no input and no
domain this is ``Lambda > 0`` for some d, i.e. the classical bound. Khalil's point is a
feasible point of the LMI (``P = diag((1-d) P_x, d P_f) / ((1-d) c_max)``, ``alpha = a``,
multipliers from Young's inequality at a common ratio), which is why
``khalil <= lmi`` still holds.
"""

from .global_lmi import lmi_eps_star
from .khalil import KhalilBound, khalil_eps_star
from .lmi_form import BisectionStep, LMICertificate, derivative_form
from .problem import (ConstantBound, DomainFactor, InitialCondition, NormBound, SingularSystem,
                      input_bound, level_in_domain)

__all__ = ["BisectionStep", "ConstantBound", "DomainFactor", "InitialCondition", "KhalilBound",
           "LMICertificate", "NormBound", "SingularSystem", "derivative_form", "input_bound",
           "khalil_eps_star", "level_in_domain", "lmi_eps_star"]
