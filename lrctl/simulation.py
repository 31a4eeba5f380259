"""Closed-loop simulation: run a scenario's loop and return a typed :class:`Simulation`.

The loops themselves (vector fields, state layout, argument packing) are in
:mod:`lrctl.closed_loop`; the solvers in :mod:`lrctl.integrator`. This module chooses the
solver, integrates, and logs the signals a reader needs (references, controls, Lyapunov
functions, estimation errors) at the output samples.

``ehgo`` (20 states, 22 with the carrier command filter; stiff for small eps) is integrated by the compiled Radau IIA, in
the integrated state of :mod:`lrctl.closed_loop` (the platform chains of the observer in
scaled error coordinates; the samples are converted back to the raw estimates), with
per-state absolute tolerances in the observer's scale
(:func:`lrctl.closed_loop.absolute_tolerances`); ``state`` and ``nominal`` (no observer,
not stiff, a Python right-hand side on jets) by Dormand-Prince as plain Python
(:func:`solver_for`).

With an ``[implementation]`` table the ``ehgo`` loop is the sampled-data one of
:mod:`lrctl.sampled` instead (controller and observer at ``rate_hz``, ``integrator =
"sampled"``), logged the same way; ``state`` and ``nominal`` stay the continuous
references on true states.

A run that leaves the domain stops at once and is returned with ``status = "diverged"``
and the reason; one that exhausts its wall-clock budget with ``status = "budget"``. Their
samples end at the stop time.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from dataclasses import dataclass, field

import numpy as np

from . import aot, integrator
from .dopri5 import dopri5
from .radau5 import radau5
from .closed_loop import (BETA_INDEX, DOMAIN_TEXT, ESTIMATE_STATES, FILTER_AT, FILTER_STATES, PLANT_STATES, EhgoArgs,  # noqa: F401
                          StateFeedback, absolute_tolerances, ehgo_args, ehgo_closed_loop, ehgo_controls,
                          ehgo_rhs, initial_state, integrated_state, raw_state)
from .jit import njit
from .reference import (ReferenceTrajectory, disturbance_derivatives, disturbance_series,
                        reference_derivatives, reference_series)
from .sampled import simulate_sampled
from .scenario import Scenario
from .tableau import DOPRI5, RADAU5

__all__ = ["Simulation", "TrackingError", "simulate", "output_times", "initial_state", "StateFeedback",
           "ERROR_CHANNELS", "solver_for"]

#: Largest integrator step [s]; the reference and disturbances vary on a ~0.1 s scale.
MAX_STEP = 0.05
MAX_STEPS = 20_000_000
#: The tracking-error channels: (signal, its desired value). beta's is the command the
#: controller used.
ERROR_CHANNELS = {"x": ("x", "x_d"), "y": ("y", "y_d"), "alpha": ("alpha", "alpha_d"), "beta": ("beta", "beta_c")}

integrator.register_model(EhgoArgs, ehgo_rhs)

#: The sources compiled into the EHGO kernels (:func:`_ehgo_radau5`, the sampled-data loop
#: of :mod:`lrctl.sampled`, and :func:`lrctl.closed_loop.ehgo_closed_loop` with the laws
#: it inlines, and the compiled clock of :mod:`lrctl.jit`).
KERNEL_SOURCES = ("tableau.py", "integrator.py", "radau5.py", "closed_loop.py", "sampled.py", "control.py",
                  "model.py", "observer.py", "reference.py", "simulation.py", "jit.py")


def drop_stale_kernels(package: Path, sources=KERNEL_SOURCES,
                       kernels=("simulation", "closed_loop", "sampled")) -> bool:
    """Delete numba's cached EHGO kernels in ``package/__pycache__`` if their sources changed.

    numba's disk cache checks only the file that defines a compiled function, not the
    files whose functions it inlines, so an edit to ``radau5.py`` would otherwise keep the
    old compiled integrator (seen while developing). A digest of every source in
    ``sources`` is kept beside the cache; when it differs, the index files of the modules
    in ``kernels`` go, and numba recompiles them once. Returns whether it deleted anything.
    A cache folder that cannot be written is left alone (numba then uses its own
    per-user cache, which this does not manage).
    """
    cache = package / "__pycache__"
    try:
        digest = hashlib.sha256(b"".join((package / name).read_bytes() for name in sources)).hexdigest()
        stamp = cache / "lrctl-kernels.sha256"
        if stamp.is_file() and stamp.read_text() == digest:
            return False
        stale = [f for module in kernels for f in cache.glob(f"{module}.*.nbi")]
        for index in stale:
            index.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False
    return bool(stale)


drop_stale_kernels(Path(__file__).resolve().parent)


@njit(cache=True)
def _ehgo_radau5(args, x0, t_out, rtol, atol, max_step, max_steps, tableau, deadline, report):
    """:func:`lrctl.radau5.radau5` compiled for the EHGO loop."""
    return radau5(args, x0, t_out, rtol, atol, max_step, max_steps, tableau, deadline, report)


def _kernel_examples() -> dict:
    """Arguments of the types :func:`simulate` passes to the kernels :mod:`lrctl.aot`
    compiles (those of the default scenario; no kernel is called)."""
    from .scenario import default_scenario

    sc = default_scenario()
    args = ehgo_args(sc)
    n = FILTER_AT
    ts = np.zeros(2)
    return {
        "ehgo_radau5": (args, np.zeros(n), ts, sc.simulation.rtol, np.ones(n), MAX_STEP, MAX_STEPS,
                        RADAU5.arrays(), np.inf, False),
        "ehgo_controls": (ts, np.zeros((2, n)), args),
        "reference_series": (ts, ReferenceTrajectory(sc.reference).packed()),
        "disturbance_series": (ts, sc.disturbance.as_array(), 2),
        "reference_derivatives": (0.0, ReferenceTrajectory(sc.reference).packed()),
        "disturbance_derivatives": (0.0, sc.disturbance.as_array(), 2),
    }


#: The kernels of one ehgo run, and those that log it, compiled ahead of time when they can
#: be (:mod:`lrctl.aot`): a warm run imports no numba. ``KERNELS.ready()`` loads or builds
#: them at once. The reference and the disturbances at one time (a float) are there too:
#: ``lrctl verify`` reads them at t = 0 from Python, and numba's import and cache load for
#: those two calls cost it 0.6-0.9 s.
KERNELS = aot.provide({"ehgo_radau5": _ehgo_radau5, "ehgo_controls": ehgo_controls, "reference_series": reference_series,
             "disturbance_series": disturbance_series, "reference_derivatives": reference_derivatives,
             "disturbance_derivatives": disturbance_derivatives},
             _kernel_examples, KERNEL_SOURCES + ("aot.py",))


def solver_for(mode: str):
    """``(name, solver, tableau)`` of a mode: the compiled Radau IIA for ``ehgo``, and
    Dormand-Prince as plain Python for the state-feedback modes (no observer, not stiff,
    a Python right-hand side on jets, which an implicit method would have to
    differentiate by 8 more evaluations a Jacobian)."""
    if mode == "ehgo":
        return "radau5", _ehgo_radau5, RADAU5
    return "dopri5", dopri5, DOPRI5


@dataclass(frozen=True)
class TrackingError:
    """Statistics of one tracking-error channel ``|signal - desired|`` over a run.

    Attributes
    ----------
    max, rms : float
        Over every sample.
    max_after_settle : float
        Over the samples at or after ``simulation.settle_time``.
    """

    max: float
    rms: float
    max_after_settle: float


@dataclass(frozen=True)
class Simulation:
    """The outcome of :func:`simulate`, in the spirit of python-control's ``TimeResponseData``.

    Attributes
    ----------
    scenario : Scenario
        The scenario that ran (with the overrides of :func:`simulate` applied).
    mode : str
        ``"ehgo"``, ``"state"`` or ``"nominal"``.
    eps : float
        Observer parameter [s].
    t : ndarray (n,)
        Output times [s], up to the stop time.
    states : ndarray (n, 8)
        Plant states, columns :data:`lrctl.closed_loop.PLANT_STATES` (SI units).
    estimates : ndarray (n, 12) or None
        The EHGO's estimates (``ehgo`` mode), columns :data:`lrctl.closed_loop.ESTIMATE_STATES`,
        raw: the integrator carries the platform chains in scaled error coordinates and
        they are converted back (:func:`lrctl.closed_loop.raw_state`). With
        ``observer.carrier = "filter"`` the last one estimates sigma_beta, and the
        command filter's states are the signals of :data:`lrctl.closed_loop.FILTER_STATES`.
    signals : dict of str to ndarray (n,)
        Every logged signal by name (the columns of ``timeseries.csv`` after ``t``): states,
        references, controls, ``V_e``, ``V_beta``, and in ``ehgo`` mode the estimates and
        their errors.
    errors : dict of str to TrackingError, or None
        Per channel of :data:`ERROR_CHANNELS`; None unless ``status == "ok"``.
    status : str
        ``"ok"``, ``"diverged"`` (the state left the domain, or the solver failed) or
        ``"budget"`` (the wall-clock budget ran out).
    message : str
        What happened, with the stop time.
    t_stop : float
        Time the integration reached [s].
    simulate_s : float
        Wall time of the integration alone [s].
    integrator : str
        ``"radau5"`` or ``"dopri5"``; ``"sampled"`` for the loop of ``[implementation]``.
    counts : dict
        :data:`lrctl.integrator.COUNT_NAMES` to int (sampled-data runs: ``samples`` and
        ``plant_steps``).
    saturated_s : float or None
        Time with a rotor at a thrust limit [s] (with ``[actuators]``, else None).
    rate_limited_s : float or None
        Time with a rotor's force set by its rate limit [s] (with
        ``actuators.thrust_rate_max``, else None).

    Examples
    --------
    >>> from lrctl.scenario import default_scenario
    >>> run = simulate(default_scenario(), eps=0.01, t_final=2.0)
    >>> run.status, run.states.shape
    ('ok', (1001, 8))
    >>> err = run.errors["x"]
    >>> bool(err.max_after_settle <= err.max), type(err).__name__
    (True, 'TrackingError')
    """

    scenario: Scenario = field(repr=False)
    mode: str
    eps: float
    t: np.ndarray = field(repr=False)
    states: np.ndarray = field(repr=False)
    estimates: np.ndarray | None = field(repr=False)
    signals: dict = field(repr=False)
    errors: dict | None = field(repr=False)
    status: str
    message: str
    t_stop: float
    simulate_s: float
    integrator: str
    counts: dict = field(repr=False)
    saturated_s: float | None = None
    rate_limited_s: float | None = None

    @property
    def ok(self) -> bool:
        """Whether the run reached ``t_final`` inside the domain."""
        return self.status == "ok"

    @property
    def series(self) -> dict:
        """The same dict as :attr:`signals` (the name the output and report code use)."""
        return self.signals

    def to_pandas(self):
        """The logged signals as a ``pandas.DataFrame`` indexed by ``t``.

        Raises
        ------
        ImportError
            If pandas is not installed (it is optional for lrctl).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Simulation.to_pandas() needs pandas, which is not installed: "
                              "pip install pandas") from None
        return pd.DataFrame(self.signals, index=pd.Index(self.t, name="t"))

    def plot(self, kind: str = "tracking"):
        """Draw the run with matplotlib (imported only now) and return the figure.

        Parameters
        ----------
        kind : {"tracking", "estimation"}
            The paper's Fig. 2 (x, y, alpha and beta against their references), or the
            EHGO's estimation errors (``ehgo`` mode only).
        """
        from . import plots

        if kind == "tracking":
            return plots.tracking_figure(self)
        if kind == "estimation" and self.estimates is not None:
            return plots.estimation_figure(self)
        allowed = "'tracking' or 'estimation'" if self.estimates is not None else "'tracking' (no observer in this mode)"
        raise ValueError(f"kind={kind!r} is not allowed; allowed: {allowed}")


def output_times(scenario: Scenario) -> np.ndarray:
    """The output grid ``0, output_dt, ..., t_final`` (t_final always included) [s]."""
    sim = scenario.simulation
    n = int(round(sim.t_final / sim.output_dt))
    t = np.linspace(0.0, n * sim.output_dt, n + 1)
    if t[-1] < sim.t_final - 1e-12:
        t = np.append(t, sim.t_final)
    return np.minimum(t, sim.t_final)


def _overridden(scenario: Scenario, mode, eps, t_final, rtol, atol) -> Scenario:
    """``scenario`` with the given fields replaced, validated as the loader validates them."""
    changes = {"simulation.mode": mode, "observer.eps": eps, "simulation.t_final": t_final,
               "simulation.rtol": rtol, "simulation.atol": atol}
    changes = {name: value for name, value in changes.items() if value is not None}
    return scenario.replace(**changes) if changes else scenario


def simulate(scenario: Scenario, *, mode: str | None = None, eps: float | None = None,
             t_final: float | None = None, rtol: float | None = None, atol: float | None = None,
             max_wall_s: float | None = None, progress=None) -> Simulation:
    """Simulate the closed loop of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    mode : {"ehgo", "state", "nominal"}, optional
        Overrides ``simulation.mode`` (the default scenario's is ``"ehgo"``).
    eps : float, optional
        Overrides ``observer.eps`` [s].
    t_final : float, optional
        Overrides ``simulation.t_final`` [s].
    rtol, atol : float, optional
        Override ``simulation.rtol`` and ``simulation.atol``.
    max_wall_s : float, optional
        Wall-clock budget of the integration [s] (default: ``simulation.max_wall_s``);
        beyond it the run stops with ``status = "budget"``.
    progress : callable, optional
        ``progress(t, t_final)``, called from the integrator every
        :data:`lrctl.integrator.CHECK_EVERY` step attempts.

    Returns
    -------
    Simulation
        Never raises for a diverging run: its ``status`` says so.

    Raises
    ------
    lrctl.exceptions.ConfigError
        If an override is not allowed (naming the field and what is allowed).

    Examples
    --------
    >>> from lrctl.scenario import default_scenario
    >>> run = simulate(default_scenario(), mode="nominal", t_final=1.5)
    >>> run.ok, run.estimates is None
    (True, True)
    """
    sc = _overridden(scenario, mode, eps, t_final, rtol, atol)
    if sc.implementation is not None and sc.simulation.mode == "ehgo":
        return _simulate_sampled(sc)  # state and nominal stay the continuous references
    mode = sc.simulation.mode
    sim = sc.simulation
    max_wall_s = sim.max_wall_s if max_wall_s is None else max_wall_s
    t_out = output_times(sc)
    x0 = initial_state(sc, mode)
    if mode == "ehgo":
        x0 = integrated_state(sc, x0, t_out[0])
    args = ehgo_args(sc) if mode == "ehgo" else StateFeedback(sc, disturbance_known=(mode == "state"))
    method, solver, tableau = solver_for(mode)
    sol = integrator.integrate(solver, args, x0, t_out, rtol=sim.rtol, atol=absolute_tolerances(sc, mode),
                               max_step=MAX_STEP,
                               max_steps=MAX_STEPS, tableau=tableau, max_wall_s=max_wall_s, progress=progress)
    n_ok = int(np.searchsorted(t_out, sol.t_stop, side="right"))
    if sol.status != integrator.STATUS_OK:
        n_ok = max(1, min(n_ok, int(np.all(np.isfinite(sol.x), axis=1).sum())))
    t, x = t_out[:n_ok], sol.x[:n_ok]
    controls = None
    if mode == "ehgo":
        controls = ehgo_controls(t, np.ascontiguousarray(x), args)
        x = raw_state(sc, x, t)
    signals = _signals(sc, mode, t, x, args, controls=controls)
    if sol.status == integrator.STATUS_OK:
        verdict, message = "ok", f"reached t = {sol.t_stop:.6g} s"
    elif sol.status in (integrator.STATUS_BUDGET, integrator.STATUS_TOO_MANY_STEPS):
        # Both budgets, of wall-clock time and of steps, end a run that did not finish.
        limit = f"{max_wall_s:g} s" if sol.status == integrator.STATUS_BUDGET else f"{MAX_STEPS} step attempts"
        verdict = "budget"
        message = f"stopped at t = {sol.t_stop:.6g} s: {integrator.STATUS_TEXT[sol.status]} ({limit})"
    else:
        why = DOMAIN_TEXT[sol.status] if sol.status > 0 else integrator.STATUS_TEXT[sol.status]
        verdict, message = "diverged", f"diverged at t = {sol.t_stop:.6g} s: {why}"
    return Simulation(
        scenario=sc, mode=mode, eps=float(sc.observer.eps), t=t, states=x[:, :8],
        estimates=x[:, 8:FILTER_AT] if mode == "ehgo" else None, signals=signals,
        errors=_tracking_errors(signals, t, sim.settle_time) if verdict == "ok" else None,
        status=verdict, message=message, t_stop=sol.t_stop, simulate_s=sol.elapsed_s,
        integrator=method, counts=sol.counts)


def _simulate_sampled(sc: Scenario) -> Simulation:
    """The sampled-data loop of ``[implementation]`` (:mod:`lrctl.sampled`), logged like
    the continuous one (plus ``saturated``, 0/1, with ``[actuators]``, and ``rate_limited``,
    0/1, with a rate limit)."""
    args = ehgo_args(sc)
    run = simulate_sampled(sc, args, initial_state(sc, "ehgo"))
    signals = _signals(sc, "ehgo", run.t, run.x, args, controls=(run.u.T, run.acc.T))
    if sc.actuators is not None:
        signals["saturated"] = run.clipped
    rated = sc.actuators is not None and sc.actuators.thrust_rate_max is not None
    if rated:
        signals["rate_limited"] = run.rate_limited
    verdict = "ok" if run.ok else "diverged"
    return Simulation(
        scenario=sc, mode="ehgo", eps=float(sc.observer.eps), t=run.t, states=run.x[:, :8],
        estimates=run.x[:, 8:FILTER_AT], signals=signals,
        errors=_tracking_errors(signals, run.t, sc.simulation.settle_time) if run.ok else None,
        status=verdict, message=run.message, t_stop=run.t_stop, simulate_s=run.simulate_s,
        integrator="sampled", counts=run.counts,
        saturated_s=run.saturated_s if sc.actuators is not None else None,
        rate_limited_s=run.rate_limited_s if rated else None)


def _tracking_errors(signals: dict, t: np.ndarray, settle_time: float) -> dict:
    """:class:`TrackingError` of every channel of :data:`ERROR_CHANNELS`."""
    after = t >= settle_time
    out = {}
    for name, (actual, desired) in ERROR_CHANNELS.items():
        err = np.abs(signals[actual] - signals[desired])
        out[name] = TrackingError(max=float(err.max()), rms=float(np.sqrt(np.mean(err**2))),
                                  max_after_settle=float(err[after].max()))
    return out


def lyapunov_weights(gains):
    """``(P_e, P_beta)`` solving ``P A + A^T P = -I`` for A_e and A_beta (eqs. (11), (12)).

    ``lrctl.stability.lyapunov`` solves the same equations two ways and reports residuals;
    here they only weigh the logged V_e and V_beta. For these 6x6 and 2x2 matrices the
    Kronecker form ``(A^T (x) I + I (x) A^T) vec(P) = -vec(I)`` solved by numpy does it
    without importing scipy.linalg (0.3 s of a 0.5 s run).
    """
    weights = []
    for A in (gains.platform_matrix(), gains.carrier_matrix()):
        n = A.shape[0]
        eye = np.eye(n)
        P = np.linalg.solve(np.kron(A.T, eye) + np.kron(eye, A.T), -eye.ravel()).reshape(n, n)
        weights.append(0.5 * (P + P.T))
    return tuple(weights)


def _signals(scenario: Scenario, mode: str, t: np.ndarray, x: np.ndarray, args, controls=None) -> dict:
    """Logged signals at the output samples (states, references, controls, errors, V).

    ``controls``: ``(u (4, n): u1, u2, u3, beta^c-hat; the true q2' (3, n))``, required in
    ``ehgo`` mode (the sampled loop's are held, not a function of the state; the
    continuous loop's come from :func:`lrctl.closed_loop.ehgo_controls`); the state
    feedback loops compute theirs.
    """
    ref = ReferenceTrajectory(scenario.reference)
    qd = ref(t)
    truth = StateFeedback(scenario, disturbance_known=True)
    X = x.T
    if controls is not None:
        u, acc = controls
    else:
        dX = np.empty_like(X)
        u = np.array(args.closed_loop(t, X, dX))
        acc = dX[3:6]
    # The paper's beta^c: the state-feedback command at the true state, differentiated
    # along the trajectory actually flown.
    _, _, bc, bc_d, _ = truth.carrier_command(t, X, acc)
    n = t.size
    beta_true = np.stack([bc, bc_d], axis=1)
    u = u.T
    series = {name: x[:, j] for j, name in enumerate(PLANT_STATES)}
    for j, axis in enumerate(("x", "y", "alpha")):
        series[f"{axis}_d"] = qd[:, 0, j]
    series["beta_c"] = u[:, 3]
    series["beta_c_true"] = beta_true[:, 0]
    series["beta_c_true_dot"] = beta_true[:, 1]
    series["u1"], series["u2"], series["u3"] = u[:, 0], u[:, 1], u[:, 2]
    e = np.concatenate([x[:, 0:3] - qd[:, 0, :], x[:, 3:6] - qd[:, 1, :]], axis=1)
    b = np.stack([x[:, 6] - beta_true[:, 0], x[:, 7] - beta_true[:, 1]], axis=1)
    P_e, P_b = lyapunov_weights(scenario.gains)
    series["V_e"] = np.einsum("ni,ij,nj->n", e, P_e, e)
    series["V_beta"] = np.einsum("ni,ij,nj->n", b, P_b, b)
    if mode == "ehgo":
        for j, name in enumerate(ESTIMATE_STATES):
            series[name] = x[:, 8 + j]
        sig = truth.signals(t)[1][0].T
        true_chi = np.concatenate([e, sig[:, :3]], axis=1)
        for j, name in enumerate(ESTIMATE_STATES[:9]):
            series[name.replace("_hat", "_err")] = true_chi[:, j] - x[:, 8 + j]
        if scenario.observer.carrier == "filter":
            # The beta channel measures beta - beta_f and estimates (beta - beta_f)' and sigma_beta.
            for j, name in enumerate(FILTER_STATES):
                series[name] = x[:, FILTER_AT + j]
            series["beta1_err"] = (x[:, 6] - x[:, FILTER_AT]) - x[:, 17]
            series["beta2_err"] = (x[:, 7] - x[:, FILTER_AT + 1]) - x[:, 18]
            series["varsigma_beta_err"] = sig[:, 3] - x[:, 19]
            return series
        # The beta channel measures beta - beta^c-hat; its rate and lumped disturbance are
        # compared with the state-feedback beta^c along the trajectory (beta^c'' by central
        # differences of the exact beta^c' samples).
        series["beta1_err"] = (x[:, 6] - u[:, 3]) - x[:, 17]
        series["beta2_err"] = b[:, 1] - x[:, 18]
        bc_dd = np.gradient(beta_true[:, 1], t) if n > 2 else np.zeros(n)
        series["varsigma_beta_err"] = (sig[:, 3] - bc_dd) - x[:, 19]
    return series
