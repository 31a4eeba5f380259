"""Shared fixtures of the core tests (scenario, model, simulation, CLI).

Expensive things are session-scoped so that the suite simulates each configuration once:
the default ehgo run is shared by test_simulation.py and test_cli_simulate.py. A
certificate is computed once per run for all xdist workers (:func:`verified`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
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


#: A scenario name with markup in it (test_report.py checks that the report escapes it).
MARKUP_NAME = "paper <script>alert(1)</script>"


@pytest.fixture(scope="session")
def reduced_grid_scenarios(default_sc):
    """The default scenario (named MARKUP_NAME) and analysis/certifiable.toml with reduced eps
    grids, so the empirical bracket costs a fraction of the shipped grids': test_report.py
    reports them and test_verify_cli.py checks their eps* order, on one certificate each
    (:func:`verified`). certifiable's grid lies below its exit, so its bracket is found by
    doubling past the grid; the default's grid reaches a run that leaves Omega. certifiable's
    runs without the cross-term chain (60 solves, about two minutes of CPU): these tests are
    about the empirical bracket and the report's rendering, and the chain is tested on the
    shipped scenario (test_cross_term, test_stability_soundness, the doctests)."""
    from pathlib import Path

    from lrctl.scenario import load

    certifiable = Path(__file__).resolve().parents[1] / "analysis" / "certifiable.toml"
    return {"default": default_sc.replace(**{"name": MARKUP_NAME, "certificate.eps_grid": [0.005, 0.01, 0.02]}),
            "certifiable": load(certifiable).replace(**{"certificate.eps_grid": [0.001, 0.002, 0.004],
                                                        "certificate.cross_term_solves": None})}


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


# --------------------------------------------------------------------------- shared certificates

#: The modules that hold the suite's longest computations (verify on several scenarios each,
#: the reports, 14 verifies at the ends of the tested ranges, a full verify per hypothesis
#: draw, the command filter's certificate on perturbed scenarios, the command filter's
#: certificate), in decreasing cost as measured on the whole suite (286, 217, 191, 164, about
#: 100, 76, 47 s). They are collected first: xdist hands out whole modules
#: (``--dist loadscope`` in pyproject.toml, so a module's fixtures are computed by one worker
#: only), and a long module that starts last would leave the other worker idle at the end.
LONGEST_FIRST = ["test_certificate.py", "test_report.py", "test_scenario.py", "test_stability_soundness.py",
                 "test_fast_filter_soundness.py", "test_carrier_certificate.py", "test_output_folder.py"]


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order


_CERTIFICATES = {}


@pytest.fixture(scope="session")
def verified(tmp_path_factory):
    """``verified(scenario, **options)`` is ``verify(scenario, **options)``, computed once per
    test run: the same scenario is verified by several modules (test_certificate,
    test_stability_plant_eps, test_terminal, test_stability_soundness, test_verify_cli,
    test_empirical, the doctests of lrctl.stability.certificate) and by both the report and
    ``verify --empirical --json`` in test_report, which read the same result. The key is the
    scenario's full TOML text and the options, so any difference is a new computation. The
    certificate is stored (cloudpickle: it holds closures) in a folder all workers share,
    under a lock, so a second worker waits for the first instead of computing it again.
    ``progress`` and ``lmi_progress`` are called only by the call that computes (a progress
    bar of a later caller does not move). Callers must not mutate what they get (a frozen dataclass holding arrays)."""
    from lrctl.aot import file_lock
    from lrctl.scenario import dumps
    from lrctl.stability.certificate import verify

    base = tmp_path_factory.getbasetemp()  # under xdist, each worker's own folder in the run's
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "verified"
    folder.mkdir(exist_ok=True)

    def shared(scenario, *, delta=None, eps=None, empirical=False, progress=None, lmi_progress=None):
        import cloudpickle

        options = {"delta": delta, "eps": eps, "empirical": empirical}
        key = hashlib.sha256(json.dumps([dumps(scenario), options], sort_keys=True).encode()).hexdigest()
        if key not in _CERTIFICATES:
            path = folder / f"{key}.pkl"
            with file_lock(folder / f"{key}.lock"):  # the first worker computes, the others wait
                if path.is_file():
                    certificate = cloudpickle.loads(path.read_bytes())
                else:
                    certificate = verify(scenario, **options, progress=progress,
                                         lmi_progress=lmi_progress)
                    tmp = path.with_suffix(f".{os.getpid()}.tmp")
                    tmp.write_bytes(cloudpickle.dumps(certificate))
                    os.replace(tmp, path)
            _CERTIFICATES[key] = certificate
        return _CERTIFICATES[key]

    return shared


@pytest.fixture(scope="session")
def filter_certified(verified, default_sc):
    """The eps-scaled filter's certificate as the report computes it for the default scenario:
    :func:`lrctl.reporting.carrier.scaled_certificate` at :data:`~lrctl.reporting.carrier.RATIO`
    on the default's shared certificate (its ``own=False`` path), with the one call it makes to
    ``fast_filter_eps_star`` recorded (``calls``: its arguments and what it returned).

    The call is answered with what ``verify`` of the default flown with that filter
    (``flown``: :func:`verified` of ``design_scenario(default, Design(ratio=RATIO))``, the
    scenario tests/test_fast_filter.py verifies) got from its own ``fast_filter_eps_star``
    call: the same function on the same inputs (test_report's
    ``test_the_report_and_verify_ask_fast_filter_eps_star_the_same`` proves it input by input),
    so the suite computes this certificate once (in ``flown``, about 20 s), not twice. The
    report tests that are about rendering hand it to the report in place of a fresh
    computation (:func:`recorded_fast_filter`)."""
    from lrctl.reporting import carrier

    flown = verified(carrier.design_scenario(default_sc, carrier.Design(ratio=carrier.RATIO)))
    calls = []

    def answered(*args, **kwargs):
        out = (flown.tight.plant, flown.tight.carrier_lag)
        calls.append((args, kwargs, out))
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(carrier, "fast_filter_eps_star", answered)
        scaled = carrier.scaled_certificate(default_sc, verified(default_sc), carrier.RATIO)
    return {"scaled": scaled, "calls": calls, "flown": flown}


@contextlib.contextmanager
def recorded_fast_filter(certified):
    """Within it, the report's ``fast_filter_eps_star`` returns the recorded result of
    :func:`filter_certified` (``certified``), whatever the scenario: for tests about
    rendering. Yields the list of the calls made to it (their positional arguments)."""
    from lrctl.reporting import carrier

    calls = []
    scaled = certified["scaled"]

    def recorded(*args, **kwargs):
        calls.append(args)
        return scaled.plant, scaled.lag

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(carrier, "fast_filter_eps_star", recorded)
        yield calls
