"""Shared fixtures of the core tests (scenario, model, simulation, CLI).

Expensive things are session-scoped so that the suite simulates each configuration once:
the default ehgo run is shared by test_simulation.py and test_cli_simulate.py.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

#: The CLI as a subprocess, with the interpreter that runs the tests (the installed
#: ``lrctl`` console script is checked separately in test_cli_simulate.py).
LRCTL = [sys.executable, "-m", "lrctl.cli"]


def run_lrctl(*args, cwd=None, timeout=300) -> subprocess.CompletedProcess:
    """Run ``lrctl ARGS`` and capture stdout and stderr as text."""
    return subprocess.run([*LRCTL, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def edit_toml(text: str, section: str, key: str, new: str | None) -> str:
    """Replace the line ``key = ...`` of table ``[section]`` by ``new`` (None: delete it).

    ``section`` is the dotted table name as printed by ``lrctl scenario show`` ("" for the
    top level). Fails loudly if the key is not found exactly once, so an edit can never
    silently do nothing.
    """
    lines = text.splitlines()
    current = ""
    hits = []
    for i, line in enumerate(lines):
        header = re.fullmatch(r"\s*\[([^\[\]]+)\]\s*", line)
        if header:
            current = header.group(1).strip()
            continue
        if current == section and re.match(rf"\s*{re.escape(key)}\s*=", line):
            hits.append(i)
    assert len(hits) == 1, f"{section}.{key} found {len(hits)} times"
    if new is None:
        del lines[hits[0]]
    else:
        lines[hits[0]] = new
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="session", autouse=True)
def simulation_kernels():
    """Load (or, on a fresh machine, build) the ahead-of-time kernels before any test, so
    that the build's note on stderr does not land in whichever CLI test runs first."""
    from lrctl.simulation import KERNELS

    KERNELS.ready()


@pytest.fixture(scope="session")
def default_sc():
    from lrctl.scenario import default_scenario

    return default_scenario()


@pytest.fixture(scope="session")
def shown_text():
    """The text ``lrctl scenario show`` prints for the embedded default scenario."""
    proc = run_lrctl("scenario", "show")
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.fixture(scope="session")
def ehgo_default(default_sc):
    """The default scenario simulated in ehgo mode (eps = 0.01)."""
    from lrctl.simulation import simulate

    result = simulate(default_sc, mode="ehgo")
    assert result.ok, result.message
    return result


@pytest.fixture(scope="session")
def state_default(default_sc):
    from lrctl.simulation import simulate

    # Tight tolerances: the Lemma 1 checks compare V_beta down to ~1e-13, below the
    # default scenario's integration accuracy (rtol 1e-5, atol 1e-7).
    tight = default_sc.replace(**{"simulation.rtol": 1e-9, "simulation.atol": 1e-11})
    result = simulate(tight, mode="state")
    assert result.ok, result.message
    return result
