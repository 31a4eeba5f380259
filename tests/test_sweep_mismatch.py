"""Studies over the true plant (model mismatch): axes and draws on ``true_plant.*``.

A study may name ``true_plant.<field>`` although its base has no ``[true_plant]`` table:
the axis starts from the model's value, so the controller keeps the nominal plant while the
real one varies. Checks: the drawn runs keep ``[plant]``; draws are relative to the
model's value (or to a base's declared true value); a grid value equal to the model gives
the base run bit for bit; bad axes and bad drawn values name the study field; a small
sweep's rows are the simulate summaries of their (mismatched) scenarios.
"""

from __future__ import annotations

import numpy as np
import pytest

from lrctl.exceptions import ConfigError
from lrctl.output import tracking_errors
from lrctl.scenario import dumps, loads
from lrctl.simulation import simulate
from lrctl.study import loads as load_study_text
from lrctl.sweeping import sweep

MC = """\
name = "mismatch"
base = "base.toml"
verify = false

[monte_carlo]
draws = {draws}
seed = 3
[monte_carlo.relative]
"true_plant.m_P" = 0.2
"true_plant.m_Q" = 0.2
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory, default_sc):
    path = tmp_path_factory.mktemp("mismatch")
    (path / "base.toml").write_text(dumps(default_sc.replace(**{"simulation.t_final": 2.0})))
    declared = default_sc.replace(**{"simulation.t_final": 2.0, "true_plant.m_P": 0.4})
    (path / "declared.toml").write_text(dumps(declared))
    return path


def test_draws_vary_the_true_plant_and_keep_the_model(folder, default_sc):
    runs = load_study_text(MC.format(draws=200), root=folder).runs()
    assert all(r.scenario.plant == default_sc.plant for r in runs)
    for name in ("m_P", "m_Q"):
        rel = np.array([getattr(r.scenario.true_plant, name) for r in runs]) / getattr(default_sc.plant, name) - 1
        assert np.all(np.abs(rel) <= 0.2) and rel.max() > 0.18 and rel.min() < -0.18
    # Only the named fields are mismatched.
    assert {tuple(sorted(r.scenario.true_plant.given())) for r in runs} == {("m_P", "m_Q")}


def test_draws_are_relative_to_a_declared_true_value(folder):
    text = MC.format(draws=50).replace('base = "base.toml"', 'base = "declared.toml"')
    m_P = np.array([r.scenario.true_plant.m_P for r in load_study_text(text, root=folder).runs()])
    assert np.all(np.abs(m_P / 0.4 - 1) <= 0.2) and m_P.max() > 0.4 * 1.15


def test_a_grid_value_equal_to_the_model_is_the_base_run(folder, default_sc):
    text = 'name = "g"\nbase = "base.toml"\nverify = false\n[grid]\n"true_plant.m_P" = [0.3, 0.36]\n'
    runs = load_study_text(text, root=folder).runs()
    assert [r.scenario.actual_plant.m_P for r in runs] == [0.3, 0.36]
    plain = loads((folder / "base.toml").read_text())
    assert runs[0].scenario.true_plant is not None and plain.true_plant is None
    a, b = simulate(runs[0].scenario), simulate(plain)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.estimates, b.estimates)


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace('"true_plant.m_P" = 0.2', '"true_plant.mass" = 0.2'),
     "monte_carlo.relative.true_plant.mass: unknown axis 'true_plant.mass'"),
    (lambda s: s.replace('[monte_carlo.relative]\n"true_plant.m_P" = 0.2',
                         '[monte_carlo.uniform]\n"true_plant.m_P" = [-1.0, -0.5]\n[monte_carlo.relative]'),
     "monte_carlo draw 0: true_plant.m_P (true_plant.m_P): "),
])
def test_bad_true_plant_axes_name_the_study_field(folder, edit, message):
    with pytest.raises(ConfigError) as err:
        load_study_text(edit(MC.format(draws=2)), root=folder).runs()
    assert str(err.value).startswith(message), str(err.value)


def test_a_mismatch_sweep_rows_are_the_simulate_summaries(folder, tmp_path):
    spec = load_study_text(MC.format(draws=2), root=folder)
    df = sweep(spec, out=tmp_path)
    assert set(df["status"]) == {"ok"}
    assert {"true_plant.m_P", "true_plant.m_Q"} <= set(df.columns)
    run = spec.runs()[1]
    assert df.iloc[1]["true_plant.m_P"] == run.scenario.true_plant.m_P
    errors = tracking_errors(simulate(run.scenario))
    assert df.iloc[1]["x_max_after_settle"] == errors["x"]["max_after_settle"]
