"""The comparison system of the scenario's carrier design (``observer.carrier``): the one
place that chooses among :mod:`lrctl.stability.fast_filter` (the eps-scaled command filter),
:mod:`lrctl.stability.carrier` (the fixed one) and the paper's design, and that says in which
of the loop's coordinates each design's Omega is taken (:func:`held_set`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..held_set import HeldFactor
from ..scenario import Scenario
from .carrier import filter_eps_star, paper_coupling_ratio, thrust_floor
from .construction import Construction
from .excluded import ExcludedTerm
from .fast_filter import fast_filter_eps_star

__all__ = ["carrier_design", "held_set"]


def carrier_design(scenario: Scenario, construction: Construction, P_beta: np.ndarray) -> Construction:
    """``construction`` with the comparison system of the scenario's carrier design: the
    eps-scaled filter's (:func:`fast_filter_eps_star`, with its lag bound), the fixed
    filter's (:func:`filter_eps_star`), or the paper's with the carrier-measurement caveat
    stated in numbers (:func:`paper_coupling_ratio`)."""
    ratio = scenario.observer.carrier_bandwidth_ratio
    if scenario.observer.carrier == "filter" and ratio is not None:
        plant, lag = fast_filter_eps_star(scenario, construction, P_beta, ratio)
        return dataclasses.replace(construction, plant=plant, carrier_lag=lag)
    if scenario.observer.carrier == "filter":
        return dataclasses.replace(construction, plant=filter_eps_star(scenario, construction, P_beta))
    u1_inf, how = thrust_floor(construction)
    ratio = paper_coupling_ratio(scenario, u1_inf)
    eps = scenario.observer.eps

    def numbered(t: ExcludedTerm) -> ExcludedTerm:
        if t.label != "beta_measurement":
            return t
        return dataclasses.replace(t, reason=(
            f"{t.reason}. In numbers: the coupling's gain against the carrier observer's A0, "
            f"|rho| max(1, 1/L) lambda_max(M) / (eps^2 ||A0|| inf u1^c), is {ratio:.4g} at the "
            f"configured eps = {eps:g} s (inf u1^c = {u1_inf:.4g} N, {how}) and grows like "
            f"1/eps^2 ({ratio / 4:.4g} at 2 eps, {4 * ratio:.4g} at eps/2); a quadratic composite "
            "Lyapunov function would need a weight ratio of order eps^2 to absorb it, which loses "
            "the O(1) fast-to-slow terms. observer.carrier = 'filter' removes this coupling"))
    plant = dataclasses.replace(construction.plant, excluded=tuple(numbered(t) for t in construction.plant.excluded))
    return dataclasses.replace(construction, plant=plant)


#: The coordinates of each factor of the comparison system's domain (:mod:`lrctl.held_set`).
#: Omega_beta is the paper's beta~ unless a command filter sits between beta^c-hat and the
#: carrier observer, which then measures b = beta - beta_f.
_FACTOR_COORDINATES = {"Omega_e": "e", "Omega_z1": "z1", "Omega_z2": "z2"}


def held_set(scenario: Scenario, plant, lag=None) -> tuple[HeldFactor, ...]:
    """The set the certificate of ``plant`` (a :class:`~lrctl.stability.plant_eps.PlantEpsStar`
    of ``scenario``'s carrier design) says the loop stays in, in the loop's logged
    coordinates: every factor of its comparison system's domain and, with the eps-scaled
    filter's lag bound ``lag`` (:class:`~lrctl.stability.fast_filter.FilterLagBound`),
    ``|beta_f - beta^c| <= delta - delta_b``, the room the lag bound is held to (its ``zeta``
    is fast, so no factor of the domain bounds it)."""
    where = {**_FACTOR_COORDINATES, "Omega_beta": "b" if scenario.observer.carrier == "filter" else "beta~"}
    held = tuple(HeldFactor(f.label, where[f.label], f.weight, f.level) for f in plant.domain)
    if lag is not None:
        held += (HeldFactor("filter_room", "z1", np.eye(1), lag.room**2),)
    return held
