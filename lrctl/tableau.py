"""Runge-Kutta tableaus that check themselves: Dormand-Prince 5(4) and Radau IIA (order 5).

A :class:`ButcherTableau` is a small frozen dataclass whose ``__post_init__`` checks the
conditions a tableau of its order must meet (row sums ``c = A 1``, weights summing to 1,
the quadrature and low-order tree conditions, the embedded error weights and the dense
output), as diffrax's ``ButcherTableau`` does, so a mistyped coefficient fails at import
rather than as a slightly wrong simulation. :class:`RadauTableau` adds the transformed
form the Newton iterations of :func:`lrctl.integrator.radau5` use (the eigen-decomposition
of ``A^{-1}``) and checks it against ``A``.

The compiled integrators cannot take a dataclass: :meth:`ButcherTableau.arrays` gives the
tuple of arrays they read.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Coefficient checks are exact up to rounding of the decimal constants.
TOLERANCE = 1e-13


class TableauError(ValueError):
    """A tableau violates one of the conditions of its order."""


def _check(name: str, what: str, got, want) -> None:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    if got.shape != want.shape or not np.allclose(got, want, rtol=0.0, atol=TOLERANCE):
        raise TableauError(f"{name}: {what} fails (got {np.array2string(got, precision=17)}, "
                           f"want {np.array2string(want, precision=17)})")


@dataclass(frozen=True)
class ButcherTableau:
    """A Runge-Kutta method ``(A, b, c)`` with its embedded error weights and dense output.

    Parameters
    ----------
    name : str
        Used in error messages.
    order : int
        Classical order of ``b`` (checked: the quadrature conditions ``b . c^(k-1) = 1/k``
        for ``k <= order`` and the four tree conditions of orders 3 and 4).
    a : ndarray (s, s)
        Runge-Kutta matrix; ``c`` must equal its row sums.
    b, c : ndarray (s,)
        Weights (summing to 1) and nodes.
    error : ndarray
        Weights of the embedded error estimate, in the integrator's own form (see
        :data:`DOPRI5` and :data:`RADAU5` for what each checks).
    dense : ndarray
        Coefficients of the dense-output polynomial.
    explicit : bool
        Whether ``A`` must be strictly lower triangular.

    Raises
    ------
    TableauError
        Naming the condition that fails.
    """

    name: str
    order: int
    a: np.ndarray = field(repr=False)
    b: np.ndarray = field(repr=False)
    c: np.ndarray = field(repr=False)
    error: np.ndarray = field(repr=False)
    dense: np.ndarray = field(repr=False)
    explicit: bool = False

    def __post_init__(self):
        for name in ("a", "b", "c", "error", "dense"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        a, b, c, s = self.a, self.b, self.c, self.b.size
        if a.shape != (s, s) or c.shape != (s,):
            raise TableauError(f"{self.name}: A is {a.shape}, b {b.shape}, c {c.shape}; "
                               f"allowed: A (s, s), b and c (s,)")
        if self.explicit and np.any(np.triu(a) != 0.0):
            raise TableauError(f"{self.name}: an explicit method needs A strictly lower triangular")
        _check(self.name, "c = A 1 (row sums)", a.sum(axis=1), c)
        for k in range(1, self.order + 1):
            _check(self.name, f"order condition b . c^{k - 1} = 1/{k}", b @ c ** (k - 1), 1.0 / k)
        trees = {3: [("b . A c = 1/6", b @ a @ c, 1 / 6)],
                 4: [("b . (c * A c) = 1/8", b @ (c * (a @ c)), 1 / 8),
                     ("b . A c^2 = 1/12", b @ a @ c**2, 1 / 12),
                     ("b . A A c = 1/24", b @ a @ a @ c, 1 / 24)]}
        for order, conditions in trees.items():
            if self.order >= order:
                for what, got, want in conditions:
                    _check(self.name, f"order condition {what}", got, want)
        self._check_parts()

    def _check_parts(self) -> None:
        """Dormand-Prince's FSAL error weights and quartic dense output."""
        s = self.b.size
        # error = b - b_hat over the s stages and the FSAL stage: it sums to 0, and
        # b_hat = b - error is a 4th-order quadrature.
        c_fsal = np.append(self.c, 1.0)
        b_hat = np.append(self.b, 0.0) - self.error
        _check(self.name, "error weights summing to 0", self.error.sum(), 0.0)
        for k in range(1, self.order):
            _check(self.name, f"embedded order condition b_hat . c^{k - 1} = 1/{k}", b_hat @ c_fsal ** (k - 1), 1.0 / k)
        # x(t + theta h) = x + h sum_r k_r sum_m P[r, m] theta^(m+1): the slope at theta = 0
        # is k_0 and the value at theta = 1 the step's.
        _check(self.name, "dense output starting along k_0", self.dense[:, 0], np.eye(s + 1)[0])
        _check(self.name, "dense output ending at the step", self.dense.sum(axis=1), np.append(self.b, 0.0))

    def arrays(self) -> tuple:
        """The tuple of arrays the compiled integrator reads."""
        return (self.c, self.a, self.b, self.error, self.dense)


@dataclass(frozen=True)
class RadauTableau(ButcherTableau):
    """Radau IIA with the transformed form of ``scipy.integrate.Radau``.

    ``T`` and ``TI = T^{-1}`` bring ``A^{-1}`` to block diagonal form, one real eigenvalue
    ``mu[0]`` and the pair ``mu[1] +- i mu[2]`` (checked); ``error`` are the weights
    ``E`` of the error estimate ``(I/(h gamma) - J)^{-1} (f(x) + Z E / h)`` (checked: it
    vanishes on polynomials of degree <= 3); ``dense`` gives the collocation polynomial
    ``x + Q (s, s^2, s^3)`` with ``Q = Z^T P`` (checked: it passes through every stage).
    """

    t: np.ndarray = field(default=None, repr=False)
    ti: np.ndarray = field(default=None, repr=False)
    mu: np.ndarray = field(default=None, repr=False)

    def _check_parts(self) -> None:
        for name in ("t", "ti", "mu"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        a, c, s = self.a, self.c, self.b.size
        _check(self.name, "stiff accuracy b = A[-1]", a[-1], self.b)
        _check(self.name, "TI T = I", self.ti @ self.t, np.eye(s))
        m0, m1, m2 = self.mu
        blocks = np.array([[m0, 0.0, 0.0], [0.0, m1, -m2], [0.0, m2, m1]])
        _check(self.name, "TI A^-1 T = diag(mu_real, [[mu_re, -mu_im], [mu_im, mu_re]])",
               self.ti @ np.linalg.inv(a) @ self.t, blocks)
        # x = t: Z_i = c_i h, f = 1; x = t^k (k = 2, 3): Z_i = (c_i h)^k, f(0) = 0.
        _check(self.name, "error estimate exact for x = t", 1.0 + self.error @ c, 0.0)
        for k in (2, 3):
            _check(self.name, f"error estimate exact for x = t^{k}", self.error @ c**k, 0.0)
        vander = np.vander(c, s + 1, increasing=True)[:, 1:]  # c_i^(m+1)
        _check(self.name, "dense output through the stages", self.dense @ vander.T, np.eye(s))

    def arrays(self) -> tuple:
        return (self.c, self.error, self.mu, self.t, self.ti, self.dense)


def _dopri5() -> ButcherTableau:
    """Dormand-Prince 5(4) with the error weights and dense output of scipy's ``RK45``."""
    return ButcherTableau(
        name="Dormand-Prince 5(4)", order=5, explicit=True,
        c=[0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0],
        a=[[0, 0, 0, 0, 0, 0],
           [1 / 5, 0, 0, 0, 0, 0],
           [3 / 40, 9 / 40, 0, 0, 0, 0],
           [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
           [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
           [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0]],
        b=[35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
        error=[-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40],
        dense=[
            [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
            [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
            [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
            [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
            [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
        ])


def _radau5() -> RadauTableau:
    """Radau IIA of order 5 (Hairer & Wanner IV.5, Table 5.6) in scipy's ``Radau`` form."""
    s6 = 6 ** 0.5
    mu_real = 3 + 3 ** (2 / 3) - 3 ** (1 / 3)
    mu_complex = 3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3)) - 0.5j * (3 ** (5 / 6) + 3 ** (7 / 6))
    a = [[(88 - 7 * s6) / 360, (296 - 169 * s6) / 1800, (-2 + 3 * s6) / 225],
         [(296 + 169 * s6) / 1800, (88 + 7 * s6) / 360, (-2 - 3 * s6) / 225],
         [(16 - s6) / 36, (16 + s6) / 36, 1 / 9]]
    return RadauTableau(
        name="Radau IIA (order 5)", order=5, a=a, b=a[-1],
        c=[(4 - s6) / 10, (4 + s6) / 10, 1.0],
        error=np.array([-13 - 7 * s6, -13 + 7 * s6, -1.0]) / 3,
        dense=[[13 / 3 + 7 * s6 / 3, -23 / 3 - 22 * s6 / 3, 10 / 3 + 5 * s6],
               [13 / 3 - 7 * s6 / 3, -23 / 3 + 22 * s6 / 3, 10 / 3 - 5 * s6],
               [1 / 3, -8 / 3, 10 / 3]],
        mu=[mu_real, mu_complex.real, mu_complex.imag],
        t=[[0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
           [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
           [1.0, 1.0, 0.0]],
        ti=[[4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
            [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
            [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])


#: The tableau of :func:`lrctl.integrator.dopri5`.
DOPRI5 = _dopri5()
#: The tableau of :func:`lrctl.integrator.radau5`.
RADAU5 = _radau5()
