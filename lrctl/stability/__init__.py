"""Numbers for the stability proof (paper §IV).

Modules
-------
lmi
    The solver discipline shared by every semidefinite program: solvers tried in order
    (CLARABEL, then SCS), status read every time, infeasibility reported as a result, and
    the eigenvalue re-checks that every solver answer is held to.
lyapunov
    ``P A + A^T P = -I`` solved two ways (python-control and SciPy), and the sharpened
    ``P`` of least condition number from an LMI.
observer_constants
    The constants of one EHGO channel: ``A0``, ``P0``, ``||P0 B||``, the H-infinity norm of
    ``(sI - A0)^{-1} B`` and the observer poles.
matrices
    The shape, finiteness and Hurwitz check that names the matrix, shared by every module.
construction
    One construction of Omega and everything computed on it (the paper's or the tight one).
tight
    The tight constants: Boyd's invariant ellipsoid, the peak-to-peak bound, the tight
    ``c_beta``.
joint
    The joint (e, beta~) certificate: one invariant ellipsoid of the reduced system under
    the sector ``|e_beta| <= ell |beta~1|`` (S-procedure SDP), its fixed point and
    ``delta_max``; the chain runs on its domain where the cascade's fixed point diverges.
peaking
    Khalil and Praly's peaking interval: the time ``T0`` the slow state needs to leave Omega
    with every estimate clipped, against ``T(eps)``, reported beside the impulse bound.
singular
    (a package) The generic ``eps*`` engine for a singularly perturbed comparison system with
    norm-bounded couplings: Khalil's composite-Lyapunov bound and an LMI certificate that
    covers the whole interval ``(0, eps*]``. In the *bounded* mode (a domain Omega, an
    initial condition and non-vanishing inputs) both certify that the trajectory stays in
    Omega and enters an O(eps) neighbourhood, not only that the vanishing part is stable.
validation
    The linear double-integrator case with a known exact ``eps*``, run through the same
    engine as the plant (unbounded mode: its numbers do not change with the bounded one).
domain
    The compact domain of §IV-A: reproducible samples of it, the state-feedback command on
    them, the analytic bound on ``sup u1^c`` and the Lipschitz constant of e_beta (the
    reference enclosed over every time), and the derived saturation levels.
command_derivatives
    The sampled ``sup |beta^c''|`` and the ``beta^c'''`` bounds (reference part and sector
    gains) from the simulator's jets.
provenance
    How each constant was obtained (analytic, interval, lmi, sampled, simulation) and which
    sampled numbers the verdict uses.
invariant
    ``c_beta``, ``c_e`` of (16) or its tight rule, the fixed point of ell and Omega_e, and
    ``delta_max``.
hypotheses
    The hypotheses as :class:`~lrctl.stability.hypotheses.Check` verdicts: Hurwitz
    matrices, Assumption 2, ``u1^c > 0``, inactive saturation, Lemma 1's composite V.
plant_eps
    The comparison system of the real plant (norm bounds with their formulas, the
    non-vanishing disturbance-derivative inputs, Omega and the initial condition in scaled
    coordinates) and what it leaves out. (The empirical eps* by simulation is
    :mod:`lrctl.empirical`.)
certificate
    ``lrctl verify`` and its typed result :class:`~lrctl.stability.certificate.Certificate`:
    every constant of the proof, a check for each hypothesis, the caveats that no check can
    express.
document
    The certificate's ``--json`` document: one systematic mapping of its typed parts.
threads
    One BLAS thread while ``verify`` runs: its matrices are too small for more to help.

Importing this package does not import cvxpy; the modules that solve LMIs import it
inside the functions that need it.
"""
