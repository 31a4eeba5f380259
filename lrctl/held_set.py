"""Omega along a run: the certificate's set in the loop's logged signals.

The certificate claims that the loop stays in a set Omega, a product of factors ``v^T W v
<= level``, each ``v`` a function of the state in the coordinates of its comparison system.
Which coordinates depends on the carrier design (:func:`lrctl.stability.carrier_design.held_set`):

- the paper's: ``e = (q1 - q^d, q1' - q^d')`` in Omega_e and ``beta~ = (beta - beta^c,
  beta' - beta^c')`` in Omega_beta;
- the command filters: ``b = (beta - beta_f, beta' - beta_f')`` in Omega_beta (the carrier
  observer measures ``beta - beta_f``), and ``z1 = beta_f - beta^c`` held to the filter's room
  (and ``z2 = beta_f'`` for the fixed filter, whose ``z`` is slow).

Every place that asks whether a run stayed inside asks this module, with the factors the
certificate was built on: the empirical eps* (:mod:`lrctl.empirical`), a sweep's
``left_omega`` (:mod:`lrctl.sweeping`) and the report's Omega figure. The simulator's own
``V_e`` and ``V_beta`` series weigh ``e`` and ``beta~`` with the Lyapunov ``P_e`` and
``P_beta``; the certificate's Omega_e is shaped by its own ``P`` (Boyd's ellipsoid in the
tight construction), so those series are not levels of Omega.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .reference import ReferenceTrajectory

__all__ = ["COORDINATES", "HeldFactor", "coordinates", "factor_values", "inside_samples", "used"]

#: The coordinates a factor may be taken in: name -> (dimension, formula).
COORDINATES = {
    "e": (6, "(q1 - q^d, q1' - q^d')"),
    "beta~": (2, "(beta - beta^c, beta' - beta^c')"),
    "b": (2, "(beta - beta_f, beta' - beta_f')"),
    "z1": (1, "beta_f - beta^c"),
    "z2": (1, "beta_f'"),
}


@dataclass(frozen=True)
class HeldFactor:
    """One factor ``v^T weight v <= level`` of Omega, ``v`` in :data:`COORDINATES` [SI units].

    Attributes
    ----------
    label : str
        The certificate's name of the factor (``"Omega_e"``, ``"Omega_beta"``, ...).
    coordinates : str
        A key of :data:`COORDINATES`.
    weight : ndarray (k, k)
        Symmetric positive definite, k the coordinates' dimension.
    level : float
        Positive and finite.
    """

    label: str
    coordinates: str
    weight: np.ndarray
    level: float

    def __post_init__(self):
        if self.coordinates not in COORDINATES:
            raise ValueError(f"HeldFactor {self.label!r}: coordinates {self.coordinates!r} is not one of "
                             f"{', '.join(COORDINATES)}")
        k = COORDINATES[self.coordinates][0]
        W = np.asarray(self.weight, dtype=float)
        if W.shape != (k, k) or not np.all(np.isfinite(W)) or not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
            raise ValueError(f"HeldFactor {self.label!r}: weight must be a finite symmetric {k}x{k} matrix, "
                             f"got shape {W.shape}")
        if np.linalg.eigvalsh(W)[0] <= 0.0:
            raise ValueError(f"HeldFactor {self.label!r}: weight must be positive definite")
        if not (np.isfinite(self.level) and self.level > 0.0):
            raise ValueError(f"HeldFactor {self.label!r}: level must be positive and finite, got {self.level!r}")
        object.__setattr__(self, "weight", W)
        object.__setattr__(self, "level", float(self.level))

    @property
    def formula(self) -> str:
        return f"v^T W v <= {self.level:.6g}, v = {COORDINATES[self.coordinates][1]}"


def coordinates(result, name: str) -> np.ndarray:
    """The coordinates ``name`` (:data:`COORDINATES`) along a simulation, ``(n, k)``.

    Raises
    ------
    ValueError
        The run does not log them (``b``, ``z1``, ``z2`` need the command filter's states).
    """
    s = result.series
    if name == "e":
        qd = ReferenceTrajectory(result.scenario.reference)(result.t)
        q = np.stack([s["x"], s["y"], s["alpha"]], axis=1)
        qdot = np.stack([s["x_dot"], s["y_dot"], s["alpha_dot"]], axis=1)
        return np.concatenate([q - qd[:, 0, :], qdot - qd[:, 1, :]], axis=1)
    if name == "beta~":
        return np.stack([s["beta"] - s["beta_c_true"], s["beta_dot"] - s["beta_c_true_dot"]], axis=1)
    if name not in COORDINATES:
        raise ValueError(f"unknown coordinates {name!r}: one of {', '.join(COORDINATES)}")
    if "beta_f" not in s:
        raise ValueError(f"the coordinates {name} = {COORDINATES[name][1]} need the command filter's "
                         f"states, which this run ({result.mode}, observer.carrier = "
                         f"{result.scenario.observer.carrier!r}) does not log")
    if name == "b":
        return np.stack([s["beta"] - s["beta_f"], s["beta_dot"] - s["beta_f_dot"]], axis=1)
    if name == "z1":
        return (s["beta_f"] - s["beta_c_true"])[:, None]
    return s["beta_f_dot"][:, None]


def factor_values(result, factor: HeldFactor) -> np.ndarray:
    """``v(t)^T W v(t)`` at the output samples of ``result``."""
    v = coordinates(result, factor.coordinates)
    return np.einsum("ni,ij,nj->n", v, factor.weight, v)


def inside_samples(result, held) -> np.ndarray:
    """Per output sample: every factor of ``held`` at or below its level (NaN is outside)."""
    ok = np.ones(result.t.size, dtype=bool)
    for f in held:
        ok &= factor_values(result, f) <= f.level
    return ok


def used(result, held) -> dict[str, float | None]:
    """Per factor: ``max_t v^T W v / level`` over the finite samples (<= 1 inside; None when
    no sample is finite)."""
    out = {}
    for f in held:
        V = factor_values(result, f)
        V = V[np.isfinite(V)]
        out[f.label] = float(np.max(V)) / f.level if V.size else None
    return out
