"""The carrier observer designs side by side: the report's section on ``observer.carrier``.

The paper's design (``"paper"``: the carrier EHGO driven by ``beta - beta^c-hat``) and the
command filter (``"filter"``: the EHGO driven by ``beta - beta_f``, :mod:`lrctl.closed_loop`)
at the fixed bandwidths :data:`BANDWIDTHS` and at the eps-scaled one ``omega = RATIO / eps``
(:data:`RATIO`, ``observer.carrier_bandwidth_ratio``), each a :class:`Design`, each run by
:func:`lrctl.simulate` on two cases:

- the scenario itself, at its eps;
- a hover (reference held at the origin, no disturbance) whose platform disturbance estimate
  starts off by :data:`HOVER_ESTIMATE`, at eps and eps/2: the case where the paper's
  carrier estimates peak (the platform's estimation error reaches them through
  ``nu = beta^c - beta^c-hat``, amplified by ``rho_i / eps^i``).

Per run: the post-settle tracking errors, ``|beta - beta^c|`` against the command at the
true state, the peaks of ``|u2|``, of the three carrier estimates and of ``|nu|``. A design
whose loop on a case is one already run (the same omega at the case's eps, or the report's
own ehgo run of the scenario) reuses that run: the two simulate bit for bit alike
(tests/test_carrier_ratio.py), so the report pays for each distinct loop once.

Beside the runs, what each design's certificate can say, from numbers :func:`lrctl.verify`
already computed: for the paper's design the gain of its carrier coupling against the
carrier observer's own ``A0`` (:func:`lrctl.stability.carrier.paper_coupling_ratio`, which
grows like ``1/eps^2``); for the filter the lag ``2 sup |beta^c'| / w`` against the room
``delta - delta_b`` its domain leaves (:func:`lrctl.stability.carrier.filter_lag`), the
bandwidth that room needs, and that bandwidth against the observer's own speed; for the
eps-scaled filter the same lag, ``2 eps sup |beta^c'| / c``, is O(eps).
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from ..plots import plt
from ..scenario import Scenario
from ..simulation import Simulation, simulate
from ..stability.carrier import FILTER_SPLITS, filter_constants, filter_lag, lag_bandwidth, paper_coupling_ratio, thrust_floor
from ..stability.certificate import Certificate

#: Command-filter bandwidths compared with the paper's design [rad/s] (the scenario's own is
#: added when it is a filter design).
BANDWIDTHS = (20.0, 60.0, 200.0)
#: The eps-scaled filter compared, omega = RATIO / eps (``observer.carrier_bandwidth_ratio``).
#: 1 rather than 0.5: on the default scenario the lag 2 eps sup|beta^c'| / c fits the room its
#: domain leaves only for c > 0.66 at eps = 0.01 (c = 0.5 only below eps = 0.0075); c = 1
#: tracks closer to the paper's design and costs a hover u2 peak four times c = 0.5's
#: (README, "The carrier channel": c = 0.25, 0.5, 1 measured).
RATIO = 1.0
#: The hover case: the initial platform disturbance estimate (the true one is 0) [m/s^2,
#: m/s^2, rad/s^2], its duration [s] and the eps factors it is run at.
HOVER_ESTIMATE = (-0.5, -0.5, 0.0)
HOVER_DURATION = 5.0
HOVER_EPS_FACTORS = (1.0, 0.5)
#: The figure's id in the report.
FIGURE_ID = "fig-carrier"


@dataclasses.dataclass(frozen=True)
class Design:
    """One carrier design: the paper's (neither field), the command filter at a fixed
    ``omega`` [rad/s], or the eps-scaled filter at ``omega = ratio / eps`` (``ratio``,
    dimensionless)."""

    omega: float | None = None
    ratio: float | None = None

    def __post_init__(self):
        if self.omega is not None and self.ratio is not None:
            raise ValueError("a Design has a fixed omega or a ratio, not both")

    def label(self, eps: float) -> str:
        """The design's name in the report's tables at ``eps`` [s]."""
        if self.ratio is not None:
            return f"filter, ω = {self.ratio:g}/ε = {self.ratio / eps:.4g} rad/s"
        return "paper" if self.omega is None else f"filter, ω = {self.omega:g} rad/s"


#: The paper's design.
PAPER = Design()


def design_scenario(scenario: Scenario, design: Design) -> Scenario:
    """``scenario`` with the carrier channel of ``design``."""
    return scenario.replace(**{"observer.carrier": "paper" if design == PAPER else "filter",
                               "observer.carrier_bandwidth": design.omega,
                               "observer.carrier_bandwidth_ratio": design.ratio})


def loop_key(scenario: Scenario) -> str:
    """What the ehgo loop of ``scenario`` is: its digest in mode ``"ehgo"``, the carrier written out
    (absent is ``"paper"``) and the filter's bandwidth as the fixed omega it is at the
    scenario's eps. Equal keys simulate bit for bit alike (tests/test_carrier_ratio.py)."""
    obs = scenario.observer
    return scenario.replace(**{"simulation.mode": "ehgo", "observer.carrier": obs.carrier or "paper",
                               "observer.carrier_bandwidth": obs.filter_bandwidth,
                               "observer.carrier_bandwidth_ratio": None}).digest()


def hover(scenario: Scenario) -> Scenario:
    """The hover case of ``scenario`` (module docstring)."""
    none: list = []
    return scenario.with_(
        reference={"segments": [{"target": [0.0, 0.0, 0.0], "duration": HOVER_DURATION}]},
        disturbance={"x": none, "y": none, "alpha": none, "beta": none},
        simulation={"initial_estimate": {"sigma_q": list(HOVER_ESTIMATE)}})


@dataclasses.dataclass(frozen=True)
class DesignRun:
    """One design on one case.

    Attributes
    ----------
    design : Design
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

    design: Design
    case: str
    eps: float
    run: Simulation
    errors: dict | None
    u2_peak: float
    nu_peak: float
    estimate_peaks: tuple

    @property
    def label(self) -> str:
        return self.design.label(self.eps)


def design_run(scenario: Scenario, design: Design, case: str, run: Simulation | None = None) -> DesignRun:
    """:class:`DesignRun` of ``scenario`` (already the case) under ``design``; ``run``: its
    ehgo simulation when one was already made (the caller matched :func:`loop_key`)."""
    run = run or simulate(design_scenario(scenario, design), mode="ehgo")
    if not run.ok:
        return DesignRun(design, case, scenario.observer.eps, run, None, float("nan"), float("nan"),
                         (float("nan"),) * 3)
    s = run.series
    after = run.t >= scenario.simulation.settle_time
    errors = {ch: run.errors[ch].max_after_settle for ch in ("x", "y", "alpha")}
    errors["beta"] = float(np.max(np.abs(s["beta"] - s["beta_c_true"])[after]))
    return DesignRun(design, case, scenario.observer.eps, run, errors,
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
    lags : tuple of (str, float, float)
        ``(label, w, 2 sup |beta^c'| / w)`` per compared filter design, ``w`` at ``eps``.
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
    """Everything the section shows: the runs, the paper's coupling, the filter's lag, and
    ``ratio``, the eps-scaled filter the section discusses (the scenario's own, else
    :data:`RATIO`)."""

    runs: tuple
    designs: tuple
    coupling_ratio: float
    u1_inf: float
    u1_method: str
    lag: FilterLag
    ratio: float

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
    def scaled_hover_u2(self) -> list[tuple[float, float]]:
        """``(eps, peak |u2|)`` of the filter at omega = ``ratio`` / eps on the hover."""
        return [(r.eps, r.u2_peak) for r in self.runs
                if r.case == "hover" and r.design == Design(ratio=self.ratio) and r.errors is not None]

    @property
    def paper_peaking(self) -> list[tuple[float, float]]:
        """``(eps, peak of the third carrier estimate)`` of the paper's design on the hover."""
        return [(r.eps, r.estimate_peaks[2]) for r in self.runs
                if r.case == "hover" and r.design == PAPER and r.errors is not None]


def designs(scenario: Scenario) -> tuple:
    """The paper's design, the filter at :data:`BANDWIDTHS` and at :data:`RATIO`, with the
    scenario's own filter (fixed or eps-scaled) when it flies one."""
    obs = scenario.observer
    omegas = set(BANDWIDTHS) | ({obs.carrier_bandwidth} if obs.carrier_bandwidth is not None else set())
    ratios = {RATIO} | ({obs.carrier_bandwidth_ratio} if obs.carrier_bandwidth_ratio is not None else set())
    return (PAPER, *(Design(omega=w) for w in sorted(omegas)), *(Design(ratio=c) for c in sorted(ratios)))


def compare(scenario: Scenario, certificate: Certificate, tick=None, known: Sequence[Simulation] = ()) -> CarrierComparison:
    """Run every design on both cases and gather the certificate's carrier numbers;
    ``tick()`` after each design. ``known``: ehgo runs already made (the report's own run of
    the scenario); a design whose :func:`loop_key` is one of theirs, or of a design run
    before it, reuses that run."""
    tick = tick or (lambda: None)
    compared = designs(scenario)
    ran = {loop_key(r.scenario): r for r in known}
    runs = []
    cases = [("scenario", scenario)] + [("hover", hover(scenario).with_(eps=f * scenario.observer.eps))
                                       for f in HOVER_EPS_FACTORS]
    for case, sc in cases:
        for design in compared:
            key = loop_key(design_scenario(sc, design))
            runs.append(design_run(sc, design, case, ran.get(key)))
            ran[key] = runs[-1].run
            tick()
    construction = certificate.tight
    u1_inf, how = thrust_floor(construction)
    # The lag's necessary bandwidth from the sampled sup |beta^c'| (a lower estimate: still a
    # necessary condition); verify's certificate uses the proven one.
    consts = filter_constants(design_scenario(scenario, Design(omega=BANDWIDTHS[0])), construction,
                              prove=False)
    delta, eps = certificate.delta, certificate.eps
    room = (1.0 - min(FILTER_SPLITS)) * delta
    filters = [(d.label(eps), d.omega or d.ratio / eps) for d in compared if d != PAPER]
    lag = FilterLag(rate_sup=consts.rate_sup, rate_points=consts.rate_points, delta=delta, room=room,
                    lags=tuple((label, w, filter_lag(consts.rate_sup, w)) for label, w in filters),
                    needed=lag_bandwidth(consts.rate_sup, room),
                    needed_any_split=lag_bandwidth(consts.rate_sup, delta), eps=eps,
                    observer_rate=min(abs(p) for p in scenario.observer.poles) / eps)
    return CarrierComparison(runs=tuple(runs), designs=compared,
                             coupling_ratio=paper_coupling_ratio(design_scenario(scenario, PAPER), u1_inf),
                             u1_inf=u1_inf, u1_method=how, lag=lag,
                             ratio=scenario.observer.carrier_bandwidth_ratio or RATIO)


def runs_needed(scenario: Scenario) -> int:
    """How many times :func:`compare` ticks."""
    return (1 + len(HOVER_EPS_FACTORS)) * len(designs(scenario))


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
