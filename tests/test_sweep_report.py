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
#: What the section reads of a Certificate (lrctl.verify's typed result): the eps* bracket.
#: Its Omega levels are there to show they are not read: without verify = true no run is
#: held to them (a test checks that moving them changes nothing).
CERT = SimpleNamespace(omega=SimpleNamespace(c_e=1.0, c_beta=0.5), eps_star=EpsStar(0.0, 0.0, None))


@pytest.fixture(scope="module")
def folder(tmp_path_factory, default_sc):
    path = tmp_path_factory.mktemp("study-report")
    (path / "base.toml").write_text(dumps(default_sc.replace(**{"simulation.t_final": 2.0})))
    (path / "tiny.toml").write_text(STUDY)
    return path


def synthetic(folder, left=None):
    """A hand-made table of the tiny study: errors with a known minimum, V maxima that
    would say run 1 (V_e 2 > c_e) and run 3 (V_beta 0.6 > c_beta) left CERT's levels, and
    with ``left`` a ``left_omega`` column (a table of a study run with verify = true)."""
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
    table = pd.DataFrame(rows)
    if left is not None:
        table["left_omega"] = pd.Series(left, dtype=object)
    return StudyData(study=study, table=table, path="tiny.parquet")


#: A verify = true column that contradicts the V maxima: run 0 left (its V are low), run 1
#: stayed inside (V_e_max 2 > c_e), run 3 has no verdict (its certificate failed), run 5
#: diverged (its False is overruled: a run that did not finish counts as having left).
VERIFIED = [True, False, False, None, False, False]


def test_optimum_and_points_on_a_known_table(folder):
    data = synthetic(folder)
    best = optimum(data.table, "observer.eps")
    assert best == {"x": 0.01, "error": 0.025, "interior": True}
    rows = points(data)
    np.testing.assert_allclose([r["median"] for r in rows], [0.06, 0.025, 0.04], rtol=1e-12)
    assert rows[2]["statuses"] == {"ok": 1, "diverged": 1}


def test_without_verify_the_probability_of_leaving_omega_is_not_computed(folder):
    """No left_omega column: no number (the V maxima are Lyapunov levels, not Omega's),
    whatever the report scenario's c_e and c_beta; no Omega figure; the context says so."""
    data = synthetic(folder)
    assert left_omega(data) is None
    assert [r["left_omega"] for r in points(data)] == [None, None, None]
    moved = SimpleNamespace(omega=SimpleNamespace(c_e=1e-9, c_beta=1e-9), eps_star=CERT.eps_star)
    for cert in (CERT, moved):
        assert list(figures(data, cert)) == ["fig-study-tradeoff", "fig-study-distribution"]
        ctx = context(data, cert)
        assert ctx["verified"] is False and ctx["unjudged"] == 0
        assert all(r["left_omega"] is None for r in ctx["points"])


def test_with_verify_each_runs_own_left_omega(folder):
    """The table's left_omega as is, a run not finished counting as left and a finished run
    without a verdict left out of its point's share."""
    data = synthetic(folder, VERIFIED)
    np.testing.assert_array_equal(left_omega(data), [1.0, 0.0, 0.0, np.nan, 0.0, 1.0])
    # Point 0: runs 0 (left) and 1 (inside); point 1: run 2 only (run 3 has no verdict);
    # point 2: run 4 (inside) and run 5 (diverged).
    assert [r["left_omega"] for r in points(data)] == [0.5, 0.0, 0.5]
    assert list(figures(data, CERT)) == ["fig-study-tradeoff", "fig-study-distribution", "fig-study-omega"]
    ctx = context(data, CERT)
    assert ctx["verified"] is True and ctx["unjudged"] == 1 and ctx["x"] == "observer.eps" and ctx["runs"] == 6
    none_judged = synthetic(folder, [None] * 5 + [False])
    assert [r["left_omega"] for r in points(none_judged)] == [None, None, 1.0]


@pytest.fixture(scope="module")
def report(folder, tmp_path_factory, filter_certified):
    """``lrctl.report`` with the tiny study (verify = false): its HTML, its sweep's table and
    the ReportData it rendered (kept to render a verified study's section without a second
    report)."""
    import lrctl
    import lrctl.reporting.build as build

    from conftest import recorded_fast_filter

    out = tmp_path_factory.mktemp("study-report-out")
    rendered = []
    real = build.render_html

    def keeping(data, **kwargs):
        rendered.append(data)
        return real(data, **kwargs)

    with recorded_fast_filter(filter_certified), pytest.MonkeyPatch.context() as mp:  # the carrier
        mp.setattr(build, "render_html", keeping)  # section's certificate is not this test's
        written = lrctl.report(lrctl.load_scenario(folder / "base.toml"), out=out, formats=["html"],
                               empirical=False, study=folder / "tiny.toml", study_out=out / "sweep")
    (data,) = rendered
    return {"html": written[0].read_text(), "table": pd.read_parquet(out / "sweep" / "tiny.parquet"), "data": data}


def study_section(html: str) -> str:
    return html[html.index('<section id="study">'):]


def test_report_has_the_study_section(report):
    section = study_section(report["html"])
    for key in ("fig-study-tradeoff", "fig-study-distribution"):
        assert f'<figure id="{key}">' in section
    table = report["table"]
    assert len(table) == 6 and f"{len(table)} runs of the study" in section
    # One row per grid point in the section's last table, with the table's medians.
    body = section[section.rindex("<table>"):]
    assert len(re.findall(r"<tr><td class=\"num\">\d+</td>", body)) == 3
    med = table.groupby("point")["x_max_after_settle"].median()
    from lrctl.reporting.build import fmt

    for value in med:
        assert fmt(value, "m") in body
    # verify = false: no Omega figure, a sentence why, and "not computed" in every row.
    assert "left_omega" not in table and 'id="fig-study-omega"' not in section
    assert "The probability of leaving Ω is not computed" in section
    assert "run the study with <code>verify = true</code>" in section
    assert re.findall(r'<td class="num">([^<]*)</td></tr>', body) == ["not computed"] * 3


def test_a_verified_study_shows_each_runs_own_share(report, folder):
    import dataclasses

    from lrctl.reporting.build import fmt, render_html

    html = render_html(dataclasses.replace(report["data"], study=synthetic(folder, VERIFIED)))
    section = study_section(html)
    assert '<figure id="fig-study-omega">' in section and "not computed" not in section
    assert "left their own certificate’s Ω" in section
    assert "1 finished run whose certificate could not be computed is left out" in section
    body = section[section.rindex("<table>"):]
    last_cells = re.findall(r'<td class="num">([^<]*)</td></tr>', body)  # P(leave Ω), per point
    assert last_cells == [fmt(share) for share in (0.5, 0.0, 0.5)]
