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

Beside the runs, what each design's certificate proves:

- the paper's: the report's own certificate (:func:`lrctl.verify`) when the scenario flies
  it, which is for its comparison system (the carrier coupling is a caveat), and the gain
  of that coupling against the carrier observer's own ``A0``
  (:func:`lrctl.stability.carrier.paper_coupling_ratio`, growing like ``1/eps^2``);
- the eps-scaled filter's, for the loop as built: :func:`scaled_certificate`, the
  scenario's own when it flies that filter, else one call of
  :func:`lrctl.stability.fast_filter.fast_filter_eps_star` on the report's tight
  construction (the expensive part of the section: about 13 s of CPU on the default);
- the fixed filters': the lag ``2 sup |beta^c'| / w`` against the room ``delta - delta_b``
  their domain leaves (:func:`lrctl.stability.carrier.filter_lag`), with the sampled
  ``sup |beta^c'|`` (a lower estimate: a necessary bandwidth for any certificate) and with
  the bound verify uses (a lag above the room there means verify's comparison system has
  no certificate: a constant rate at that bound drives ``|beta_f - beta^c|`` out of it).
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
from ..stability.fast_filter import FilterLagBound, fast_filter_eps_star
from ..stability.plant_eps import PlantEpsStar
from ..stability.provenance import sampled_in_verdict

#: Command-filter bandwidths compared with the paper's design [rad/s] (the scenario's own is
#: added when it is a filter design).
BANDWIDTHS = (20.0, 60.0, 200.0)
#: The eps-scaled filter compared, omega = RATIO / eps (``observer.carrier_bandwidth_ratio``),
#: and certified (:func:`scaled_certificate`). 2 rather than 1: on the default scenario its
#: certificate for the loop as built reaches a larger eps* (6.12e-3 against 3.79e-3, README)
#: and it tracks closer; not 4 or 8, which certify more (8.32e-3, 1.038e-2) but put 4 and 16
#: times c = 2's peak into u2 on the hover (the feed-forward's c^2: 48.5 N m at eps = 0.01
#: for c = 2).
RATIO = 2.0
#: The lag bound "binds" when, at the certified eps*, it fills the room to within this
#: fraction (its cap is bisected to rtol 1e-4 in eps, and the bound grows about linearly).
LAG_BINDS = 1e-3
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
    """The fixed filter's lag against its domain (:func:`lrctl.stability.carrier.filter_lag`).

    Attributes
    ----------
    rate_sampled : float
        Sampled ``sup |beta^c'|`` on the certificate's domain [rad/s]: a lower estimate.
    rate_points : int
    rate_bound : float
        The ``sup |beta^c'|`` verify's filter certificates use [rad/s] (the interval bound
        when it is finite, else the sampled value).
    rate_method : str
        ``"interval"`` or ``"sampled"``: how ``rate_bound`` was obtained.
    delta : float
        The certificate's delta [rad].
    room : float
        The most ``delta - delta_b`` verify tries, ``(1 - min FILTER_SPLITS) delta`` [rad].
    lags : tuple of (Design, str, float, float, float)
        ``(design, label, w, 2 rate_sampled / w, 2 rate_bound / w)`` per compared filter
        design, ``w`` at ``eps``.
    needed : float
        ``2 rate_sampled / room``: below it no filter certificate exists [rad/s].
    needed_any_split : float
        ``2 rate_sampled / delta``: the same for any split (``delta_b -> 0``) [rad/s].
    eps : float
    observer_rate : float
        The slowest mode of the EHGO's error, ``min |pole| / eps`` [rad/s].
    """

    rate_sampled: float
    rate_points: int
    rate_bound: float
    rate_method: str
    delta: float
    room: float
    lags: tuple
    needed: float
    needed_any_split: float
    eps: float
    observer_rate: float


@dataclasses.dataclass(frozen=True)
class ScaledCertificate:
    """The certificate of the filter at ``w = ratio / eps`` for the loop as built
    (:func:`lrctl.stability.fast_filter.fast_filter_eps_star`).

    Attributes
    ----------
    ratio : float
    plant : PlantEpsStar
        Its comparison system's eps* (LMI and Khalil), terms and inputs.
    lag : FilterLagBound
        ``|beta_f - beta^c| <= initial + lag + nu`` along the loop, at eps* (at the cap when
        nothing is certified).
    own : bool
        True when it is the report's own certificate (the scenario flies this filter), not
        a second computation.
    """

    ratio: float
    plant: PlantEpsStar
    lag: FilterLagBound
    own: bool

    @property
    def eps_star(self) -> float:
        """The LMI's certified eps* [s] (0.0 when none is)."""
        return self.plant.lmi.eps_star if self.plant.lmi.feasible else 0.0

    @property
    def khalil(self) -> float:
        return self.plant.khalil.eps_star

    @property
    def caveats(self) -> tuple:
        """What its certificate does not cover: the couplings its comparison system leaves
        out and the sampled constants its terms and inputs use (empty: none)."""
        return tuple(t.label for t in self.plant.excluded) + sampled_in_verdict((), self.plant)

    @property
    def lag_share(self) -> float:
        """``lag.total / lag.room`` at eps*."""
        return self.lag.total / self.lag.room

    @property
    def lag_binds(self) -> bool:
        """The lag bound, not the LMI, ends the certified interval (module docstring:
        :data:`LAG_BINDS`)."""
        return self.eps_star == 0.0 and not self.lag.holds or (
            self.eps_star > 0.0 and not self.plant.lmi.capped and self.lag_share >= 1.0 - LAG_BINDS)

    @property
    def command_rate(self):
        """Its LMI's command-rate input, ``sup |beta^c'|`` (a ConstantBound: bound, method)."""
        return next(c for c in self.plant.inputs if c.label == "b0_command_rate")

    @property
    def rate_lag(self) -> float:
        """The part of ``lag.lag`` that ``sup |beta^c'|`` alone drives, ``(2 eps* / c) sup
        |beta^c'|`` [rad] (the rest: the rate terms at the a-priori eta bounds)."""
        return 2.0 * self.lag.eps_bar * self.command_rate.bound / self.ratio


def scaled_certificate(scenario: Scenario, certificate: Certificate, ratio: float) -> ScaledCertificate:
    """The eps-scaled filter's certificate at ``ratio``: ``certificate``'s own when the
    scenario flies that filter (nothing is computed), else
    :func:`~lrctl.stability.fast_filter.fast_filter_eps_star` on ``certificate``'s tight
    construction and ``P_beta`` (what ``lrctl verify`` computes for that scenario)."""
    obs, tight = scenario.observer, certificate.tight
    if obs.carrier == "filter" and obs.carrier_bandwidth_ratio == ratio and tight.carrier_lag is not None:
        return ScaledCertificate(ratio, tight.plant, tight.carrier_lag, own=True)
    plant, lag = fast_filter_eps_star(design_scenario(scenario, Design(ratio=ratio)), tight,
                                      certificate.lyapunov.P_beta.P, ratio)
    return ScaledCertificate(ratio, plant, lag, own=False)


@dataclasses.dataclass(frozen=True)
class CarrierComparison:
    """Everything the section shows: the runs, the paper's coupling, the fixed filter's lag,
    ``ratio``, the eps-scaled filter the section discusses (the scenario's own, else
    :data:`RATIO`), and ``scaled``, its certificate."""

    runs: tuple
    designs: tuple
    coupling_ratio: float
    u1_inf: float
    u1_method: str
    lag: FilterLag
    ratio: float
    scaled: ScaledCertificate
    own: Design

    def fixed_verdict(self, design: Design, lag_bound: float) -> str:
        """What the report says of a fixed filter's certificate: ``"own"`` (the report's
        certificate is it), ``"excluded"`` (its lag with verify's ``sup |beta^c'|``,
        ``lag_bound``, leaves no room: no certificate of its comparison system exists) or
        ``"not computed"``."""
        if design == self.own:
            return "own"
        return "excluded" if lag_bound >= self.lag.room else "not computed"

    @property
    def fixed_excluded(self) -> list[float]:
        """The omegas [rad/s] of the fixed filters whose verdict is ``"excluded"``."""
        return [design.omega for design, _, _, _, bound in self.lag.lags
                if design.omega is not None and self.fixed_verdict(design, bound) == "excluded"]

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


def own_design(scenario: Scenario) -> Design:
    """The design ``scenario`` flies."""
    obs = scenario.observer
    if obs.carrier != "filter":
        return PAPER
    if obs.carrier_bandwidth_ratio is not None:
        return Design(ratio=obs.carrier_bandwidth_ratio)
    return Design(omega=obs.carrier_bandwidth)


def designs(scenario: Scenario) -> tuple:
    """The paper's design, the filter at :data:`BANDWIDTHS` and at :data:`RATIO`, with the
    scenario's own filter (fixed or eps-scaled) when it flies one."""
    obs = scenario.observer
    omegas = set(BANDWIDTHS) | ({obs.carrier_bandwidth} if obs.carrier_bandwidth is not None else set())
    ratios = {RATIO} | ({obs.carrier_bandwidth_ratio} if obs.carrier_bandwidth_ratio is not None else set())
    return (PAPER, *(Design(omega=w) for w in sorted(omegas)), *(Design(ratio=c) for c in sorted(ratios)))


def compare(scenario: Scenario, certificate: Certificate, tick=None, known: Sequence[Simulation] = ()) -> CarrierComparison:
    """Run every design on both cases and gather the certificate's carrier numbers, the
    eps-scaled filter's certificate (:func:`scaled_certificate`) among them; ``tick()`` after
    each design and after that certificate. ``known``: ehgo runs already made (the report's own run of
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
    # The same constants verify's filter certificates use: the proven sup |beta^c'| (cached
    # per scenario), the sampled one beside it.
    consts = filter_constants(design_scenario(scenario, Design(omega=BANDWIDTHS[0])), construction)
    delta, eps = certificate.delta, certificate.eps
    room = (1.0 - min(FILTER_SPLITS)) * delta
    filters = [(d, d.label(eps), d.omega or d.ratio / eps) for d in compared if d != PAPER]
    lag = FilterLag(rate_sampled=consts.rate_sampled, rate_points=consts.rate_points,
                    rate_bound=consts.rate_sup, rate_method=consts.rate_method, delta=delta, room=room,
                    lags=tuple((d, label, w, filter_lag(consts.rate_sampled, w), filter_lag(consts.rate_sup, w))
                               for d, label, w in filters),
                    needed=lag_bandwidth(consts.rate_sampled, room),
                    needed_any_split=lag_bandwidth(consts.rate_sampled, delta), eps=eps,
                    observer_rate=min(abs(p) for p in scenario.observer.poles) / eps)
    ratio = scenario.observer.carrier_bandwidth_ratio or RATIO
    scaled = scaled_certificate(scenario, certificate, ratio)
    tick()
    return CarrierComparison(runs=tuple(runs), designs=compared,
                             coupling_ratio=paper_coupling_ratio(design_scenario(scenario, PAPER), u1_inf),
                             u1_inf=u1_inf, u1_method=how, lag=lag, ratio=ratio,
                             scaled=scaled, own=own_design(scenario))


def runs_needed(scenario: Scenario) -> int:
    """How many times :func:`compare` ticks."""
    return (1 + len(HOVER_EPS_FACTORS)) * len(designs(scenario)) + 1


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
