"""``lrctl verify``'s terminal table: fits its width, names every check, counts agree."""

from __future__ import annotations

import dataclasses

import pytest

from lrctl.reporting import terminal
from lrctl.stability.hypotheses import saturation_checks


@pytest.fixture(scope="module")
def result(default_sc, verified):
    return verified(default_sc)


@pytest.mark.parametrize("width", [terminal.WIDTH, terminal.MIN_WIDTH])
def test_every_line_fits_the_width(result, width):
    text = terminal.render_table(result, width)
    assert max(len(line) for line in text.splitlines()) <= width


def test_names_every_check_with_its_verdict_under_a_header(result):
    lines = terminal.render_table(result).splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("check "))
    assert lines[header].split() == ["check", "paper", "value", "threshold", "method", "result"]
    verdict_col = lines[header].index("result")
    rows = lines[header + 2:]
    for check in result.checks:
        (row,) = [line for line in rows if line.startswith(check.name + " ")]
        assert row[verdict_col:].strip() == ("PASS" if check.passed else "FAIL")


@pytest.fixture(scope="module")
def failing(result):
    """The default's certificate with its e1 clip level set below sup |e1| over Omega."""
    (ok,) = [b for b in result.domain.saturation if b.name == "e1"]
    (low,) = saturation_checks([dataclasses.replace(ok, level=0.5 * ok.sup)])
    checks = tuple(low if c.id == low.id else c for c in result.checks)
    return dataclasses.replace(result, checks=checks)


def test_the_default_passes_with_the_configured_eps_inside_the_certified_interval(result):
    text = terminal.render_table(result)
    assert result.passed
    assert f"{len(result.checks)} of {len(result.checks)} checks passed: PASS" in text
    assert "failed (" not in text
    assert result.eps < result.plant.lmi.eps_star
    assert f"configured eps = {terminal.number(result.eps)}: inside the certified interval" in text


def test_counts_and_failed_list_agree_with_the_result(failing):
    text = terminal.render_table(failing)
    assert [c.id for c in failing.failed] == ["saturation_e1"]
    passed = len(failing.checks) - len(failing.failed)
    assert f"{passed} of {len(failing.checks)} checks passed: FAIL" in text
    listed = text.partition(f"failed ({len(failing.failed)}):")[2].partition("CAVEATS")[0]
    assert [line[4:] for line in listed.splitlines() if line.startswith("  - ")] == \
        [c.name for c in failing.failed]


def test_caveats_follow_the_table_in_full(result):
    table, _, block = terminal.render_table(result).partition("CAVEATS")
    for caveat in result.caveats:
        assert caveat.name in block
        # The wrapped detail loses nothing but the line breaks.
        assert " ".join(caveat.detail.split()) in " ".join(block.split())


@pytest.mark.parametrize("reference, short", [
    ("Theorem 1 / Remark 1", "Thm 1/Rem 1"), ("§III-C (peaking)", "§III-C"),
    ("Assumption 2", "Assum. 2"), ("eq. (16)", "eq. (16)"),
])
def test_short_reference(reference, short):
    assert terminal.short_reference(reference) == short
    assert len(short) <= 11


def test_not_a_terminal_gets_the_full_width():
    class Pipe:
        def isatty(self):
            return False

    assert terminal.table_width(Pipe()) == terminal.WIDTH
