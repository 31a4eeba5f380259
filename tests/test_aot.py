"""The simulation's kernels compiled ahead of time (lrctl.aot) against numba's JIT (lrctl.jit).

The JIT is the reference: on the default scenario every ahead-of-time kernel must give
bit-identical results, a whole CLI run with ``LRCTL_AOT=0`` must write the same numbers,
and each way of not having the module (other argument types, a failed build) must take
the JIT with a note on stderr.
"""

from __future__ import annotations

import json
import os
import subprocess
import time

import numpy as np
import pytest

from lrctl import aot, integrator, jit, simulation
from lrctl.closed_loop import absolute_tolerances, ehgo_args, initial_state, integrated_state
from lrctl.reference import ReferenceTrajectory
from lrctl.tableau import RADAU5

from conftest import LRCTL


def _kernel(name):
    return simulation.KERNELS.kernels[name]


def test_the_ahead_of_time_kernels_equal_the_jit_on_the_default_scenario(default_sc, capsys):
    """Integration (the 303 steps of the default run), the logged controls, the reference
    and the disturbances: ahead of time and JIT agree to the last bit, with no note."""
    assert simulation.KERNELS.ready()
    sc = default_sc
    args = ehgo_args(sc)
    t_out = simulation.output_times(sc)
    x0 = integrated_state(sc, initial_state(sc, "ehgo"), t_out[0])
    options = dict(rtol=sc.simulation.rtol, atol=absolute_tolerances(sc, "ehgo"), max_step=simulation.MAX_STEP,
                   max_steps=simulation.MAX_STEPS, tableau=RADAU5, max_wall_s=sc.simulation.max_wall_s)
    radau = _kernel("ehgo_radau5")
    ahead = integrator.integrate(radau, args, x0, t_out, **options)
    reference = integrator.integrate(radau.dispatcher, args, x0, t_out, **options)
    assert ahead.status == reference.status == integrator.STATUS_OK
    assert ahead.counts == reference.counts and ahead.counts["accepted_steps"] > 100
    assert np.array_equal(ahead.x, reference.x)

    x = np.ascontiguousarray(ahead.x)
    controls = _kernel("ehgo_controls")
    for got, want in zip(controls(t_out, x, args), controls.dispatcher(t_out, x, args)):
        assert np.array_equal(got, want)
    ref = ReferenceTrajectory(sc.reference).packed()
    series = _kernel("reference_series")
    assert np.array_equal(series(t_out, ref), series.dispatcher(t_out, ref))
    terms = sc.disturbance.as_array()
    disturbance = _kernel("disturbance_series")
    assert np.array_equal(disturbance(t_out, terms, 2), disturbance.dispatcher(t_out, terms, 2))
    # The same at one time (what verify reads from Python at t = 0), and equal to the series.
    at_one, one = _kernel("reference_derivatives"), _kernel("disturbance_derivatives")
    assert at_one.ahead_of_time() is not None and one.ahead_of_time() is not None
    for t in (0.0, 2.5, float(t_out[-1])):
        assert np.array_equal(at_one(t, ref), at_one.dispatcher(t, ref))
        assert np.array_equal(at_one(t, ref), series(np.array([t]), ref)[0])
        for order in (0, 2):
            assert np.array_equal(one(t, terms, order), one.dispatcher(t, terms, order))
    assert "lrctl:" not in capsys.readouterr().err


def test_the_cli_with_the_jit_writes_the_same_run_and_says_so(tmp_path):
    """``LRCTL_AOT=0``: numba's JIT, a note on stderr, and the same summary to the last
    digit (the integration's wall time aside) as the ahead-of-time run."""
    docs = {}
    for switch in ("1", "0"):
        env = {**os.environ, aot.ENV_SWITCH: switch}
        out = tmp_path / switch
        proc = subprocess.run([*LRCTL, "simulate", "--no-plots", "--json", "--out", str(out)], env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert ("LRCTL_AOT=0: the ahead-of-time kernels are not used" in proc.stderr) == (switch == "0")
        doc = json.loads(proc.stdout)
        del doc["timing"], doc["outputs"]
        docs[switch] = (doc, (out / "timeseries.csv").read_bytes())
    assert docs["1"] == docs["0"]  # the csv's digest included


def test_arguments_of_other_types_take_the_jit_with_one_note(default_sc, capsys):
    """A read-only time grid is not what the module was compiled for: the JIT runs (same
    values), one note names the argument, and calls of the compiled types still use it."""
    series = _kernel("reference_series")
    assert series.ahead_of_time() is not None
    ref = ReferenceTrajectory(default_sc.reference).packed()
    ts = np.linspace(0.0, 10.0, 11)
    frozen = ts.copy()
    frozen.setflags(write=False)
    for _ in range(2):
        assert np.array_equal(series(frozen, ref), series.dispatcher(ts, ref))
    err = capsys.readouterr().err
    assert err.count("lrctl:") == 1 and "argument 0: <f8[1C] compiled, <f8[1C,ro] given" in err
    series(ts, ref)
    assert capsys.readouterr().err == ""


def _twice(x):
    return 2.0 * x


def test_a_failed_build_takes_the_jit_with_its_reason_and_is_not_retried(tmp_path, monkeypatch, capsys):
    """The build's failure (here: its examples raise) is kept beside the module: the call
    runs on the JIT after a note with the reason, and the next process does not rebuild."""
    monkeypatch.setenv("LRCTL_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv(aot.ENV_SWITCH, raising=False)
    attempts = []

    def examples():
        attempts.append(1)
        raise ValueError("no example today")

    for _ in range(2):  # two processes, as far as the cache is concerned
        kernel = jit.njit()(_twice)
        aot.provide({"twice": kernel}, examples, ("jit.py",))
        assert kernel(np.ones(3)).tolist() == [2.0, 2.0, 2.0]
        err = capsys.readouterr().err
        assert "ValueError: no example today" in err and "to retry" in err and "using numba's JIT" in err
    assert len(attempts) == 1
    assert [p.suffix for p in (tmp_path / "kernels").glob("lrctl_kernels_*.failed")] == [".failed"]


def test_the_compiled_clock_is_the_python_clock():
    """jit.monotonic in compiled code (clock_gettime) reads time.monotonic's clock, which
    the integrators' wall-clock budget is set on."""
    kernel = jit.njit()(lambda: jit.monotonic())
    kernel()  # compile
    before = time.monotonic()
    now = kernel()
    after = time.monotonic()
    assert before <= now <= after


def test_the_wall_clock_budget_stops_an_ahead_of_time_run(default_sc):
    """The budget inside the ahead-of-time kernel (its compiled clock): 1 us stops the
    run at its first look at the clock, before the first step; the default's 300 s does
    not stop it."""
    assert simulation.KERNELS.ready()
    run = simulation.simulate(default_sc, max_wall_s=1e-6, t_final=2.0)
    assert run.status == "budget" and run.t_stop == 0.0 and "wall-clock budget exhausted" in run.message
    assert simulation.simulate(default_sc, t_final=2.0).ok
