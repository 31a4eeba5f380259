"""The carrier observer designs side by side: the report's section on ``observer.carrier``.

The paper's design (``"paper"``: the carrier EHGO driven by ``beta - beta^c-hat``) and the
command filter (``"filter"``: the EHGO driven by ``beta - beta_f``, :mod:`lrctl.closed_loop`)
at the bandwidths :data:`BANDWIDTHS`, each run by :func:`lrctl.simulate` on two cases:

- the scenario itself, at its eps;
- a hover (reference held at the origin, no disturbance) whose platform disturbance estimate
  starts off by :data:`HOVER_ESTIMATE`, at eps and eps/2: the case where the paper's
  carrier estimates peak (the platform's estimation error reaches them through
  ``nu = beta^c - beta^c-hat``, amplified by ``rho_i / eps^i``).

Per run: the post-settle tracking errors, ``|beta - beta^c|`` against the command at the
true state, the peaks of ``|u2|``, of the three carrier estimates and of ``|nu|``.

Beside the runs, what each design's certificate can say, from numbers :func:`lrctl.verify`
already computed: for the paper's design the gain of its carrier coupling against the
carrier observer's own ``A0`` (:func:`lrctl.stability.carrier.paper_coupling_ratio`, which
grows like ``1/eps^2``); for the filter the lag ``2 sup |beta^c'| / w`` against the room
``delta - delta_b`` its domain leaves (:func:`lrctl.stability.carrier.filter_lag`), the
bandwidth that room needs, and that bandwidth against the observer's own speed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..plots import plt
from ..scenario import Scenario
from ..simulation import Simulation, simulate
from ..stability.carrier import FILTER_SPLITS, filter_constants, filter_lag, lag_bandwidth, paper_coupling_ratio, thrust_floor
from ..stability.certificate import Certificate

#: Command-filter bandwidths compared with the paper's design [rad/s] (the scenario's own is
#: added when it is a filter design).
BANDWIDTHS = (20.0, 60.0, 200.0)
#: The hover case: the initial platform disturbance estimate (the true one is 0) [m/s^2,
#: m/s^2, rad/s^2], its duration [s] and the eps factors it is run at.
HOVER_ESTIMATE = (-0.5, -0.5, 0.0)
HOVER_DURATION = 5.0
HOVER_EPS_FACTORS = (1.0, 0.5)
#: The figure's id in the report.
FIGURE_ID = "fig-carrier"


def design_scenario(scenario: Scenario, omega: float | None) -> Scenario:
    """``scenario`` with the paper's carrier design (``omega`` None) or the command filter at
    bandwidth ``omega`` [rad/s]."""
    if omega is None:
        return scenario.replace(**{"observer.carrier": "paper", "observer.carrier_bandwidth": None,
                                   "observer.carrier_bandwidth_ratio": None})
    return scenario.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth": float(omega),
                               "observer.carrier_bandwidth_ratio": None})


def hover(scenario: Scenario) -> Scenario:
    """The hover case of ``scenario`` (module docstring)."""
    none: list = []
    return scenario.with_(
        reference={"segments": [{"target": [0.0, 0.0, 0.0], "duration": HOVER_DURATION}]},
        disturbance={"x": none, "y": none, "alpha": none, "beta": none},
        simulation={"initial_estimate": {"sigma_q": list(HOVER_ESTIMATE)}})


def design_label(omega: float | None) -> str:
    return "paper" if omega is None else f"filter, ω = {omega:g} rad/s"


@dataclasses.dataclass(frozen=True)
class DesignRun:
    """One design on one case.

    Attributes
    ----------
    omega : float or None
        The filter's bandwidth [rad/s]; None for the paper's design.
    case : str
        ``"scenario"`` or ``"hover"``.
    eps : float
    run : Simulation
    errors : dict or None
        Post-settle max of ``|x - x^d|``, ``|y - y^d|`` [m], ``|alpha - alpha^d|`` and
        ``|beta - beta^c|`` [rad] (``beta^c`` the command at the true state); None when the
        run did not finish.
    u2_peak, nu_peak : float
        ``max |u2|`` [N m] and ``max |beta^c - beta^c-hat|`` [rad].
    estimate_peaks : tuple of float
        ``max |.|`` of the carrier observer's three states (paper: beta~1^, beta~2^,
        varsigma_beta^; filter: (beta - beta_f)^, its rate, sigma_beta^).
    """

    omega: float | None
    case: str
    eps: float
    run: Simulation
    errors: dict | None
    u2_peak: float
    nu_peak: float
    estimate_peaks: tuple

    @property
    def label(self) -> str:
        return design_label(self.omega)


def design_run(scenario: Scenario, omega: float | None, case: str) -> DesignRun:
    """:class:`DesignRun` of ``scenario`` (already the case) under the design ``omega``."""
    run = simulate(design_scenario(scenario, omega), mode="ehgo")
    if not run.ok:
        return DesignRun(omega, case, scenario.observer.eps, run, None, float("nan"), float("nan"),
                         (float("nan"),) * 3)
    s = run.series
    after = run.t >= scenario.simulation.settle_time
    errors = {ch: run.errors[ch].max_after_settle for ch in ("x", "y", "alpha")}
    errors["beta"] = float(np.max(np.abs(s["beta"] - s["beta_c_true"])[after]))
    return DesignRun(omega, case, scenario.observer.eps, run, errors,
                     u2_peak=float(np.max(np.abs(s["u2"]))),
                     nu_peak=float(np.max(np.abs(s["beta_c_true"] - s["beta_c"]))),
                     estimate_peaks=tuple(float(v) for v in np.max(np.abs(run.estimates[:, 9:12]), axis=0)))


@dataclasses.dataclass(frozen=True)
class FilterLag:
    """The filter's lag against its domain (:func:`lrctl.stability.carrier.filter_lag`).

    Attributes
    ----------
    rate_sup : float
        Sampled ``sup |beta^c'|`` on the certificate's domain [rad/s].
    rate_points : int
    delta : float
        The certificate's delta [rad].
    room : float
        The most ``delta - delta_b`` verify tries, ``(1 - min FILTER_SPLITS) delta`` [rad].
    lags : tuple of (float, float)
        ``(w, 2 sup |beta^c'| / w)`` per compared bandwidth.
    needed : float
        ``2 sup |beta^c'| / room``: below it no filter certificate exists [rad/s].
    needed_any_split : float
        ``2 sup |beta^c'| / delta``: the same for any split (``delta_b -> 0``) [rad/s].
    eps : float
    observer_rate : float
        The slowest mode of the EHGO's error, ``min |pole| / eps`` [rad/s].
    """

    rate_sup: float
    rate_points: int
    delta: float
    room: float
    lags: tuple
    needed: float
    needed_any_split: float
    eps: float
    observer_rate: float


@dataclasses.dataclass(frozen=True)
class CarrierComparison:
    """Everything the section shows: the runs, the paper's coupling, the filter's lag."""

    runs: tuple
    bandwidths: tuple
    coupling_ratio: float
    u1_inf: float
    u1_method: str
    lag: FilterLag

    def case(self, case: str, eps: float | None = None) -> list[DesignRun]:
        return [r for r in self.runs if r.case == case and (eps is None or r.eps == eps)]

    @property
    def hover_eps(self) -> list[float]:
        """The hover's eps values, the scenario's first."""
        return sorted({r.eps for r in self.runs if r.case == "hover"}, reverse=True)

    @property
    def hover_estimate(self) -> tuple:
        return HOVER_ESTIMATE

    @property
    def hover_zoom(self) -> float:
        return HOVER_ZOOM

    @property
    def best_tracking(self) -> DesignRun | None:
        """The finished run of the scenario with the smallest post-settle x error."""
        done = [r for r in self.case("scenario") if r.errors is not None]
        return min(done, key=lambda r: r.errors["x"]) if done else None

    @property
    def calmest_hover(self) -> DesignRun | None:
        """The finished hover run at the scenario's eps with the smallest peak |u2|."""
        done = [r for r in self.case("hover", self.hover_eps[0]) if r.errors is not None]
        return min(done, key=lambda r: r.u2_peak) if done else None

    @property
    def paper_peaking(self) -> list[tuple[float, float]]:
        """``(eps, peak of the third carrier estimate)`` of the paper's design on the hover."""
        return [(r.eps, r.estimate_peaks[2]) for r in self.runs
                if r.case == "hover" and r.omega is None and r.errors is not None]


def bandwidths(scenario: Scenario) -> tuple:
    """:data:`BANDWIDTHS`, with the scenario's own filter bandwidth when it has one."""
    own = scenario.observer.filter_bandwidth
    return tuple(sorted(set(BANDWIDTHS) | ({own} if own is not None else set())))


def compare(scenario: Scenario, certificate: Certificate, tick=None) -> CarrierComparison:
    """Run every design on both cases and gather the certificate's carrier numbers;
    ``tick()`` after each run."""
    tick = tick or (lambda: None)
    omegas = bandwidths(scenario)
    runs = []
    cases = [("scenario", scenario)] + [("hover", hover(scenario).with_(eps=f * scenario.observer.eps))
                                       for f in HOVER_EPS_FACTORS]
    for case, sc in cases:
        for omega in (None, *omegas):
            runs.append(design_run(sc, omega, case))
            tick()
    construction = certificate.tight
    u1_inf, how = thrust_floor(construction)
    consts = filter_constants(design_scenario(scenario, omegas[0]), construction)
    delta, eps = certificate.delta, certificate.eps
    room = (1.0 - min(FILTER_SPLITS)) * delta
    lag = FilterLag(rate_sup=consts.rate_sup, rate_points=consts.rate_points, delta=delta, room=room,
                    lags=tuple((w, filter_lag(consts.rate_sup, w)) for w in omegas),
                    needed=lag_bandwidth(consts.rate_sup, room),
                    needed_any_split=lag_bandwidth(consts.rate_sup, delta), eps=eps,
                    observer_rate=min(abs(p) for p in scenario.observer.poles) / eps)
    return CarrierComparison(runs=tuple(runs), bandwidths=omegas,
                             coupling_ratio=paper_coupling_ratio(design_scenario(scenario, None), u1_inf),
                             u1_inf=u1_inf, u1_method=how, lag=lag)


def runs_needed(scenario: Scenario) -> int:
    """How many times :func:`compare` ticks."""
    return (1 + len(HOVER_EPS_FACTORS)) * (1 + len(bandwidths(scenario)))


#: Lower limits of the figure's log axes (a run's round-off would stretch them to 1e-300).
ERROR_FLOOR, ESTIMATE_FLOOR = 1e-6, 1e-17
#: The hover's u2 panel shows the first part of the run, where the peaks are [s].
HOVER_ZOOM = 0.5


def carrier_figure(comparison: CarrierComparison):
    """Four panels: on the scenario ``|x - x^d|`` and ``u2``; on the hover at eps the third
    carrier estimate (log axes for the magnitudes) and ``u2`` over its first
    :data:`HOVER_ZOOM` seconds."""
    fig, axes = plt.subplots(2, 2, figsize=(7.2, 5.2))
    eps = comparison.hover_eps[0]
    panels = (("scenario", lambda r: np.abs(r.run.series["x"] - r.run.series["x_d"]), "|x − x^d| [m]", ERROR_FLOOR),
              ("scenario", lambda r: r.run.series["u2"], "u2 [N m]", None),
              ("hover", lambda r: np.abs(r.run.estimates[:, 11]), "|3rd carrier estimate|", ESTIMATE_FLOOR),
              ("hover", lambda r: r.run.series["u2"], "u2 [N m]", None))
    for ax, (case, signal, label, floor) in zip(axes.T.ravel(), panels):
        for i, r in enumerate(comparison.case(case, None if case == "scenario" else eps)):
            if r.errors is not None:
                y = signal(r)
                ax.plot(r.run.t, y if floor is None else np.maximum(y, floor), lw=0.9, color=f"C{i}", label=r.label)
        if floor is not None:
            ax.set_yscale("log")
            ax.set_ylim(bottom=floor)
        ax.set_ylabel(label)
        ax.set_xlabel("t [s]")
        ax.set_title("the scenario" if case == "scenario" else f"hover, ε = {eps:g} s", fontsize=8)
    axes[1, 1].set_xlim(0.0, HOVER_ZOOM)
    axes[0, 0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    return fig
