"""Flatness inverse map (paper §II-B), a test oracle: from q^d and its derivatives to
beta^d and the inputs.

It lives with the tests, not in the library: the library never needs beta^d or u^d
apart from the control law, which at zero error and zero disturbance *is* this map
(the controller and the certificate's domain sampler evaluate (6) directly). The tests use
it to check that (6) inverts the paper's model (against the independent M, C, G of
``paper_formulas.py``) and that feeding u^d open loop flies q^d.

The required generalized force is ``tau^d = M q_ddot^d + C q_dot^d + G``; the allocation (6)
with ``tau^c := tau^d`` gives ``u1^d``, ``u3^d`` and ``beta^d``; then ``u2^d = I_Q
beta_ddot^d``. This is the control law (6) with zero errors and zero disturbance, so it
reuses :func:`lrctl.control.commanded_force` and :func:`lrctl.control.allocate`, evaluated
on Taylor jets of q^d to get ``beta^d'`` and ``beta^d''`` exactly (they need q^d up to the
4th derivative).
"""

from __future__ import annotations

import numpy as np

from lrctl.control import allocate, commanded_force
from lrctl.jets import Jet
from lrctl.reference import ReferenceTrajectory


def flat_inputs(reference: ReferenceTrajectory, p, t) -> dict[str, np.ndarray]:
    """``beta^d`` (and its two derivatives), ``u1^d``, ``u2^d``, ``u3^d`` at times ``t``.

    Parameters
    ----------
    reference : ReferenceTrajectory
    p : ndarray
        ``Plant.as_array()``.
    t : array_like
        Times [s].

    Returns
    -------
    dict of ndarray
        Keys ``beta``, ``beta_dot``, ``beta_ddot`` [rad, rad/s, rad/s^2], ``u1``, ``u3`` [N]
        and ``u2`` [N m].
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    out = {k: np.empty(t.size) for k in ("beta", "beta_dot", "beta_ddot", "u1", "u2", "u3")}
    zero = Jet(0.0)
    for i, ti in enumerate(t):
        d = reference(ti)
        q = [Jet(d[0, j], d[1, j], d[2, j]) for j in range(3)]
        q_dot = [Jet(d[1, j], d[2, j], d[3, j]) for j in range(3)]
        q_ddot = [Jet(d[2, j], d[3, j], d[4, j]) for j in range(3)]
        tau = commanded_force(q[2], q_dot[2], *([zero] * 9), *q_ddot, 0.0, 0.0, p)
        u1, u3, beta = allocate(*tau, q[2], p)
        out["beta"][i], out["beta_dot"][i], out["beta_ddot"][i] = beta.v, beta.d1, beta.d2
        out["u1"][i], out["u3"][i] = u1.v, u3.v
        out["u2"][i] = p[3] * beta.d2
    return out
