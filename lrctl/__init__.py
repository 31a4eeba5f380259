"""lrctl: numbers for the stability proof of a carrier UAV with a suspended bi-rotor platform.

The public API is this package's namespace (``__all__``); each command of the ``lrctl``
command line is one of these calls.

========================  ==============================================================
``load_scenario(path)``   a scenario file (TOML) as a typed, frozen :class:`Scenario`
``default_scenario()``    the embedded default scenario
``example_path(name)``    the path of a shipped scenario file (``"paper"``, ``"certifiable"``)
``Scenario``              change fields with ``Scenario.with_(eps=0.005, plant={...})``
``simulate(scenario)``    the closed loop; returns a :class:`Simulation`
``verify(scenario)``      every constant of the proof; returns a :class:`Certificate`
``report(scenario)``      the stability report (HTML and PDF)
``sweep(study)``          a study over many scenarios, as one table (pandas)
``ConfigError``, ...      the exceptions lrctl raises (subclasses of built-ins)
========================  ==============================================================

Importing ``lrctl`` is light: the names above are imported on first use (PEP 562), so
numba, cvxpy, python-control and matplotlib are loaded only by the calls that need them.

Examples
--------
>>> import lrctl
>>> sc = lrctl.default_scenario()
>>> sc.observer.eps
0.01
>>> sc.with_(eps=0.005).observer.eps
0.005

The modules follow the data flow of the paper, one way: ``scenario`` -> ``model`` /
``reference`` -> ``control`` / ``observer`` -> closed loop -> ``integrator`` /
``simulation`` -> ``stability`` -> ``study`` / ``sweeping`` -> ``reporting`` -> ``cli`` (tests/test_import_graph.py).
"""

from __future__ import annotations

import importlib

from .exceptions import ConfigError, LrctlError, SolverError

__version__ = "0.1.0"

#: Public name -> (module, attribute), imported on first access.
_LAZY = {
    "load_scenario": ("lrctl.scenario", "load"),
    "default_scenario": ("lrctl.scenario", "default_scenario"),
    "example_path": ("lrctl.scenario", "example_path"),
    "Scenario": ("lrctl.scenario", "Scenario"),
    "simulate": ("lrctl.simulation", "simulate"),
    "Simulation": ("lrctl.simulation", "Simulation"),
    "verify": ("lrctl.stability.certificate", "verify"),
    "Certificate": ("lrctl.stability.certificate", "Certificate"),
    # The functions report and sweep live in modules named otherwise (reporting, sweeping):
    # a submodule named like a public function would replace it on import (tests/test_api.py).
    "sweep": ("lrctl.sweeping", "sweep"),
    "report": ("lrctl.reporting", "report"),
}

__all__ = [
    "load_scenario", "default_scenario", "example_path", "Scenario",
    "simulate", "Simulation",
    "verify", "Certificate",
    "report", "sweep",
    "LrctlError", "ConfigError", "SolverError",
    "__version__",
]


def __getattr__(name: str):
    try:
        module, attribute = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'lrctl' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value  # later accesses skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
