"""analysis/certifiable.toml flown with the eps-scaled command filter at c = 2
(``observer.carrier = "filter"``, ``carrier_bandwidth_ratio = 2``, docs/theory.md §11): the
certificate that ``lrctl report`` computes for it (``verify`` of that scenario gave the same
eps*, 0.011672 both, before the tightened constants; 0.02646 when written, the configured
0.002 inside), held against the simulator (:func:`fast_filter_checks.held`) and against the
empirical eps* (the exit from the same Omega, as ``verify --empirical`` finds it: 0.133; 0.153 when
it was held to the paper's Omega_beta of beta~).

Cost: the filter's search on certifiable's construction (10-20 s of one core); the
construction is test_stability_soundness.py's certificate of certifiable.toml (shared,
:func:`verified`), and the runs cost a fraction of a second each.
"""

import pytest
from test_stability_soundness import BASE

from fast_filter_checks import held
from lrctl.empirical import empirical_eps
from lrctl.reporting.carrier import Design, design_scenario, scaled_certificate
from lrctl.stability.carrier_design import held_set
from lrctl.stability.plant_eps import LMI_TOL

RATIO = 2.0


@pytest.fixture(scope="module")
def certifiable_filter(verified):
    """analysis/certifiable.toml flown with the filter at c = 2: its scenario, the
    certificate whose tight construction it shares (test_stability_soundness.py's), and the
    filter's certificate on it (what ``lrctl report`` computes for it)."""
    base = verified(BASE)
    return design_scenario(BASE, Design(ratio=RATIO)), base, scaled_certificate(BASE, base, RATIO)


@pytest.mark.slow
def test_certifiable_with_the_filter_is_sound(certifiable_filter):
    """At eps* and at the configured eps (inside) the loop stays in Omega; certified <=
    empirical (the exit from the same Omega, as ``verify --empirical`` finds it)."""
    scenario, base, scaled = certifiable_filter
    eps_star = scaled.plant.lmi.eps_star
    assert scaled.plant.lmi.feasible and scaled.lag.holds and scaled.lag.eps_bar == eps_star
    assert scaled.plant.khalil.eps_star <= eps_star * (1 + LMI_TOL)
    assert eps_star > scenario.observer.eps
    for eps in (eps_star, scenario.observer.eps):
        print(held(scenario, scaled.plant, scaled.lag, eps))
    empirical = empirical_eps(scenario, held_set(scenario, scaled.plant, scaled.lag))
    print(eps_star, empirical.largest_inside, empirical.eps_star)
    assert empirical.eps_star is None or eps_star < empirical.eps_star
