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

#: Generated from the code by ``lrctl report`` (its template is checked like any file).
GENERATED = ("reports/",)
FORBIDDEN = ("analysis.md", "../shared", "/work/shared")


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True)
        names = out.stdout.split()
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*")
                 if p.is_file() and not any(part.startswith(".") for part in p.relative_to(ROOT).parts)]
    return [ROOT / n for n in names if not n.startswith(GENERATED) and (ROOT / n).is_file()]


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
