"""The couplings of the implemented loop that the plant's comparison system
(:func:`lrctl.stability.plant_eps.comparison_system`) leaves out, reported by
``lrctl verify`` as caveats (the reasons are in :mod:`lrctl.stability.plant_eps`)."""

from __future__ import annotations

from dataclasses import dataclass

from ..scenario import Scenario


@dataclass(frozen=True)
class ExcludedTerm:
    """A coupling of the real loop that the comparison system leaves out.

    Attributes
    ----------
    label, formula, reason : str
    bound : float or None
        Its constant bound when it has one, else None.
    covered_by : str
        ``"not covered"`` (state-dependent, no eps-uniform bound).
    reference : str
        Where in the paper the idealization sits.
    """

    label: str
    formula: str
    reason: str
    bound: float | None
    covered_by: str
    reference: str = ""


def excluded_terms(scenario: Scenario) -> tuple[ExcludedTerm, ...]:
    """The couplings of the implemented loop left out of
    :func:`~lrctl.stability.plant_eps.comparison_system`.

    (The disturbance derivatives are not among them any more: they are the constant inputs
    of :func:`constant_inputs`, held to Omega by the bounded certificate.)
    """
    out = [ExcludedTerm(
        "varsigma_beta_rate",
        "w_beta = sigma_beta' - beta^c''', and under output feedback beta^c''' contains eta'' ~ |eta|/eps^2",
        "varsigma_beta = sigma_beta - beta^c'' is not a slow signal under output feedback: q2' "
        "contains the platform estimation errors the control uses (k1 x~1 + k2 x~2 + x~3 = "
        "k1 eps^2 eta1 + k2 eps eta2 + eta3, of order |eta|), so q2'' and beta^c'' contain "
        "eta' ~ |eta|/eps, and q2''' and beta^c''' contain eta'' ~ |eta|/eps^2. Hence w_beta = "
        "varsigma_beta' has a part of order |eta|/eps^2, which in eta_beta' = A0 eta_beta/eps + "
        "B w_beta exceeds the observer's own stabilizing term A0 eta_beta/eps by a factor 1/eps: a "
        "fast-to-fast coupling that grows as eps -> 0, so no bound uniform in eps exists and the "
        "singular-perturbation argument of Theorem 1 does not apply to the carrier channel as "
        "implemented. The comparison system bounds beta^c''' along the state-feedback vector field "
        "only (b0_beta_command, command_jerk_e, command_jerk_beta)", None, "not covered",
        "eq. (8) / Lemma 2")]
    out.append(ExcludedTerm(
        "beta_measurement", "eps eta_beta' gets -rho nu / eps^2, nu = beta^c - beta^c-hat = O(|eta|)",
        "the implemented carrier observer is driven by beta - beta^c-hat (eq. (10c) with the "
        "estimates), not by beta~1 = beta - beta^c as (8)-(9) assume: the difference nu = beta^c - "
        "beta^c-hat is Lipschitz in the force error, hence O(|eta|), and enters the scaled carrier "
        "error through the gains rho_i/eps^i, i.e. eps eta_beta' gets -rho nu/eps^2: in eta_beta' a "
        "coupling of order |eta|/eps^3 from the platform channels, against the observer's own "
        "A0 eta_beta/eps, that no eps-uniform bound covers", None, "not covered",
        "eq. (9) / (10c)"))
    if scenario.observer.platform_force != "applied":
        out.append(ExcludedTerm(
            "commanded_force", "sigma_q-hat tracks sigma_q + M^-1 (tau - tau^c-hat) + ...",
            "with the commanded force fed to the platform observer its extended state contains "
            "beta^c-hat, whose derivative is of order |eta|/eps; the derivation is for 'applied'",
            None, "not covered", "eq. (9)"))
    return tuple(out)
