"""The public API's docstrings: numpydoc with an Examples section, and every example runs.

Every module of ``lrctl`` whose source holds an example is run with :mod:`doctest`, from an
empty temporary directory: an example must not depend on the working directory (the shipped
scenario files are reached with ``lrctl.example_path``). They are kept short: the slowest
is one ``verify``, of a shipped scenario, shared with the other tests.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
from pathlib import Path

import pytest

import lrctl

ROOT = Path(__file__).resolve().parents[1]

#: The modules that hold the public names, and the package itself.
PUBLIC_MODULES = ["lrctl", "lrctl.exceptions", "lrctl.scenario", "lrctl.sections", "lrctl.as_built", "lrctl.simulation",
                  "lrctl.stability.certificate", "lrctl.reporting", "lrctl.sweeping"]


def _modules_with_examples() -> list[str]:
    """Every module of the package whose source has a ``>>>`` line (public or not)."""
    package = ROOT / "lrctl"
    found = []
    for path in sorted(package.rglob("*.py")):
        if ">>> " in path.read_text(encoding="utf-8"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return found


MODULES_WITH_EXAMPLES = _modules_with_examples()

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _public_objects():
    for name in lrctl.__all__:
        if name == "__version__":
            continue
        yield name, getattr(lrctl, name)
    yield "Scenario.with_", lrctl.Scenario.with_
    yield "Scenario.replace", lrctl.Scenario.replace


@pytest.mark.parametrize(("name", "obj"), list(_public_objects()), ids=lambda v: v if isinstance(v, str) else "")
def test_public_name_has_numpydoc_with_examples(name, obj):
    function = obj
    doc = inspect.getdoc(function) or ""
    assert "\nExamples\n--------\n" in doc, f"{name}: no Examples section"
    assert ">>> " in doc.split("\nExamples\n--------\n", 1)[1], f"{name}: Examples without a doctest"
    if inspect.isfunction(function):
        assert "\nReturns\n-------\n" in doc, f"{name}: no Returns section"
        if [p for p in inspect.signature(function).parameters if p != "self"]:
            assert "\nParameters\n----------\n" in doc, f"{name}: no Parameters section"


def test_every_public_module_has_examples_and_is_run():
    assert set(PUBLIC_MODULES) <= set(MODULES_WITH_EXAMPLES), set(PUBLIC_MODULES) - set(MODULES_WITH_EXAMPLES)


@pytest.mark.parametrize("module", MODULES_WITH_EXAMPLES)
def test_examples_run(module, monkeypatch, tmp_path, verified):
    monkeypatch.chdir(tmp_path)  # not the repository: no example may rely on the directory
    # An example's ``lrctl.verify(...)`` returns verify's certificate of that scenario as the
    # rest of the suite computes it once per run (conftest.verified): the examples of
    # lrctl.stability.certificate verify the two shipped scenarios, which test_certificate.py
    # verifies too. The printed values are still verify's own, compared as written.
    monkeypatch.setattr(lrctl, "verify", verified)
    mod = importlib.import_module(module)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    tests = [t for t in finder.find(mod, module) if t.examples]
    assert tests, f"{module} has no examples"
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {module} failed (output above)"


def test_the_doctest_run_can_fail(monkeypatch):
    """A wrong expected output is reported as a failure (the runner is not a no-op)."""
    def wrong():
        """
        >>> 1 + 1
        3
        """
    test = doctest.DocTestFinder().find(wrong, "wrong", globs={})[0]
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    runner.run(test, out=lambda text: None)
    assert runner.summarize(verbose=False).failed == 1


def test_no_example_is_skipped():
    """A ``+SKIP`` example is an example nobody checks."""
    for module in MODULES_WITH_EXAMPLES:
        source = Path(importlib.import_module(module).__file__).read_text(encoding="utf-8")
        assert "doctest: +SKIP" not in source, module
