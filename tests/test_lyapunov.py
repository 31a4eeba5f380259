"""Lyapunov matrices (equation and sharpened LMI) and the LMI solver discipline."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from lrctl.exceptions import ConfigError, SolverError
from lrctl.observer import fast_matrix
from lrctl.stability.lmi import (LMIOutcome, check_negative_definite, check_positive_definite,
                                 solve_lmi)
from lrctl.stability.lyapunov import LyapunovSolution, lyapunov_solution, sharpened_lyapunov
from lrctl.stability.matrices import check_matrix

A_E = np.block([[np.zeros((3, 3)), np.eye(3)], [-4.0 * np.eye(3), -4.0 * np.eye(3)]])
A_BETA = np.array([[0.0, 1.0], [-100.0, -20.0]])


def random_hurwitz(rng, n):
    A = rng.normal(size=(n, n))
    shift = np.max(np.linalg.eigvals(A).real) + rng.uniform(0.1, 2.0)
    return A - shift * np.eye(n)


@pytest.mark.parametrize("seed", range(12))
def test_random_hurwitz_residuals_and_agreement(seed):
    rng = np.random.default_rng(seed)
    A = random_hurwitz(rng, 1 + seed % 8)
    sol = lyapunov_solution(A, name="A_rand")
    scale = max(1.0, sol.lambda_max)
    assert sol.residual_control < 1e-9 * scale
    assert sol.residual_scipy < 1e-9 * scale
    assert np.array_equal(sol.P, sol.P.T)
    assert 0 < sol.lambda_min <= sol.lambda_max
    np.testing.assert_allclose(sol.P @ A + A.T @ sol.P, -np.eye(A.shape[0]), atol=1e-9 * scale)
    assert sol.derivative_lambda_max == pytest.approx(-1.0, abs=1e-8 * scale)
    assert sol.method == "lyapunov" and sol.outcome is None


def test_conventions_of_both_solvers_give_the_same_equation():
    import control
    import scipy.linalg

    P1 = control.lyap(A_BETA.T, np.eye(2))
    P2 = scipy.linalg.solve_continuous_lyapunov(A_BETA.T, -np.eye(2))
    np.testing.assert_allclose(P1, P2, rtol=1e-12)
    np.testing.assert_allclose(lyapunov_solution(A_BETA, name="A_beta").P, P2, rtol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_control_lyap_is_python_controls_answer_to_the_bit(seed):
    """lrctl's control_lyap (which imports python-control only with slycot) returns what
    control.lyap returns, bit for bit: without slycot, python-control's lyap is SciPy's."""
    import control

    from lrctl.stability.lyapunov import control_lyap

    A = random_hurwitz(np.random.default_rng(100 + seed), 2 + 2 * seed)
    eye = np.eye(A.shape[0])
    assert np.array_equal(control_lyap(A.T, eye), control.lyap(A.T, eye))


def test_solution_is_frozen():
    sol = lyapunov_solution(A_BETA, name="A_beta")
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.lambda_min = 1.0
    with pytest.raises(ValueError):
        sol.P[0, 0] = 1.0


def test_not_hurwitz_names_matrix_and_lists_eigenvalues():
    with pytest.raises(ConfigError) as info:
        lyapunov_solution(np.array([[0.5, 1.0], [0.0, -2.0]]), name="A_e")
    message = str(info.value)
    assert info.value.field == "A_e"
    assert "not Hurwitz" in message and "eigenvalues" in message
    assert "0.5" in message and "-2" in message


def test_marginal_is_not_hurwitz():
    with pytest.raises(ConfigError, match="A_x"):
        lyapunov_solution(np.array([[0.0, 1.0], [-1.0, 0.0]]), name="A_x")


@pytest.mark.parametrize("bad", [np.zeros((2, 3)), np.zeros(3), np.array([[np.nan]])])
def test_check_matrix_names_the_matrix(bad):
    with pytest.raises(ConfigError) as info:
        check_matrix(bad, "A_f")
    assert info.value.field == "A_f"


@pytest.mark.parametrize("name,A", [("A_e", A_E), ("A_beta", A_BETA),
                                    ("A0", fast_matrix((3, 3, 1))),
                                    ("A_rand", random_hurwitz(np.random.default_rng(7), 4))])
def test_sharpened_is_better_conditioned_and_satisfies_its_lmi(name, A):
    plain = lyapunov_solution(A, name=name)
    sharp = sharpened_lyapunov(A, name=name)
    assert sharp.method == "lmi" and sharp.outcome is not None
    assert sharp.outcome.margin == 1.0 and sharp.outcome.solver in ("CLARABEL", "SCS")
    assert sharp.residual_control is None and sharp.residual_scipy is None
    assert sharp.condition_number <= plain.condition_number * (1 + 1e-9)
    eig = np.linalg.eigvalsh(sharp.P @ A + A.T @ sharp.P)
    assert eig[-1] <= -1.0 + 1e-9
    assert np.linalg.eigvalsh(sharp.P)[0] > 0
    # P_lyap is the least feasible P: sharpening cannot lower lambda_min or lambda_max.
    assert np.linalg.eigvalsh(sharp.P - plain.P)[0] >= -1e-8 * sharp.lambda_max
    assert sharp.lambda_max >= plain.lambda_max * (1 - 1e-9)


def test_sharpened_improves_strictly_on_a_nonnormal_matrix():
    plain = lyapunov_solution(A_E, name="A_e")
    sharp = sharpened_lyapunov(A_E, name="A_e")
    assert sharp.condition_number < 0.5 * plain.condition_number


def test_sharpened_slack_trades_condition_number_for_size():
    tight = sharpened_lyapunov(A_BETA, name="A_beta", slack=0.01)
    loose = sharpened_lyapunov(A_BETA, name="A_beta", slack=0.3)
    assert tight.condition_number < loose.condition_number
    assert tight.lambda_max > loose.lambda_max
    with pytest.raises(ConfigError, match="slack"):
        sharpened_lyapunov(A_BETA, name="A_beta", slack=0.0)


def test_sharpened_not_hurwitz_raises_config_error():
    with pytest.raises(ConfigError, match="A_e"):
        sharpened_lyapunov(np.eye(2), name="A_e")


def test_importing_stability_does_not_import_cvxpy():
    code = ("import sys, lrctl.stability, lrctl.stability.lmi, lrctl.stability.lyapunov, "
            "lrctl.stability.singular, lrctl.stability.validation, "
            "lrctl.stability.observer_constants; assert 'cvxpy' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


# ----------------------------------------------------------------- solver discipline


def _small_problem(feasible=True):
    import cvxpy as cp

    P = cp.Variable((2, 2), symmetric=True)
    bound = -1.0 if feasible else 1.0
    return P, cp.Problem(cp.Minimize(cp.trace(P)),
                         [P >> np.eye(2), P @ A_BETA + A_BETA.T @ P << bound * np.eye(2)] +
                         ([] if feasible else [P << -np.eye(2)]))


def test_solve_lmi_feasible():
    P, problem = _small_problem()
    outcome = solve_lmi(problem, margin=1.0)
    assert outcome.feasible and outcome.status == "optimal" and outcome.solver == "CLARABEL"
    assert outcome.margin == 1.0 and outcome.value is not None
    assert check_positive_definite(P, 0.5)[0]


def test_solve_lmi_infeasible_is_a_result():
    _, problem = _small_problem(feasible=False)
    outcome = solve_lmi(problem, margin=1.0)
    assert not outcome.feasible and outcome.status == "infeasible" and outcome.value is None


def test_solve_lmi_falls_back_past_a_failing_solver():
    _, problem = _small_problem()
    outcome = solve_lmi(problem, margin=1.0, solvers=("NO_SUCH_SOLVER", "SCS"))
    assert outcome.feasible and outcome.solver == "SCS"
    assert "NO_SUCH_SOLVER: error" in outcome.message


def test_solve_lmi_raises_only_when_all_fail():
    _, problem = _small_problem()
    with pytest.raises(SolverError, match="every SDP solver failed"):
        solve_lmi(problem, margin=1.0, solvers=("NO_SUCH_SOLVER", "NOR_THIS"))


class _Scripted:
    """A stand-in problem whose solves return scripted statuses."""

    def __init__(self, statuses):
        self.statuses = list(statuses)
        self.status, self.value, self.calls = None, None, []

    def solve(self, solver, **options):
        self.calls.append(solver)
        self.status = self.statuses.pop(0)
        self.value = 0.0 if self.status == "optimal" else None


def test_inaccurate_status_hands_over_to_the_next_solver():
    problem = _Scripted(["optimal_inaccurate", "optimal"])
    outcome = solve_lmi(problem, margin=0.1)
    assert problem.calls == ["CLARABEL", "SCS"]
    assert outcome.feasible and outcome.solver == "SCS"


def test_all_inaccurate_is_reported_not_raised():
    outcome = solve_lmi(_Scripted(["optimal_inaccurate", "infeasible_inaccurate"]), margin=0.1)
    assert not outcome.feasible and outcome.status == "infeasible_inaccurate"
    assert "no solver returned an accurate answer" in outcome.message


def test_infeasible_stops_the_fallback():
    problem = _Scripted(["infeasible", "optimal"])
    assert not solve_lmi(problem, margin=0.1).feasible
    assert problem.calls == ["CLARABEL"]


def test_outcome_invariants():
    with pytest.raises(ValueError):
        LMIOutcome("optimal", "CLARABEL", False, 1.0, "", 1.0)
    with pytest.raises(ValueError):
        LMIOutcome("bogus", "CLARABEL", False, None, "", 1.0)
    with pytest.raises(ValueError):
        LMIOutcome("infeasible", "CLARABEL", False, None, "", -1.0)


def test_definiteness_checks():
    assert check_negative_definite(-np.eye(3), 0.5) == (True, -1.0)
    assert check_negative_definite(-np.eye(3), 1.0)[0] is False   # strict
    assert check_positive_definite(np.diag([2.0, 3.0]), 1.0) == (True, 2.0)
    ok, lam = check_positive_definite(np.array([[1.0, 0.0], [np.inf, 1.0]]))
    assert not ok and np.isnan(lam)
    # The quadratic form of a non-symmetric matrix is that of its symmetric part.
    assert check_negative_definite(np.array([[-1.0, 10.0], [-10.0, -1.0]]))[0]
