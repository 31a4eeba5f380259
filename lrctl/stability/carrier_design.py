"""The comparison system of the scenario's carrier design (``observer.carrier``): the one
place that chooses among :mod:`lrctl.stability.fast_filter` (the eps-scaled command filter),
:mod:`lrctl.stability.carrier` (the fixed one) and the paper's design."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..scenario import Scenario
from .carrier import filter_eps_star, paper_coupling_ratio, thrust_floor
from .construction import Construction
from .excluded import ExcludedTerm
from .fast_filter import fast_filter_eps_star

__all__ = ["carrier_design"]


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
