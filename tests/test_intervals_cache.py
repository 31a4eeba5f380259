"""The cache of proven results (lrctl.intervals.cache): its key holds exactly what the bounds
read.

- A scenario that differs only in what the bounds do not read (eps, the eps grid, the
  integrator's and the sampler's settings, the initial state, the loop as built) reads the
  entry back, with the same proven numbers; a change of anything they read (a plant
  parameter, a gain, the reference, a disturbance amplitude, t_final, the domain, the
  budget) is a new entry.
- The projection the cached computations run on (:func:`proof_inputs`) gives the numbers of
  the full scenario, bit for bit, on a scenario that differs from it in every field it
  replaces (and the test checks that it does).
- The jerk residual's branch and bound, cached: verify's own entry is read back with its
  number, and a changed input recomputes it.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

import lrctl.intervals.bounds as bounds_module
import lrctl.intervals.cache as cache_module
from lrctl.intervals import (Interval, Maximum, ProofDomain, compute_bounds, jerk_residual_bound,
                             proof_inputs, proven_bounds, proven_jerk_residual)
from lrctl.intervals.cache import FILLER
from lrctl.intervals.carrier import CarrierSpace
from lrctl.scenario import load, to_dict
from lrctl.simulation import lyapunov_weights

ROOT = Path(__file__).resolve().parents[1]
CERTIFIABLE = ROOT / "analysis" / "certifiable.toml"
#: Boxes per bound: the numbers only have to be reproducible, not tight.
BUDGET = 60

#: Changes the bounds must not see (a cache hit with the same proven numbers).
UNREAD = {
    "eps": {"observer.eps": 0.02},
    "eps_grid": {"certificate.eps_grid": [0.02, 0.04]},
    "poles": {"observer.poles": [-2.0, -1.5, -1.0]},
    "saturation": {"observer.saturation.e1": 0.7},
    "integrator": {"simulation.rtol": 1e-7, "simulation.output_dt": 0.01},
    "settle_time": {"simulation.settle_time": 2.0},
    "initial_state": {"simulation.initial_state.beta": 0.05},
    "sampler": {"certificate.samples": 500, "certificate.seed": 7},
    "delta": {"certificate.delta": 0.001},  # the domain's delta is the one read
    "name": {"name": "renamed", "description": "another"},
}
#: Changes the bounds read (a new entry).
READ = {
    "plant": {"plant.m_P": 0.33},
    "gain": {"gains.k1": 4.5},
    "carrier gain": {"gains.k3": 90.0},
    "reference": {"reference.segments[0].target": [0.03, 0.02, 0.02]},
    "disturbance": {"disturbance.x[0].amplitude": 0.06},
    "t_final": {"simulation.t_final": 12.0},
}
#: A short t_final (kept by the projection) keeps the carrier bounds' time boxes few.
SHORT = {"t_final": 0.1, "settle_time": 0.05, "output_dt": 0.01}
#: A disturbance, so that its amplitude is an input to change.
WIND = {"x": [{"amplitude": 0.05, "omega": 1.0, "phase": 0.0, "offset": 0.0}]}


@pytest.fixture
def store(tmp_path, monkeypatch):
    """A fresh cache folder for the proven results only (the compiled kernels stay put)."""
    monkeypatch.setattr(cache_module, "cache_dir", lambda: tmp_path)
    return tmp_path / "proven-bounds"


@pytest.fixture(scope="module")
def base():
    sc = load(CERTIFIABLE).with_(disturbance=WIND, certificate={"samples": 1000})
    P_e, _ = lyapunov_weights(sc.gains)
    return sc, ProofDomain(P_e, 0.0164, sc.certificate.delta)


def _proven(b) -> dict:
    """The proven part of every bound (the sampled values are the scenario's own)."""
    return {name: {k: v for k, v in asdict(x).items() if k != "sampled"} for name, x in b.items()}


def test_bounds_are_read_back_for_what_they_do_not_read_and_recomputed_for_what_they_do(
        base, store):
    sc, domain = base
    first = proven_bounds(sc, domain, max_evaluations=BUDGET)
    assert not first.cached and len(list(store.glob("*.json"))) == 1
    for what, change in UNREAD.items():
        other = proven_bounds(sc.replace(**change), domain, max_evaluations=BUDGET)
        assert other.cached, what
        assert _proven(other) == _proven(first), what
        assert other.scenario_sha256 == sc.replace(**change).digest() != first.scenario_sha256
    # The sampled values beside the proven ones are the scenario's own: another sampler,
    # other samples.
    resampled = proven_bounds(sc.replace(**UNREAD["sampler"]), domain, max_evaluations=BUDGET)
    assert resampled.u1_sup.sampled != first.u1_sup.sampled
    assert len(list(store.glob("*.json"))) == 1
    changed = {what: (sc.replace(**change), domain) for what, change in READ.items()}
    changed["domain"] = (sc, ProofDomain(domain.P_e, 0.9 * domain.c_e, domain.delta))
    for n, (what, (other, d)) in enumerate(changed.items(), start=2):
        assert not proven_bounds(other, d, max_evaluations=BUDGET).cached, what
        assert len(list(store.glob("*.json"))) == n, what
    assert not proven_bounds(sc, domain, max_evaluations=BUDGET + 1).cached  # the budget
    assert proven_bounds(sc, domain, max_evaluations=BUDGET).cached
    assert not list(store.glob("*.tmp"))


def _leaves(data, prefix=""):
    """``{dotted path: value}`` of nested dicts (lists and None are leaves)."""
    if not isinstance(data, dict):
        return {prefix: data}
    out = {}
    for key, value in data.items():
        out.update(_leaves(value, f"{prefix}.{key}" if prefix else key))
    return out


#: Every field :data:`FILLER` replaces, changed (and the loop as built present).
EVERYTHING_ELSE = {
    "name": "everything else", "description": "changed",
    "observer": {"eps": 0.004, "poles": [-2.0, -1.5, -1.2], "platform_force": "commanded",
                 "saturation": {"e1": 0.6, "e2": 2.5, "sigma_q": 6.0, "beta1": 0.4, "beta2": 4.0,
                                "varsigma_beta": 40.0},
                 "carrier": "filter", "carrier_bandwidth": 8.0},
    "simulation": {"mode": "ehgo", "settle_time": 0.05, "output_dt": 0.004, "rtol": 2e-5,
                   "atol": 2e-7, "position_tolerance": 0.2, "angle_tolerance": 0.3,
                   "max_wall_s": 200.0,
                   "initial_state": {"q1": [0.01, 0.02, 0.03], "q1_dot": [0.01, 0.02, 0.03],
                                     "beta": 0.01, "beta_dot": 0.02},
                   "initial_estimate": {"e1": [0.01, 0.02, 0.03], "e2": [0.01, 0.02, 0.03],
                                        "sigma_q": [0.1, 0.2, 0.3], "beta1": 0.01,
                                        "beta2": 0.02, "varsigma_beta": 0.3}},
    "certificate": {"delta": 0.0003, "samples": 300, "seed": 3, "eps_grid": [0.002, 0.02],
                    "cross_term_solves": 12},
    "implementation": {"rate_hz": 1000.0},
    "measurement": {"std": [1e-3] * 4, "bias": [0.0] * 4, "delay": 0.0, "seed": 1},
    "actuators": {"carrier_arm": 0.2, "thrust_min": [0.0, 0.0, -3.0, -3.0],
                  "thrust_max": [12.0, 12.0, 3.0, 3.0]},
    "true_plant": {"m_P": 0.33},
}


def test_proof_inputs_give_the_full_scenarios_numbers_bit_for_bit(base):
    sc = base[0].with_(**EVERYTHING_ELSE).with_(simulation=SHORT)
    projected = proof_inputs(sc)
    # The filter's two bandwidth keys exclude each other: the eps-scaled variant changes the
    # other one, and projects onto the same proof inputs.
    scaled = sc.replace(**{"observer.carrier_bandwidth": None, "observer.carrier_bandwidth_ratio": 0.3})
    assert proof_inputs(scaled) == projected
    kept = _leaves(to_dict(projected))
    differ = set()
    for variant in (sc, scaled):
        full = _leaves(to_dict(variant))
        differ |= {p for p in full.keys() | kept.keys() if full.get(p) != kept.get(p)}
    replaced = set(_leaves(FILLER)) | {"simulation.output_dt"}
    # The test changes every field the projection replaces (so a field added to FILLER
    # must be added here), and the projection keeps everything else.
    assert {p for p in replaced if not any(d == p or d.startswith(p + ".") for d in differ)} == set()
    assert all(any(d == p or d.startswith(p + ".") for p in replaced) for d in differ)
    assert projected.plant == sc.plant and projected.gains == sc.gains
    assert projected.reference == sc.reference and projected.disturbance == sc.disturbance
    assert projected.simulation.t_final == sc.simulation.t_final
    P_e, P_beta = lyapunov_weights(sc.gains)
    # The allocation's bounds (by compute_bounds, on each scenario as given) ...
    domain = ProofDomain(P_e, 0.0164, sc.certificate.delta, force_error_max=1.0)
    assert (_proven(compute_bounds(sc, domain, max_evaluations=BUDGET))
            == _proven(compute_bounds(projected, domain, max_evaluations=BUDGET)))
    # ... and the carrier loop's space, with the carrier command's third derivative enclosed
    # over its first boxes (what the carrier bounds and the jerk residual search; their
    # branch and bound costs tens of times more).
    c_beta = sc.certificate.delta ** 2 / np.linalg.inv(P_beta)[0, 0]
    enclosures = []
    for scenario in (sc, projected):
        space = CarrierSpace(scenario, P_e, 0.0164, P_beta, c_beta)
        third = space.third([Interval(space.lo[:, i], space.hi[:, i])
                             for i in range(space.lo.shape[1])])
        enclosures.append((space.lo, space.hi, third.lo, third.hi))
    assert all(np.array_equal(a, b) for a, b in zip(*enclosures))


def test_proof_inputs_are_a_valid_scenario_at_any_t_final(base):
    """The filler's settle time and output spacing fit any t_final (the loader checks)."""
    for t_final in (1e-3, 7.0, 1e4):
        sc = base[0].with_(simulation={"t_final": t_final, "settle_time": t_final / 2,
                                       "output_dt": t_final / 100})
        assert proof_inputs(sc).simulation.t_final == t_final


def test_verify_reads_its_jerk_residual_back_and_a_changed_input_recomputes_it(
        verified, monkeypatch, tmp_path):
    """certifiable.toml's verify wrote its jerk residual's branch and bound to the cache: the
    same call at another eps (what a second verify makes) reads it back with the same
    numbers, without computing; in a fresh cache, an unchanged input is read back and a
    changed one (a plant parameter, h0, c_e, t_final) computes it again."""
    from lrctl.intervals import CARRIER_EVALUATIONS
    from lrctl.stability.command_derivatives import RESIDUAL_RTOL

    cert = verified(load(CERTIFIABLE))
    sc, om, lin = cert.scenario, cert.omega, cert.plant.jerk_linear
    assert lin.method == "interval"
    calls = []

    def counted(*args, **kwargs):
        calls.append(args)
        return jerk_residual_bound(*args, **kwargs)

    monkeypatch.setattr(bounds_module, "jerk_residual_bound", counted)
    args = (om.rule.P, om.c_e, om.beta_shape, om.c_beta, lin.jacobian)
    again = proven_jerk_residual(sc.with_(eps=0.05), *args,
                                 max_evaluations=CARRIER_EVALUATIONS, rtol=RESIDUAL_RTOL)
    assert calls == []
    assert (again.upper, again.lower, again.evaluations) == (lin.proven, lin.proven_lower,
                                                             lin.evaluations)
    # The misses, in a fresh cache. Whether it computes is what matters here, so the search
    # is replaced by a stand-in (the real one costs seconds a call): each call returns a new
    # number, and a read-back must return the stored one exactly.
    monkeypatch.setattr(cache_module, "cache_dir", lambda: tmp_path)

    def stand_in(*args, **kwargs):
        calls.append(args)
        return Maximum(upper=0.1 * len(calls) + 1e-17, lower=0.05, argmax=(0.5,) * 9,
                       evaluations=len(calls), converged=False, stopped="boxes")

    monkeypatch.setattr(bounds_module, "jerk_residual_bound", stand_in)
    small = dict(max_evaluations=4, rtol=RESIDUAL_RTOL)
    first = proven_jerk_residual(sc, *args, **small)
    assert len(calls) == 1 and first.upper == 0.1 + 1e-17
    assert proven_jerk_residual(sc.with_(eps=0.05), *args, **small) == first
    assert len(calls) == 1
    for changed in (dict(scenario=sc.with_(plant={"m_P": 0.31})),
                    dict(h0=np.asarray(lin.jacobian) * (1 + 1e-9)),
                    dict(c_e=om.c_e * (1 + 1e-12)),
                    dict(scenario=sc.with_(t_final=9.0))):
        given = dict(zip(("P_e", "c_e", "P_beta", "c_beta", "h0"), args))
        given.update(changed)
        scenario = given.pop("scenario", sc)
        n = len(calls)
        proven_jerk_residual(scenario, **given, **small)
        assert len(calls) == n + 1, changed


def test_the_code_key_finds_every_import_a_full_parse_finds():
    """The code in the key follows imports found line by line (cache._import_statements);
    on every module of lrctl they are exactly those of a walk of the whole parsed module
    (functions' imports included)."""
    import ast

    package = Path(cache_module.__file__).resolve().parents[1]
    for path in sorted(package.rglob("*.py")):
        walked = [n for n in ast.walk(ast.parse(path.read_text()))
                  if isinstance(n, (ast.Import, ast.ImportFrom))]
        found = cache_module._import_statements(path.read_text())
        assert sorted(map(ast.dump, found)) == sorted(map(ast.dump, walked)), path


def test_a_cache_that_cannot_be_written_leaves_no_partial_file(tmp_path, monkeypatch):
    """A write that fails midway (disk full) returns the result, writes no entry and leaves
    no temporary file behind; the next call computes again."""
    monkeypatch.setenv("LRCTL_CACHE_DIR", str(tmp_path))

    def failing_dump(obj, fh):
        fh.write("{\"key\": ")
        raise OSError("no space left on device")

    monkeypatch.setattr(cache_module.json, "dump", failing_dump)
    calls = []

    def compute(x):
        calls.append(x)
        return x * 2

    for _ in range(2):
        result, hit = cache_module.cached("test", compute, {"x": 3}, encode=lambda r: r,
                                          decode=lambda r: r)
        assert (result, hit) == (6, False)
    assert calls == [3, 3]
    assert list(tmp_path.rglob("*.tmp")) == [] and list(tmp_path.rglob("*.json")) == []
