"""The optional scenario tables of the loop as built that span other tables.

``[true_plant]`` (:class:`TruePlant`): model mismatch. The ``[plant]`` table is what the
controller, the EHGO and the certificate are designed on (the model); ``[true_plant]``
names the plant parameters in which the real plant, the one the simulation integrates,
differs from it. Absent, the two are the same. The other optional tables
(``[implementation]``, ``[measurement]``, ``[actuators]``) live in :mod:`lrctl.sections`;
:func:`check_loop_as_built` checks them against the rest of the scenario.

Examples
--------
>>> from lrctl.sections import Plant
>>> nominal = Plant(m_Q=1.5, m_P=0.3, L=1.0, I_Q=0.03, I_P=0.01, g=9.81)
>>> TruePlant(m_P=0.36).applied_to(nominal).m_P
0.36
>>> TruePlant(m_P=-0.36).applied_to(nominal)
Traceback (most recent call last):
...
lrctl.exceptions.ConfigError: true_plant.m_P: -0.36 is not allowed; must be a finite number > 0 kg
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .exceptions import ConfigError
from .sections import MAX_CONTROL_SAMPLES, Gains, Plant

__all__ = ["TruePlant", "loop_bandwidth_hz", "check_loop_as_built"]


def _as_true(name: str) -> dict:
    """The metadata of :class:`Plant`'s field ``name``, said of the true plant."""
    spec = dict(next(f for f in dataclasses.fields(Plant) if f.name == name).metadata)
    spec["doc"] = f"true {spec['doc']} (when it differs from [plant])"
    return spec


@dataclass(frozen=True, kw_only=True)
class TruePlant:
    """The real plant's parameters where they differ from ``[plant]`` (model mismatch).

    Any non-empty subset of the fields of :class:`Plant`, same units. A field given here is
    the value the simulated plant has; a field not given is the same as in ``[plant]`` (the
    table means "the real plant differs in these", so nothing is filled in: the omitted
    fields are not mismatched). The controller, the observer's model and the certificate
    keep ``[plant]``.
    """

    m_Q: float | None = field(default=None, metadata=_as_true("m_Q"))
    m_P: float | None = field(default=None, metadata=_as_true("m_P"))
    L: float | None = field(default=None, metadata=_as_true("L"))
    I_Q: float | None = field(default=None, metadata=_as_true("I_Q"))
    I_P: float | None = field(default=None, metadata=_as_true("I_P"))
    g: float | None = field(default=None, metadata=_as_true("g"))

    def __post_init__(self):
        if not self.given():
            names = ", ".join(f.name for f in dataclasses.fields(self))
            raise ConfigError("", f"is empty; allowed: at least one of {names} (the fields in which "
                                  "the real plant differs from [plant]), or no [true_plant] table")

    def given(self) -> dict:
        """The fields this table sets, by name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if getattr(self, f.name) is not None}

    def applied_to(self, plant: Plant) -> Plant:
        """``plant`` with this table's fields replaced, checked as a ``[plant]`` table is.

        Raises
        ------
        ConfigError
            A value :class:`Plant` does not allow, named ``true_plant.<field>``.
        """
        try:
            return dataclasses.replace(plant, **self.given())
        except ConfigError as err:
            raise err.under("true_plant") from None


def loop_bandwidth_hz(gains: Gains) -> float:
    """The fastest closed-loop mode of the tracking loops A_e and A_beta [Hz] (|pole| / 2 pi).

    The observer's poles p_i/eps are not counted: the sampled observer is discretized
    exactly, so it is stable at any rate, and how eps and f_s interact is what a study asks.
    """
    poles = np.concatenate([np.roots([1.0, gains.k2, gains.k1]), np.roots([1.0, gains.k4, gains.k3])])
    return float(np.max(np.abs(poles))) / (2 * math.pi)


def check_loop_as_built(sc) -> None:
    """Checks across the optional tables and the rest of the scenario ``sc`` (a
    :class:`lrctl.scenario.Scenario`, which calls this from its ``__post_init__``).

    Raises
    ------
    ConfigError
        Naming the field: a table that needs ``[implementation]``, a rate below twice the
        loop bandwidth, a delay that is not whole samples, or a ``[true_plant]`` field
        that is not a valid plant parameter (checked by :class:`Plant` itself).
    """
    plant = sc.plant if sc.true_plant is None else sc.true_plant.applied_to(sc.plant)
    if sc.measurement is not None and sc.implementation is None:
        raise ConfigError("measurement", "needs an [implementation] table: noise, bias and delay apply to the "
                                         "samples the controller reads at implementation.rate_hz")
    if sc.actuators is not None:
        if sc.implementation is None:
            raise ConfigError("actuators", "needs an [implementation] table: the limits apply to the rotor "
                                           "commands of the sampled controller")
        hover = plant.m * plant.g  # the real plant is the one the rotors hold up
        if sum(sc.actuators.thrust_max[:2]) <= hover:
            raise ConfigError("actuators.thrust_max", f"{list(sc.actuators.thrust_max[:2])!r} (carrier rotors) cannot "
                                                      f"hold the system up; allowed: their sum > (m_P + m_Q) g = {hover:.4g} N")
    if sc.implementation is None:
        return
    rate = sc.implementation.rate_hz
    nyquist = 2 * loop_bandwidth_hz(sc.gains)
    if rate < nyquist:
        raise ConfigError("implementation.rate_hz", f"{rate!r} is below twice the loop bandwidth "
                                                    f"({nyquist:.4g} Hz, from the poles of A_e and A_beta); allowed: rate_hz >= {nyquist:.4g} Hz")
    periods = rate * sc.simulation.t_final
    if not periods <= MAX_CONTROL_SAMPLES:
        raise ConfigError("implementation.rate_hz", f"{rate!r} Hz over t_final = {sc.simulation.t_final!r} s is "
                                                    f"{periods:.4g} control periods; allowed: rate_hz * t_final <= "
                                                    f"{MAX_CONTROL_SAMPLES:.0e} (rate_hz <= {MAX_CONTROL_SAMPLES / sc.simulation.t_final:.4g} Hz here)")
    if sc.measurement is not None:
        samples = sc.measurement.delay * rate
        if abs(samples - round(samples)) > 1e-6:
            raise ConfigError("measurement.delay", f"{sc.measurement.delay!r} is not a whole number of sample periods "
                                                   f"1/rate_hz = {1 / rate:.6g} s")
        if sc.measurement.delay >= sc.simulation.t_final:
            raise ConfigError("measurement.delay", f"{sc.measurement.delay!r} is not allowed; allowed: delay < t_final = {sc.simulation.t_final!r} s")
