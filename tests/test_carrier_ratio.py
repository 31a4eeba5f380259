"""``observer.carrier_bandwidth_ratio``: the command filter whose bandwidth scales with the
observer, omega = c / eps.

Checks: strict loading (exactly one of ``carrier_bandwidth`` and ``carrier_bandwidth_ratio``
with the filter, none with the paper's design, c positive and inside its tested range), each
bad case a one-line config error from the CLI with exit 2 and no traceback; the round trip;
``Observer.filter_bandwidth`` is the one bandwidth every reader uses; a ratio scenario is
bit-identical in ``simulate`` (continuous and sampled-data) to the same scenario with the
fixed bandwidth c / eps; a change of eps (``replace``, and the runs of a study's eps grid)
rescales omega, and the simulated loop with it (a frozen omega fails these); short runs at
both ends of the tested range finish.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import edit_toml, run_lrctl
from lrctl.closed_loop import ehgo_args
from lrctl.exceptions import ConfigError
from lrctl.scenario import dumps, from_dict, loads, to_dict
from lrctl.sections import CARRIER_RATIO_RANGE
from lrctl.simulation import simulate
from lrctl.study import loads as loads_study

RATIO = 0.5


def scaled(sc, ratio=RATIO, **changes):
    return sc.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth_ratio": ratio, **changes})


def fixed(sc, omega, **changes):
    return sc.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth": omega,
                         "observer.carrier_bandwidth_ratio": None, **changes})


#: (the observer keys added to the default's, the field named, words of the message)
BAD = [
    ({"carrier": '"filter"'}, "observer.carrier_bandwidth", "missing key; carrier = 'filter' needs"),
    ({"carrier": '"filter"', "carrier_bandwidth": "50.0", "carrier_bandwidth_ratio": "0.5"},
     "observer.carrier_bandwidth_ratio", "allowed: one of carrier_bandwidth"),
    ({"carrier": '"paper"', "carrier_bandwidth_ratio": "0.5"}, "observer.carrier_bandwidth_ratio",
     "not allowed with carrier = 'paper'; allowed: only with carrier = 'filter'"),
    ({"carrier_bandwidth_ratio": "0.5"}, "observer.carrier_bandwidth_ratio", "only with carrier = 'filter'"),
    ({"carrier": '"filter"', "carrier_bandwidth_ratio": "0.0"}, "observer.carrier_bandwidth_ratio", "finite number > 0"),
    ({"carrier": '"filter"', "carrier_bandwidth_ratio": "-0.5"}, "observer.carrier_bandwidth_ratio", "finite number > 0"),
    ({"carrier": '"filter"', "carrier_bandwidth_ratio": "nan"}, "observer.carrier_bandwidth_ratio", "finite number > 0"),
    ({"carrier": '"filter"', "carrier_bandwidth_ratio": "0.005"}, "observer.carrier_bandwidth_ratio",
     "tested on; allowed: 0.01 <= |carrier_bandwidth_ratio| <= 10"),
    ({"carrier": '"filter"', "carrier_bandwidth_ratio": "10.5"}, "observer.carrier_bandwidth_ratio",
     "tested on; allowed: 0.01 <= |carrier_bandwidth_ratio| <= 10"),
    ({"carrier": '"filter"', "carrier_bandwidth_ratio": '"0.5"'}, "observer.carrier_bandwidth_ratio", "wrong type"),
]
IDS = ["neither", "both", "paper", "absent-carrier", "zero", "negative", "nan", "below", "above", "string"]


def bad_text(shown_text, keys):
    lines = ['platform_force = "applied"'] + [f"{k} = {v}" for k, v in keys.items()]
    return edit_toml(shown_text, "observer", "platform_force", "\n".join(lines))


@pytest.mark.parametrize("keys, field, words", BAD, ids=IDS)
def test_bad_ratio_settings_are_one_line_config_errors(shown_text, keys, field, words):
    with pytest.raises(ConfigError) as err:
        loads(bad_text(shown_text, keys))
    text = str(err.value)
    assert text.startswith(f"{field}:") and words in text and "\n" not in text, text


@pytest.mark.parametrize("keys, field, words", BAD, ids=IDS)
def test_cli_exits_2_on_each_bad_ratio_setting(tmp_path, shown_text, keys, field, words):
    path = tmp_path / "bad.toml"
    path.write_text(bad_text(shown_text, keys))
    proc = run_lrctl("simulate", path, "--no-plots", "--out", tmp_path / "out", timeout=120)
    assert proc.returncode == 2 and proc.stdout == "" and not (tmp_path / "out").exists()
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert f"{field}:" in proc.stderr and words in proc.stderr, proc.stderr


def test_the_ratio_round_trips_and_is_the_one_bandwidth(default_sc):
    sc = scaled(default_sc)
    assert loads(dumps(sc)) == sc and "carrier_bandwidth_ratio = 0.5" in dumps(sc)
    assert "carrier_bandwidth =" not in dumps(sc)
    assert sc.observer.carrier_bandwidth is None and sc.observer.filter_bandwidth == RATIO / 0.01
    assert fixed(default_sc, 60.0).observer.filter_bandwidth == 60.0
    assert default_sc.observer.filter_bandwidth is None
    assert ehgo_args(sc).omega == RATIO / 0.01 and ehgo_args(default_sc).omega == 0.0
    # Switching the design back is a config change like any other (no stale ratio).
    paper = sc.replace(**{"observer.carrier": "paper", "observer.carrier_bandwidth_ratio": None})
    assert paper.observer.filter_bandwidth is None and "carrier_bandwidth" not in dumps(paper)


@pytest.mark.parametrize("implementation", [None, {"rate_hz": 1000.0}], ids=["continuous", "sampled"])
def test_a_ratio_scenario_simulates_bit_for_bit_like_its_fixed_bandwidth(default_sc, implementation):
    base = default_sc.with_(t_final=1.5)
    if implementation is not None:
        data = to_dict(base)
        data["implementation"] = implementation
        base = from_dict(data)
    a = simulate(scaled(base))
    b = simulate(fixed(base, RATIO / base.observer.eps))
    assert a.ok and b.ok and a.integrator == b.integrator
    assert np.array_equal(a.t, b.t) and np.array_equal(a.states, b.states)
    assert np.array_equal(a.estimates, b.estimates)
    assert all(np.array_equal(a.series[k], b.series[k], equal_nan=True) for k in a.series)


def test_a_change_of_eps_rescales_the_filter(default_sc, tmp_path):
    """omega follows eps through ``replace`` and through a study's eps grid, and the run at
    the second eps is the fixed-bandwidth run at c / eps there, not at the first eps's."""
    base = scaled(default_sc.with_(t_final=1.5))
    (tmp_path / "base.toml").write_text(dumps(base))
    study = loads_study('name = "eps"\nbase = "base.toml"\nverify = false\n[grid]\n"observer.eps" = [0.01, 0.005]\n',
                        root=tmp_path)
    runs = study.runs()
    assert [r.scenario.observer.eps for r in runs] == [0.01, 0.005]
    assert [ehgo_args(r.scenario).omega for r in runs] == [RATIO / 0.01, RATIO / 0.005]
    half = runs[1].scenario
    assert half == base.replace(**{"observer.eps": 0.005})
    moved = simulate(half)
    rescaled = simulate(fixed(half, RATIO / 0.005))
    frozen = simulate(fixed(half, RATIO / 0.01))
    assert moved.ok and np.array_equal(moved.states, rescaled.states)
    assert np.max(np.abs(moved.series["beta_f"] - frozen.series["beta_f"])) > 1e-6


def test_the_cli_eps_override_rescales_the_filter_and_says_so(default_sc, tmp_path):
    path = tmp_path / "scaled.toml"
    path.write_text(dumps(scaled(default_sc)))
    proc = run_lrctl("simulate", path, "--eps", "0.005", "--t-final", "1.5", "--no-plots", "--json",
                     "--out", tmp_path / "out", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "eps = 0.005 s, carrier filter omega = 100 rad/s" in proc.stderr
    # The run is the fixed-bandwidth run at 0.5 / 0.005 = 100 rad/s, not at 50.
    doc = json.loads(proc.stdout)
    ref = simulate(fixed(default_sc, 100.0), eps=0.005, t_final=1.5)
    assert doc["errors"]["x"]["max"] == ref.errors["x"].max


@pytest.mark.parametrize("ratio", CARRIER_RATIO_RANGE)
def test_short_runs_at_the_ends_of_the_tested_range_finish(default_sc, ratio):
    run = simulate(scaled(default_sc, ratio), t_final=1.5)
    assert run.ok and np.all(np.isfinite(run.states))
