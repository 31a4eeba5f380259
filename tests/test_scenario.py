"""Scenario files: round trips, the embedded default, and every class of bad input.

Bad inputs are checked twice: ``lrctl.scenario.loads``/``load`` must raise ConfigError
naming the offending field, and the CLI must turn the same file into exit code 2 with one
line on stderr and no traceback. Every bad file is derived from the text that
``lrctl scenario show`` prints, with one edit.
"""

from __future__ import annotations

import cmath
import json
import math
import dataclasses
import re

import numpy as np
import pytest

from lrctl.exceptions import ConfigError
from lrctl.scenario import Scenario, default_scenario, dumps, load, loads

from conftest import edit_toml, run_lrctl


# --------------------------------------------------------------------------- round trips


def test_default_round_trip(default_sc):
    text = dumps(default_sc)
    again = loads(text)
    assert again == default_sc
    assert dumps(again) == text  # the canonical text is a fixed point


def _modified(sc: Scenario) -> Scenario:
    return sc.replace(**{
        "name": "modified",
        "description": 'quotes " and a back\\slash, a\nnewline, a\ttab, unicode: ε → ☃',
        "plant.m_Q": 2.25,
        "plant.L": 0.7,
        "plant.g": 9.80665,
        "gains.k3": 64.0,
        "observer.eps": 1.0 / 3.0,  # needs every digit of its repr to round-trip
        "observer.poles": [-1.0, -2.5, -0.75],
        "observer.platform_force": "commanded",
        "observer.saturation.sigma_q": 7.5,
        "reference.start": [0.1, -0.2, 0.05],
        "reference.zero_derivatives": 5,
        "reference.segments": [
            {"target": [1.0, 0.5, 0.3], "duration": 2.5},
            {"target": [-1.0, 0.0, -0.3], "duration": 4.0},
            {"target": [0.0, 0.0, 0.0], "duration": 1e-3},
        ],
        "disturbance.x": [
            {"amplitude": 0.5, "omega": 2.0, "phase": 0.25, "offset": 0.1},
            {"amplitude": -0.2, "omega": 7.0, "phase": 0.0, "offset": -0.05},
        ],
        "disturbance.beta": [],
        "simulation.mode": "state",
        "simulation.t_final": 6.5,
        "simulation.settle_time": 0.0,
        "simulation.rtol": 1e-9,
        "simulation.initial_state.q1": [0.01, -0.02, 0.03],
        "simulation.initial_state.beta": -0.4,
        "simulation.initial_estimate.sigma_q": [1.0, -2.0, 3.0],
        "certificate.delta": 0.05,
        "certificate.samples": 1234,
        "certificate.eps_grid": [0.001, 0.1],
    })


def test_modified_round_trip(default_sc):
    sc = _modified(default_sc)
    assert sc != default_sc
    assert sc.observer.eps == 1.0 / 3.0
    assert len(sc.reference.segments) == 3 and sc.disturbance.beta == ()
    again = loads(dumps(sc))
    assert again == sc
    assert again.digest() == sc.digest() != default_sc.digest()


@pytest.mark.parametrize("char", ["\r", "\x7f"])
def test_round_trip_control_characters_in_strings(default_sc, char):
    """A description with a control character is valid TOML when escaped ("\\r" etc.), so
    it can be loaded; dumps must write it back escaped. (BUG: dumps writes it raw.)"""
    escaped = {"\r": "\\r", "\x7f": "\\u007f"}[char]
    text = edit_toml(dumps(default_sc), "", "description", f'description = "a{escaped}b"')
    sc = loads(text)
    assert sc.description == f"a{char}b"
    assert loads(dumps(sc)) == sc


def test_scenario_show_loads_back_equal(shown_text):
    assert loads(shown_text) == default_scenario()


def test_scenario_show_of_a_file_loads_back_equal(default_sc, tmp_path):
    sc = _modified(default_sc)
    path = tmp_path / "modified.toml"
    path.write_text(dumps(sc), encoding="utf-8")
    proc = run_lrctl("scenario", "show", path)
    assert proc.returncode == 0, proc.stderr
    assert loads(proc.stdout) == sc == load(path)


def test_default_scenario_is_analysis_section_6(default_sc):
    """Known answer: the numbers of docs/theory.md §8 (and the paper's §V reference)."""
    sc = default_sc
    p = sc.plant
    assert (p.m_Q, p.m_P, p.L, p.I_Q, p.I_P, p.g) == (1.5, 0.3, 1.0, 0.03, 0.01, 9.81)
    g = sc.gains
    assert (g.k1, g.k2, g.k3, g.k4) == (4.0, 4.0, 100.0, 20.0)
    assert sc.observer.eps == 0.01 and sc.observer.poles == (-1.0, -1.0, -1.0)
    assert sc.certificate.delta == 0.1
    ref = sc.reference
    assert ref.start == (0.0, 0.0, 0.0)
    assert [(s.target, s.duration) for s in ref.segments] == [((1.0, 1.0, 1.0), 5.0), ((0.0, 0.0, 0.0), 5.0)]
    # sigma_q = (sin 2t, sin 3t, sin t), sigma_beta = sin 4t
    for channel, omega in (("x", 2.0), ("y", 3.0), ("alpha", 1.0), ("beta", 4.0)):
        (term,) = getattr(sc.disturbance, channel)
        assert (term.amplitude, term.omega, term.phase, term.offset) == (1.0, omega, 0.0, 0.0)
    ini = sc.simulation.initial_state
    assert ini.q1 == (0.0, 0.0, 0.0) and ini.q1_dot == (0.0, 0.0, 0.0) and ini.beta == 0.0 and ini.beta_dot == 0.0
    assert not np.any(sc.simulation.initial_estimate.as_array())
    assert sc.simulation.t_final == 10.0 and sc.simulation.mode == "ehgo"


def test_replace_validates_and_rejects_unknown_paths(default_sc):
    with pytest.raises(ConfigError) as err:
        default_sc.replace(**{"observer.eps": -1.0})
    assert err.value.field == "observer.eps"
    with pytest.raises(ConfigError) as err:
        default_sc.replace(**{"observer.epsilon": 0.1})
    assert "observer.epsilon" in str(err.value)
    assert default_sc.replace(**{"observer.eps": 0.005}).observer.eps == 0.005
    assert default_sc.observer.eps == 0.01  # frozen: the original is unchanged


# --------------------------------------------------------------------------- bad inputs

PI_2 = repr(math.pi / 2)

#: (id, section, key, replacement line or None to delete, expected field, expected text)
BAD_EDITS = [
    # unknown keys, with the closest valid key suggested
    ("unknown-key", "observer", "eps", "epss = 0.01", "observer.epss", "did you mean 'eps'"),
    ("unknown-key-plant", "plant", "m_Q", "mQ = 1.5", "plant.mQ", "did you mean 'm_Q'"),
    ("unknown-key-top", "", "name", 'nme = "paper"', "nme", "did you mean 'name'"),
    ("unknown-key-segment", "reference", "segments",
     "segments = [{ target = [1.0, 1.0, 1.0], duraton = 5.0 }]",
     "reference.segments[0].duraton", "did you mean 'duration'"),
    # wrong types
    ("wrong-type-string", "observer", "eps", 'eps = "small"', "observer.eps", "wrong type"),
    ("wrong-type-bool", "plant", "m_Q", "m_Q = true", "plant.m_Q", "wrong type"),
    ("wrong-type-scalar-for-list", "observer", "poles", "poles = -1.0", "observer.poles", "wrong type"),
    ("wrong-type-float-for-int", "reference", "zero_derivatives", "zero_derivatives = 4.5",
     "reference.zero_derivatives", "wrong type"),
    ("wrong-length", "reference", "start", "start = [0.0, 0.0]", "reference.start", "2 entries"),
    ("wrong-type-name", "", "name", "name = 3", "name", "wrong type"),
    # missing keys (no defaults are filled in)
    ("missing-key", "gains", "k4", None, "gains.k4", "missing key"),
    ("missing-key-nested", "simulation.initial_state", "beta", None, "simulation.initial_state.beta", "missing key"),
    ("missing-key-plant", "plant", "m_P", None, "plant.m_P", "missing key"),
    # physical parameters <= 0
    *[(f"nonpositive-{k}-{v}", "plant", k, f"{k} = {v}", f"plant.{k}", "> 0")
      for k in ("m_Q", "m_P", "L", "I_Q", "I_P") for v in ("0.0", "-1.0")],
    ("g-zero", "plant", "g", "g = 0.0", "plant.g", "> 0"),
    ("g-negative", "plant", "g", "g = -9.81", "plant.g", "> 0"),
    ("g-nan", "plant", "g", "g = nan", "plant.g", "> 0"),
    ("eps-zero", "observer", "eps", "eps = 0.0", "observer.eps", "> 0"),
    ("eps-negative", "observer", "eps", "eps = -0.01", "observer.eps", "> 0"),
    ("eps-inf", "observer", "eps", "eps = inf", "observer.eps", "> 0"),
    # observer poles with Re >= 0
    ("pole-zero", "observer", "poles", "poles = [-1.0, 0.0, -1.0]", "observer.poles", "Re >= 0"),
    ("pole-positive", "observer", "poles", "poles = [-1.0, -1.0, 0.5]", "observer.poles", "Re >= 0"),
    # delta outside (0, pi/2)
    ("delta-zero", "certificate", "delta", "delta = 0.0", "certificate.delta", "pi/2"),
    ("delta-negative", "certificate", "delta", "delta = -0.1", "certificate.delta", "pi/2"),
    ("delta-pi-2", "certificate", "delta", f"delta = {PI_2}", "certificate.delta", "pi/2"),
    ("delta-large", "certificate", "delta", "delta = 2.0", "certificate.delta", "pi/2"),
]

#: (id, gains edits, expected field, coefficients (kp, kd) of s^2 + kd s + kp)
BAD_GAINS = [
    ("k2-negative", {"k2": -1.0}, "gains.k1/k2", (4.0, -1.0)),
    ("k1-zero", {"k1": 0.0}, "gains.k1/k2", (0.0, 4.0)),
    ("k2-zero", {"k2": 0.0}, "gains.k1/k2", (4.0, 0.0)),
    ("k1-negative", {"k1": -4.0}, "gains.k1/k2", (-4.0, 4.0)),
    ("k3-negative", {"k3": -100.0}, "gains.k3/k4", (-100.0, 20.0)),
    ("k4-zero", {"k4": 0.0}, "gains.k3/k4", (100.0, 0.0)),
]


def _bad_gains_text(text, edits):
    for key, value in edits.items():
        text = edit_toml(text, "gains", key, f"{key} = {value!r}")
    return text


@pytest.mark.parametrize("case", BAD_EDITS, ids=[c[0] for c in BAD_EDITS])
def test_bad_field_names_the_field(shown_text, case):
    _, section, key, new, field, expected = case
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, section, key, new))
    assert err.value.field == field
    message = str(err.value)
    assert message.startswith(field + ":")
    assert expected in message
    assert "\n" not in message


_COMPLEX = re.compile(r"([-+]?\d[\d.e+-]*?)([-+]\d[\d.e+-]*)j")


@pytest.mark.parametrize("case", BAD_GAINS, ids=[c[0] for c in BAD_GAINS])
def test_non_hurwitz_gains_print_the_eigenvalues(shown_text, case):
    _, edits, field, (kp, kd) = case
    with pytest.raises(ConfigError) as err:
        loads(_bad_gains_text(shown_text, edits))
    assert err.value.field == field
    printed = [complex(float(re_), float(im)) for re_, im in _COMPLEX.findall(err.value.detail)]
    # Independent: the eigenvalues of [[0, 1], [-kp, -kd]] (A_e has each one three times).
    expected = np.linalg.eigvals(np.array([[0.0, 1.0], [-kp, -kd]]))
    assert len(printed) == 2, err.value.detail
    for lam in expected:
        assert min(abs(lam - z) for z in printed) <= 1e-3 * max(1.0, abs(lam)), (lam, printed)
    assert any(z.real >= 0 for z in printed)


def test_hurwitz_gains_are_accepted(shown_text):
    """The boundary on the good side: the smallest tested positive gains are Hurwitz and accepted
    (below 1e-3 the Lyapunov solve of the certificate is ill-conditioned: scipy warns)."""
    sc = loads(_bad_gains_text(shown_text, {"k1": 1e-3, "k2": 1e-3, "k3": 1e-3, "k4": 1e-3}))
    A = sc.gains.platform_matrix()
    assert np.all(np.linalg.eigvals(A).real < 0)
    assert np.all(np.linalg.eigvals(sc.gains.carrier_matrix()).real < 0)


@pytest.mark.parametrize("bad", ["[plant", "[plant]\nm_Q = 1.5\nm_Q = 2.0\n", "name = \n", "x = [1, 2"])
def test_malformed_toml(bad):
    with pytest.raises(ConfigError) as err:
        loads(bad, source="bad.toml")
    assert "malformed TOML" in str(err.value) and "bad.toml" in str(err.value)


def test_unreadable_files(tmp_path):
    missing = tmp_path / "missing.toml"
    with pytest.raises(ConfigError) as err:
        load(missing)
    assert str(missing) in str(err.value) and "cannot read" in str(err.value)
    with pytest.raises(ConfigError) as err:
        load(tmp_path)  # a directory
    assert "cannot read" in str(err.value)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(ConfigError) as err:
        load(binary)
    assert str(binary) in str(err.value)


# --------------------------------------------------------------------------- through the CLI

#: One representative per class of bad input: (id, edit or None, expected text on stderr).
CLI_CASES = [
    ("unknown-key", ("observer", "eps", "epss = 0.01"), "observer.epss: unknown key; did you mean 'eps'"),
    ("wrong-type", ("observer", "eps", 'eps = "small"'), "observer.eps"),
    ("missing-key", ("gains", "k4", None), "gains.k4: missing key"),
    ("mass", ("plant", "m_P", "m_P = 0.0"), "plant.m_P"),
    ("inertia", ("plant", "I_Q", "I_Q = -0.03"), "plant.I_Q"),
    ("rod", ("plant", "L", "L = 0.0"), "plant.L"),
    ("gravity", ("plant", "g", "g = -9.81"), "plant.g"),
    ("eps", ("observer", "eps", "eps = 0.0"), "observer.eps"),
    ("A_e", ("gains", "k2", "k2 = -1.0"), "gains.k1/k2"),
    ("A_beta", ("gains", "k3", "k3 = -100.0"), "gains.k3/k4"),
    ("pole", ("observer", "poles", "poles = [-1.0, 0.0, -1.0]"), "observer.poles"),
    ("delta", ("certificate", "delta", "delta = 1.6"), "certificate.delta"),
    ("malformed", "[plant\n", "malformed TOML"),
    ("unreadable-missing", "MISSING", "cannot read scenario file"),
    ("unreadable-binary", b"\xff\xfe\x00", "cannot read scenario file"),
]


@pytest.mark.parametrize("case", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_scenario_exits_2_with_one_line(shown_text, tmp_path, case):
    _, edit, expected = case
    path = tmp_path / "bad.toml"
    if isinstance(edit, tuple):
        path.write_text(edit_toml(shown_text, *edit), encoding="utf-8")
    elif isinstance(edit, bytes):
        path.write_bytes(edit)
    elif edit != "MISSING":
        path.write_text(edit, encoding="utf-8")
    out = tmp_path / "out"
    proc = run_lrctl("simulate", path, "--no-plots", "--out", out)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert expected in lines[0]
    assert proc.stdout == ""
    assert not out.exists()


def test_cli_bad_override_exits_2(tmp_path):
    proc = run_lrctl("simulate", "--eps", "-1", "--no-plots", "--out", tmp_path / "out")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "observer.eps" in proc.stderr and "--eps" in proc.stderr


def test_cli_scenario_show_bad_file_exits_2(shown_text, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(edit_toml(shown_text, "plant", "m_Q", "mQ = 1.5"), encoding="utf-8")
    proc = run_lrctl("scenario", "show", path)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "did you mean 'm_Q'" in proc.stderr


def test_analysis_copy_of_the_default_scenario_is_the_embedded_one():
    """analysis/paper.toml and the package's embedded copy must not drift apart."""
    from pathlib import Path

    from lrctl.scenario import default_scenario, load

    repo = Path(__file__).resolve().parent.parent
    assert load(repo / "analysis" / "paper.toml") == default_scenario()


def test_every_shipped_scenario_is_its_analysis_file_byte_for_byte():
    """lrctl.example_path(name) is the package's copy of analysis/<name>.toml (the doctests
    use it so that they run from any directory); the two must not drift apart."""
    from pathlib import Path

    from lrctl.scenario import EXAMPLES, example_path

    repo = Path(__file__).resolve().parent.parent
    for name in EXAMPLES:
        assert example_path(name).read_bytes() == (repo / "analysis" / f"{name}.toml").read_bytes(), name
    with pytest.raises(ConfigError, match="allowed: paper, certifiable"):
        example_path("analysis/paper")


# --------------------------------------------------------------------------- hostile inputs (issue 12)

HUGE = "9" * 400


@pytest.mark.parametrize("section, key, field", [
    ("plant", "m_Q", "plant.m_Q"), ("observer", "eps", "observer.eps"),
    ("simulation", "t_final", "simulation.t_final"), ("certificate", "samples", "certificate.samples"),
    ("certificate", "seed", "certificate.seed"), ("reference", "zero_derivatives", "reference.zero_derivatives"),
])
def test_huge_integer_is_a_config_error(shown_text, section, key, field):
    """Issue 12 item 1: a 400-digit integer gave an OverflowError traceback in _convert."""
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, section, key, f"{key} = {HUGE}"))
    assert err.value.field == field
    message = str(err.value)
    assert "\n" not in message and len(message) < 300 and HUGE not in message


def test_huge_integer_through_the_cli(shown_text, tmp_path):
    path = tmp_path / "huge.toml"
    path.write_text(edit_toml(shown_text, "plant", "m_Q", f"m_Q = {HUGE}"), encoding="utf-8")
    for command in (["scenario", "show"], ["verify"], ["simulate", "--no-plots", "--out", tmp_path / "o"]):
        proc = run_lrctl(*command, path)
        assert proc.returncode == 2, (command, proc.stderr)
        assert proc.stderr.count("\n") == 1 and "plant.m_Q" in proc.stderr, proc.stderr


def test_integer_beyond_pythons_digit_limit(shown_text):
    """tomllib raises a plain ValueError beyond 4300 digits."""
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, "plant", "m_Q", "m_Q = " + "1" * 5000))
    assert "malformed TOML" in str(err.value) and len(str(err.value)) < 400


@pytest.mark.parametrize("opening, closing", [("[", "]"), ("{a=", "}")])
def test_deep_nesting_is_rejected_before_parsing(opening, closing):
    """Issue 12 item 2: ~500 nested arrays or inline tables gave a RecursionError (exit 1)."""
    text = "x = " + opening * 500 + "1" + closing * 500 + "\n"
    with pytest.raises(ConfigError) as err:
        loads(text, source="deep.toml")
    assert "nested more than 32" in str(err.value) and "deep.toml" in str(err.value)


def test_nesting_scanner_ignores_brackets_in_strings_and_comments(default_sc):
    from lrctl.scenario import _nesting_depth

    assert _nesting_depth('a = "[[[[" # [[[[\nb = \'{{{{\'\nc = """\n[[[[\n"""\n', 32) == 0
    assert _nesting_depth("a = [[1], [2]]", 32) == 2
    assert loads(dumps(default_sc)) == default_sc  # the real file is well within the cap


def test_deep_nesting_through_the_cli(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 600 + "]" * 600 + "\n", encoding="utf-8")
    proc = run_lrctl("scenario", "show", path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_large_file_is_rejected_at_once_naming_the_cap(tmp_path):
    """A 50 MB file is refused after reading one byte past the cap, in well under a second."""
    import time

    from lrctl.scenario import MAX_FILE_BYTES

    path = tmp_path / "big.toml"
    with open(path, "wb") as fh:
        fh.truncate(50_000_000)
    start = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        load(path)
    assert time.perf_counter() - start < 1.0
    assert str(MAX_FILE_BYTES) in str(err.value) and "larger than" in str(err.value)
    with pytest.raises(ConfigError) as err:
        loads("#" * (MAX_FILE_BYTES + 1))
    assert str(MAX_FILE_BYTES) in str(err.value)


def test_utf8_bom_is_accepted(shown_text, default_sc, tmp_path):
    """Issue 12 item 15: a UTF-8 BOM was rejected as malformed TOML."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + shown_text.encode("utf-8"))
    assert load(path) == default_sc
    proc = run_lrctl("scenario", "show", path)
    assert proc.returncode == 0 and loads(proc.stdout) == default_sc


@pytest.mark.parametrize("name", ["bad\nname", "a\x1b[31mred", "tab\there", "bidi\u202eevil"])
def test_control_characters_in_the_name_are_rejected(shown_text, name):
    text = edit_toml(shown_text, "", "name", f"name = {json.dumps(name)}")
    with pytest.raises(ConfigError) as err:
        loads(text)
    assert err.value.field == "name" and "control character" in str(err.value)
    assert "\n" not in str(err.value) and "\x1b" not in str(err.value)


def test_key_with_a_newline_gives_a_one_line_message(shown_text, tmp_path):
    """Issue 12 item 8: a key "bad\\nkey" or a path with a newline gave a 2-line message."""
    text = shown_text.replace("[plant]\n", '[plant]\n"bad\\nkey" = 1\n', 1)
    with pytest.raises(ConfigError) as err:
        loads(text)
    assert "\n" not in str(err.value) and "bad\\nkey" in str(err.value)
    path = tmp_path / "bad\nname.toml"
    path.write_text(text, encoding="utf-8")
    proc = run_lrctl("scenario", "show", path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    missing = run_lrctl("scenario", "show", tmp_path / "no\nsuch.toml")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1, missing.stderr


def test_million_entry_list_gives_a_short_message(shown_text, tmp_path):
    """Issue 12 item 8: a million-entry poles list gave a 6 MB message."""
    poles = "poles = [" + ", ".join(["-1.0"] * 100_000) + "]"
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, "observer", "poles", poles))
    assert err.value.field == "observer.poles"
    assert len(str(err.value)) < 300 and "100000 entries" in str(err.value)


@pytest.mark.parametrize("section, key, value, unit", [
    ("plant", "m_Q", '"1.5"', "[kg]"), ("observer", "eps", "[0.01]", "[s]"),
    ("reference", "start", '["a", 0.0, 0.0]', "[m, m, rad]"), ("simulation", "t_final", "true", "[s]"),
    ("gains", "k1", "{ a = 1 }", "[1/s^2]"),
])
def test_type_errors_name_the_unit(shown_text, section, key, value, unit):
    """Issue 12 item 10: m_Q = "1.5" said "expected a number" without kg."""
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, section, key, f"{key} = {value}"))
    assert "wrong type" in str(err.value) and unit in str(err.value), str(err.value)


@pytest.mark.parametrize("r", [1, 2, 3])
def test_zero_derivatives_below_4_is_rejected(shown_text, r):
    """Issue 12 item 15: the controller differentiates q^d four times."""
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, "reference", "zero_derivatives", f"zero_derivatives = {r}"))
    assert err.value.field == "reference.zero_derivatives" and "4..8" in str(err.value)


@pytest.mark.parametrize("key, value, expected", [
    ("seed", "-1", "0..4294967295"), ("seed", str(2**32), "0..4294967295"),
    ("samples", str(10**12), "100..1000000"), ("samples", "99", "100..1000000"),
    ("eps_grid", "[" + ", ".join(["0.01"] * 65) + "]", "1 to 64"), ("eps_grid", "[1e-9]", "1e-05 <= eps <= 10 s"),
])
def test_certificate_bounds(shown_text, key, value, expected):
    """Issue 12 item 4: a negative seed gave a ValueError traceback, samples = 1e12 a
    MemoryError (373 GiB)."""
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, "certificate", key, f"{key} = {value}"))
    assert err.value.field == f"certificate.{key}" and expected in str(err.value), str(err.value)


#: Issue 12 item 4 (and 6): magnitudes where the numerics broke, each now a config error
#: naming the field and the tested range.
OUT_OF_RANGE = [
    ("plant", "m_Q", "1e300", "plant.m_Q", "0.001 <= |m_Q| <= 1000 kg"),
    ("gains", "k3", "1e12", "gains.k3", "0.001 <= |k3| <= 1e+06 1/s^2"),
    ("gains", "k4", "2e13", "gains.k4", "0.001 <= |k4| <= 1e+06 1/s"),
    ("gains", "k2", "4e9", "gains.k2", "|k2| <= 1e+06"),
    ("observer", "poles", "[-1e200, -1e200, -1e200]", "observer.poles", "0.01 <= |poles| <= 100 1/s"),
    ("observer", "eps", "1e-10", "observer.eps", "1e-05 <= |eps| <= 10 s"),
    ("disturbance", "alpha", "[{ amplitude = 0.0, omega = 1.0, phase = 0.0, offset = 1e11 }]",
     "disturbance.alpha[0].offset", "|offset| <= 10000"),
    ("disturbance", "x", "[{ amplitude = 1e12, omega = 2.0, phase = 0.0, offset = 0.0 }]",
     "disturbance.x[0].amplitude", "|amplitude| <= 10000"),
]


@pytest.mark.parametrize("case", OUT_OF_RANGE, ids=[c[1] + "=" + c[2][:12] for c in OUT_OF_RANGE])
def test_magnitudes_outside_the_tested_range(shown_text, case):
    section, key, value, field, expected = case
    with pytest.raises(ConfigError) as err:
        loads(edit_toml(shown_text, section, key, f"{key} = {value}"))
    assert err.value.field == field and expected in str(err.value), str(err.value)
    assert "tested" in str(err.value)


#: Both ends of the tested ranges: verify must finish with an answer (pass or fail),
#: without an exception or a numerical warning. This is what "tested" means in the
#: messages above.
RANGE_EDGES = [
    {"gains.k1": 1e6, "gains.k2": 1e6, "gains.k3": 1e6, "gains.k4": 1e6},
    {"gains.k1": 1e-3, "gains.k2": 1e-3, "gains.k3": 1e-3, "gains.k4": 1e-3},
    {"plant.m_Q": 1e3, "plant.m_P": 1e3}, {"plant.m_Q": 1e-3, "plant.m_P": 1e-3},
    {"plant.I_Q": 1e3, "plant.I_P": 1e3}, {"plant.I_Q": 1e-6, "plant.I_P": 1e-6},
    {"plant.L": 1e2}, {"plant.L": 1e-2}, {"plant.g": 1e2}, {"plant.g": 0.1},
    {"observer.eps": 1e-5}, {"observer.eps": 10.0},
    {"observer.poles": [-100.0, -100.0, -100.0]}, {"observer.poles": [-0.01, -0.01, -0.01]},
]


@pytest.mark.parametrize("edit", RANGE_EDGES, ids=[",".join(f"{k}={v}" for k, v in e.items())[:40] for e in RANGE_EDGES])
def test_verify_answers_at_the_ends_of_the_tested_ranges(default_sc, edit):
    import warnings

    from lrctl.stability.certificate import verify

    sc = default_sc.replace(**{"certificate.samples": 2000, **edit})
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        doc = verify(sc, empirical=False).to_json()
    assert isinstance(doc["passed"], bool)
    # The joint SDP is optional: where the solver finds no point (k = 1e-3 and 1e6) the
    # certificate says so in a caveat instead of raising.
    said = any(c["name"] == "joint (e, beta~) certificate not available" for c in doc["caveats"])
    assert said == (doc["joint"] is None)


def test_output_sample_cap_names_the_fields_and_the_numbers(default_sc, tmp_path):
    """Issue 12 item 3: --t-final 1e9 tried to allocate 3.6 TiB, output_dt = 1e-9 the same,
    and t_final = 1e300 with output_dt = 1e-10 gave an OverflowError."""
    from lrctl.scenario import MAX_OUTPUT_SAMPLES

    for changes in ({"simulation.output_dt": 1e-9},
                    {"simulation.t_final": 1e300, "simulation.output_dt": 1e-10}):
        with pytest.raises(ConfigError) as err:
            default_sc.replace(**changes)
        assert err.value.field == "simulation.output_dt"
        assert str(MAX_OUTPUT_SAMPLES) in str(err.value) and "output samples" in str(err.value)
    with pytest.raises(ConfigError) as err:
        default_sc.replace(**{"simulation.output_dt": 1e-9})
    assert "1e+10 output samples" in str(err.value) and "output_dt >= 1e-05 s" in str(err.value)
    proc = run_lrctl("simulate", "--t-final", "1e9", "--out", tmp_path / "o")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "simulation.output_dt" in proc.stderr and "--t-final" in proc.stderr
    assert "5e+11 output samples" in proc.stderr and "t_final <= 2e+03 s" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_new_simulation_fields_are_in_every_shipped_scenario():
    """analysis/paper.toml, analysis/certifiable.toml and the embedded default all carry the
    tolerance and budget fields (the loader fills nothing in)."""
    from pathlib import Path

    repo = Path(__file__).resolve().parent.parent
    for path in (repo / "analysis" / "paper.toml", repo / "analysis" / "certifiable.toml"):
        sim = load(path).simulation
        assert (sim.position_tolerance, sim.angle_tolerance, sim.max_wall_s) == (0.1, 0.1, 300.0)


# --------------------------------------------------------------------------- changes by path


def test_replace_sets_one_element_of_a_list_by_index(default_sc):
    """``[i]`` paths (as study axes write them) change one element and keep the rest, the
    same scenario as giving the whole list."""
    sc = default_sc.replace(**{"observer.poles[1]": -2.0, "disturbance.x[0].phase": 0.25,
                               "simulation.initial_state.q1[2]": 0.1})
    assert sc.observer.poles == (-1.0, -2.0, -1.0)
    assert sc.disturbance.x[0].phase == 0.25 and sc.disturbance.x[0].omega == default_sc.disturbance.x[0].omega
    assert sc.simulation.initial_state.q1 == (*default_sc.simulation.initial_state.q1[:2], 0.1)
    assert sc == default_sc.with_(poles=(-1.0, -2.0, -1.0)).replace(
        **{"disturbance.x": [dataclasses.replace(default_sc.disturbance.x[0], phase=0.25)],
           "simulation.initial_state.q1": (*default_sc.simulation.initial_state.q1[:2], 0.1)})


def test_replace_by_index_validates_like_the_loader(default_sc, shown_text):
    with pytest.raises(ConfigError) as by_index:
        default_sc.replace(**{"observer.poles[0]": 1.0})
    with pytest.raises(ConfigError) as by_file:
        loads(edit_toml(shown_text, "observer", "poles", "poles = [1.0, -1.0, -1.0]"))
    assert str(by_index.value) == str(by_file.value)
    with pytest.raises(ConfigError, match=r"^observer\.poles\[3\]: index 3 is out of range; allowed: 0 to 2"):
        default_sc.replace(**{"observer.poles[3]": -1.0})
    with pytest.raises(ConfigError, match=r"^observer\.eps\[0\]: is indexed, but observer\.eps is not a list"):
        default_sc.replace(**{"observer.eps[0]": 0.1})
    with pytest.raises(ConfigError, match=r"^observer\.poles: is given twice"):
        default_sc.replace(**{"observer.poles": [-1.0, -1.0, -1.0], "observer.poles[0]": -2.0})
