"""Light imports: simulating must not pay for the certificate's solver or the report."""

import subprocess
import sys


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_simulation_does_not_import_cvxpy_control_or_matplotlib():
    loaded = _modules_after("import lrctl.simulation, lrctl.output, lrctl.cli")
    for heavy in ("cvxpy", "control", "matplotlib", "weasyprint", "jinja2"):
        assert heavy not in loaded, heavy


def test_stability_modules_import_cvxpy_lazily():
    loaded = _modules_after("import lrctl.stability.certificate")
    assert "cvxpy" not in loaded
