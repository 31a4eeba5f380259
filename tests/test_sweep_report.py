"""The study section of the report (lrctl report --study): its numbers and its figures."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from lrctl.reporting.study import StudyData, context, figures, left_omega, optimum, points
from lrctl.scenario import dumps
from lrctl.stability.certificate import EpsStar
from lrctl.study import loads as load_study_text

STUDY = """\
name = "tiny"
base = "base.toml"
verify = false
[grid]
"observer.eps" = [0.005, 0.01, 0.02]
[monte_carlo]
draws = 2
seed = 3
[monte_carlo.uniform]
"disturbance.x[0].phase" = [0.0, 6.283185307179586]
"""
#: What the section reads of a Certificate (lrctl.verify's typed result): the levels of
#: Omega and the eps* bracket.
CERT = SimpleNamespace(omega=SimpleNamespace(c_e=1.0, c_beta=0.5), eps_star=EpsStar(0.0, 0.0, None))


@pytest.fixture(scope="module")
def folder(tmp_path_factory, default_sc):
    path = tmp_path_factory.mktemp("study-report")
    (path / "base.toml").write_text(dumps(default_sc.replace(**{"simulation.t_final": 2.0})))
    (path / "tiny.toml").write_text(STUDY)
    return path


def synthetic(folder):
    """A hand-made table of the tiny study: errors with a known minimum, known V maxima."""
    study = load_study_text(STUDY, root=folder)
    rows = []
    errors = {0.005: [0.05, 0.07], 0.01: [0.02, 0.03], 0.02: [0.04, 0.04]}
    V = {0.005: [(0.5, 0.1), (2.0, 0.1)], 0.01: [(0.5, 0.1), (0.5, 0.6)], 0.02: [(0.1, 0.1), (0.1, 0.1)]}
    for point, eps in enumerate(errors):
        for draw in range(2):
            rows.append({"run": 2 * point + draw, "point": point, "draw": draw, "observer.eps": eps,
                         "status": "ok", "x_max_after_settle": errors[eps][draw],
                         "V_e_max": V[eps][draw][0], "V_beta_max": V[eps][draw][1]})
    rows[-1]["status"] = "diverged"
    rows[-1]["x_max_after_settle"] = np.nan
    return StudyData(study=study, table=pd.DataFrame(rows), path="tiny.parquet")


def test_optimum_omega_and_points_on_a_known_table(folder):
    data = synthetic(folder)
    best = optimum(data.table, "observer.eps")
    assert best == {"x": 0.01, "error": 0.025, "interior": True}
    left, levels = left_omega(data, CERT)
    # Run 1: V_e 2 > 1; run 3: V_beta 0.6 > 0.5; run 5 diverged.
    np.testing.assert_array_equal(left, [False, True, False, True, False, True])
    assert "c_e = 1" in levels
    rows = points(data, CERT)
    assert [r["left_omega"] for r in rows] == [0.5, 0.5, 0.5]
    np.testing.assert_allclose([r["median"] for r in rows], [0.06, 0.025, 0.04], rtol=1e-12)
    assert rows[2]["statuses"] == {"ok": 1, "diverged": 1}


def test_figures_and_context(folder):
    data = synthetic(folder)
    drawn = figures(data, CERT)
    assert list(drawn) == ["fig-study-tradeoff", "fig-study-distribution", "fig-study-omega"]
    ctx = context(data, CERT)
    assert ctx["x"] == "observer.eps" and ctx["best"][0]["interior"] and ctx["runs"] == 6


def test_report_has_the_study_section(folder, tmp_path, filter_certified):
    import lrctl

    from conftest import recorded_fast_filter

    with recorded_fast_filter(filter_certified):  # the carrier section's certificate: not this test's
        written = lrctl.report(lrctl.load_scenario(folder / "base.toml"), out=tmp_path, formats=["html"],
                               empirical=False, study=folder / "tiny.toml", study_out=tmp_path / "sweep")
    html = written[0].read_text()
    section = html[html.index('<section id="study">'):]
    for key in ("fig-study-tradeoff", "fig-study-distribution", "fig-study-omega"):
        assert f'<figure id="{key}">' in section
    table = pd.read_parquet(tmp_path / "sweep" / "tiny.parquet")
    assert len(table) == 6 and f"{len(table)} runs of the study" in section
    # One row per grid point in the section's last table, with the table's medians.
    body = section[section.rindex("<table>"):]
    assert len(re.findall(r"<tr><td class=\"num\">\d+</td>", body)) == 3
    med = table.groupby("point")["x_max_after_settle"].median()
    from lrctl.reporting.build import fmt

    for value in med:
        assert fmt(value, "m") in body


def test_each_runs_own_omega_when_verified(folder):
    """With verify = true the table's left_omega is used as is (a run not finished counts)."""
    data = synthetic(folder)
    table = data.table.assign(left_omega=[False, False, True, None, False, False])
    left, levels = left_omega(StudyData(study=data.study, table=table, path=""), CERT)
    np.testing.assert_array_equal(left, [False, False, True, True, False, True])
    assert levels == "each run's own c_e and c_beta"
