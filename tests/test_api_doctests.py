"""The public API's docstrings: numpydoc with an Examples section, and every example runs.

The examples are run with :mod:`doctest` from the repository root (some load
``analysis/*.toml``). They are kept short: the slowest is one ``verify`` (a few seconds).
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
PUBLIC_MODULES = ["lrctl", "lrctl.exceptions", "lrctl.scenario", "lrctl.sections", "lrctl.simulation",
                  "lrctl.stability.certificate", "lrctl.report", "lrctl.sweep"]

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
    function = obj.report if obj is lrctl.report else obj
    doc = inspect.getdoc(function) or ""
    assert "\nExamples\n--------\n" in doc, f"{name}: no Examples section"
    assert ">>> " in doc.split("\nExamples\n--------\n", 1)[1], f"{name}: Examples without a doctest"
    if inspect.isfunction(function):
        assert "\nReturns\n-------\n" in doc, f"{name}: no Returns section"
        if [p for p in inspect.signature(function).parameters if p != "self"]:
            assert "\nParameters\n----------\n" in doc, f"{name}: no Parameters section"


@pytest.mark.parametrize("module", PUBLIC_MODULES)
def test_examples_run(module, monkeypatch):
    monkeypatch.chdir(ROOT)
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
    for module in PUBLIC_MODULES:
        source = Path(importlib.import_module(module).__file__).read_text(encoding="utf-8")
        assert "doctest: +SKIP" not in source, module
