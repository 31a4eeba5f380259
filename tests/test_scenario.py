"""Scenario files: round trips, the embedded default, and every class of bad input.

Bad inputs are checked twice: ``lrctl.scenario.loads``/``load`` must raise ConfigError
naming the offending field, and the CLI must turn the same file into exit code 2 with one
line on stderr and no traceback. Every bad file is derived from the text that
``lrctl scenario show`` prints, with one edit.
"""

from __future__ import annotations

import cmath
import math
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
    """Known answer: the numbers of analysis.md §6 (and the paper's §V reference)."""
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
    """The boundary on the good side: small positive gains are Hurwitz and accepted."""
    sc = loads(_bad_gains_text(shown_text, {"k1": 1e-6, "k2": 1e-6, "k3": 1e-6, "k4": 1e-6}))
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
