"""Numbers for the stability proof (paper §IV, analysis.md §4-§5).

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
singular
    The generic ``eps*`` engine for a singularly perturbed comparison system with
    norm-bounded couplings: Khalil's composite-Lyapunov bound and an LMI certificate that
    covers the whole interval ``(0, eps*]``.
validation
    The linear double-integrator case with a known exact ``eps*``, run through the same
    engine as the plant.

Importing this package does not import cvxpy; the modules that solve LMIs import it
inside the functions that need it.
"""
