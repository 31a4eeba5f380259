"""docs/theory.md stays true to the code, and the repository stands alone.

- Every module, test file, test function and Python name that docs/theory.md points at
  exists, so the page cannot silently rot when code moves.
- Nothing in the repository points at design notes that are not part of it.
"""

from __future__ import annotations

import importlib
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
THEORY = ROOT / "docs" / "theory.md"

FORBIDDEN = ("analysis.md", "../shared", "/work/shared")


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True)
        names = out.stdout.split()
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*")
                 if p.is_file() and not any(part.startswith(".") for part in p.relative_to(ROOT).parts)]
    return [ROOT / n for n in names if (ROOT / n).is_file()]


def test_nothing_points_outside_the_repository():
    offenders = []
    for path in _tracked_files():
        if path.resolve() == Path(__file__).resolve():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        offenders += [f"{path.relative_to(ROOT)}: {word}" for word in FORBIDDEN if word in text]
    assert not offenders, offenders


@pytest.fixture(scope="module")
def theory():
    return THEORY.read_text(encoding="utf-8")


def _code_spans(text: str) -> list[str]:
    return re.findall(r"`([^`\n]+)`", text)


def _test_sources() -> dict[str, str]:
    return {p.name: p.read_text(encoding="utf-8") for p in (ROOT / "tests").glob("test_*.py")}


def test_every_file_it_names_exists(theory):
    missing = []
    for span in _code_spans(theory):
        for token in span.split():
            token = token.split("::")[0].strip(",")
            if token.endswith("/"):
                found = any((base / token).is_dir() for base in (ROOT, ROOT / "lrctl"))
            elif token.endswith((".py", ".toml")):
                found = any((base / token).is_file() for base in (ROOT, ROOT / "lrctl", ROOT / "tests"))
            else:
                continue
            if not found:
                missing.append(token)
    assert not missing, f"docs/theory.md names files that do not exist: {sorted(set(missing))}"


def test_every_test_it_names_exists(theory):
    sources = _test_sources()
    everything = "\n".join(sources.values())
    missing = []
    for span in _code_spans(theory):
        for token in span.split():
            file, _, name = token.partition("::")
            if not name:
                file, name = "", file
            if not name.startswith("test_") or name.endswith(".py"):
                continue
            file = Path(file).name
            pattern = re.escape(name.rstrip("*")) + (r"\w*" if name.endswith("*") else r"\b")
            haystack = sources.get(file, "") if file else everything
            if not re.search(rf"def {pattern}\(", haystack):
                missing.append(token)
    assert not missing, f"docs/theory.md names tests that do not exist: {missing}"


def test_every_python_name_it_names_exists(theory):
    missing = []
    for span in _code_spans(theory):
        match = re.fullmatch(r"(lrctl(?:\.\w+)+)", span.strip())
        if not match:
            continue
        parts = match.group(1).split(".")
        for cut in range(len(parts), 0, -1):  # the longest importable prefix, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:cut]))
            except ImportError:
                continue
            try:
                for attr in parts[cut:]:
                    obj = getattr(obj, attr)
            except AttributeError:
                missing.append(span)
            break
        else:
            missing.append(span)
    assert not missing, missing


def test_the_checks_above_can_fail(tmp_path, monkeypatch):
    """A made-up pointer is caught by each check."""
    fake = "`stability/nowhere.py` `test_model.py::test_no_such_test` `lrctl.model.no_such_name`"
    with pytest.raises(AssertionError):
        test_every_file_it_names_exists(fake)
    with pytest.raises(AssertionError):
        test_every_test_it_names_exists(fake)
    with pytest.raises(AssertionError):
        test_every_python_name_it_names_exists(fake)


def test_readme_and_cli_help_point_at_the_theory():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/theory.md" in readme
    from lrctl.cli import cli

    assert "docs/theory.md" in (cli.help or "")


def _quick_start_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", section)


def test_quick_start_is_two_commands_in_a_virtual_environment():
    commands = _quick_start_commands()
    assert len(commands) == 2, commands
    for command in commands:
        # A stock Debian/Ubuntu python3 refuses `pip install` outside a venv
        # (externally-managed-environment).
        assert command.startswith("python3 -m venv .venv && . .venv/bin/activate && "), command
    assert commands[0].endswith("&& lrctl report")
    assert commands[1].endswith("&& python3 -m pytest")


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    lines = [ln.strip() for ln in ci.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert lines[-1] == _quick_start_commands()[1]
    assert ci.startswith("#!/usr/bin/env bash")  # `.` (source) needs a POSIX shell; bash it is


# --------------------------------------------------------------------------- the numbers

_SUPERSCRIPT = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")

#: Numbers docs/theory.md quotes, and where the stored regression documents
#: (tests/data/regression_*.json, the output of `verify --json` / `simulate --json`) hold
#: them. When a change moves a number on purpose and the documents are regenerated, this
#: test says which sentence of the theory page to update.
QUOTED = [
    # the paper's construction (``paper`` in verify --json)
    ("c_β̃ | 2.52·10⁻⁴", "verify_paper", "paper.c_beta"),
    ("ℓ, first iterate (e = 0) | 219", "verify_paper", "paper.lipschitz_e_beta.first_iterate"),
    ("c_e, first iterate | 2.86·10³", "verify_paper", "paper.fixed_point.history.0.c_e_out"),
    ("c_e = 5.3·10⁹ after two iterations", "verify_paper", "paper.fixed_point.history.1.c_e_out"),
    ("δ_max | 7.4·10⁻⁴ rad", "verify_paper", "paper.delta_max"),
    ("analytic / sampled | 3.0·10⁵", "verify_paper", "paper.lipschitz_e_beta.analytic"),
    ("/ 1.95·10⁴", "verify_paper", "paper.lipschitz_e_beta.sampled"),
    ("0 < d < 8.6·10⁻¹²", "verify_paper", "paper.lemma1.d_range.1"),
    ("rate 8·10⁻¹³", "verify_paper", "paper.lemma1.rate"),
    ("V_β̃(0) = 1.8·10⁻⁴", "verify_paper", "paper.initial_levels.V_beta"),
    ("c_e = 7.4·10⁵", "verify_paper", "sharpened.c_e"),
    ("δ_max = 2.3·10⁻⁴", "verify_paper", "sharpened.delta_max"),
    ("| {0.1404", "verify_paper", "lyapunov.P_e.lambda_min"),
    ("{0.1404, 1.1409}", "verify_paper", "lyapunov.P_e.lambda_max"),
    ("construction's δ_max = 8.2·10⁻⁴", "verify_certifiable", "paper.delta_max"),
    ("c_e = 0.0164", "verify_certifiable", "paper.c_e"),
    ("ℓ = 210", "verify_certifiable", "paper.lipschitz_e_beta.analytic"),
    ("against 12.8 sampled", "verify_certifiable", "paper.lipschitz_e_beta.sampled"),
    ("Khalil 1.1·10⁻⁴", "verify_certifiable", "paper.eps_star.khalil"),
    ("LMI 7.8·10⁻³", "verify_certifiable", "paper.eps_star.lmi"),
    # the tight construction (the certificate; the top level of verify --json)
    ("ℓ = 21.5", "verify_paper", "lipschitz_e_beta.analytic"),
    ("against 16.4 sampled", "verify_paper", "lipschitz_e_beta.sampled"),
    ("c_e = 4.64", "verify_paper", "c_e"),
    ("c_β̃ = 2.62·10⁻²", "verify_paper", "c_beta"),
    ("δ_max = 0.168", "verify_paper", "delta_max"),
    ("LMI ε\\* = 1.00·10⁻²", "verify_paper", "eps_star.lmi"),
    ("comparison system up to 1.005·10⁻²", "verify_paper", "eps_star.lmi"),
    ("δ_max = 0.183", "verify_certifiable", "delta_max"),
    ("Khalil 2.6·10⁻⁴", "verify_certifiable", "eps_star.khalil"),
    ("LMI 1.41·10⁻¹", "verify_certifiable", "eps_star.lmi"),
    ("block-diagonal 8.8·10⁻²", "verify_certifiable", "lmi.extension.a"),
    ("max |x − x^d| = 0.0082 m", "simulate_paper", "errors.x.max_after_settle"),
]


def _quoted_number(snippet: str) -> tuple[float, int]:
    """The last number of ``snippet`` (``2.52·10⁻⁴`` or ``0.0164``) and its significant digits."""
    text = snippet.translate(_SUPERSCRIPT)
    match = list(re.finditer(r"(\d+(?:\.\d+)?)(?:·10(-?\d+))?", text))[-1]
    mantissa, exponent = match.group(1), match.group(2)
    digits = len(mantissa.replace(".", "").lstrip("0"))
    return float(mantissa) * 10.0 ** int(exponent or 0), max(digits, 1)


def _lookup(doc, path: str):
    for key in path.split("."):
        doc = doc[int(key)] if isinstance(doc, list) else doc[key]
    return doc


@pytest.mark.parametrize(("snippet", "document", "path"), QUOTED, ids=[q[0] for q in QUOTED])
def test_quoted_numbers_match_the_stored_documents(theory, snippet, document, path):
    import json
    import math

    assert snippet in theory, f"docs/theory.md no longer says {snippet!r}"
    stored = _lookup(json.loads((ROOT / "tests" / "data" / f"regression_{document}.json").read_text()), path)
    quoted, digits = _quoted_number(snippet)
    rounded = float(f"{stored:.{digits}g}")
    assert math.isclose(quoted, rounded, rel_tol=1e-9), (
        f"docs/theory.md quotes {snippet!r}, the stored {document} document has {path} = {stored!r}")


def test_quoted_number_parser():
    assert _quoted_number("c_β̃ | 2.52·10⁻⁴") == (2.52e-4, 3)
    assert _quoted_number("ℓ = 210") == (210.0, 3)
    assert _quoted_number("max = 0.0082 m") == (0.0082, 2)
    assert _quoted_number("rate 8·10⁻¹³") == (8e-13, 1)
