"""Light imports: ``import lrctl`` loads no heavy dependency, and each layer loads only what
it needs (simulating does not pay for the certificate's solver or the report)."""

import subprocess
import sys

import pytest

HEAVY = ("numba", "cvxpy", "control", "matplotlib", "scipy", "weasyprint", "jinja2", "pandas")


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def _top_level(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


def test_import_lrctl_loads_no_heavy_dependency():
    loaded = _top_level(_modules_after("import lrctl"))
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
    # and none of lrctl's own computing modules: the public names are resolved on use
    assert not {m for m in _modules_after("import lrctl") if m.startswith("lrctl.")} - {"lrctl.exceptions"}


def test_the_check_would_see_a_heavy_import():
    """The test above must be able to fail: resolving a public name loads its module
    (``lrctl.verify`` loads scipy; ``lrctl.simulate`` no longer loads numba, see lrctl.aot)."""
    loaded = _top_level(_modules_after("import lrctl; lrctl.verify"))
    assert "scipy" in loaded


@pytest.mark.parametrize("name", ["load_scenario", "default_scenario", "Scenario", "ConfigError", "__version__"])
def test_scenario_names_stay_light(name):
    loaded = _top_level(_modules_after(f"import lrctl; lrctl.{name}"))
    assert not loaded & set(HEAVY), (name, sorted(loaded & set(HEAVY)))


def test_simulation_does_not_import_cvxpy_control_or_matplotlib():
    loaded = _top_level(_modules_after("import lrctl.simulation, lrctl.output, lrctl.cli"))
    for heavy in ("cvxpy", "control", "matplotlib", "weasyprint", "jinja2"):
        assert heavy not in loaded, heavy


def test_stability_modules_import_cvxpy_lazily():
    loaded = _top_level(_modules_after("import lrctl.stability.certificate"))
    assert "cvxpy" not in loaded


def test_report_package_is_light_until_a_report_is_built():
    loaded = _top_level(_modules_after("import lrctl; lrctl.report"))
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_lyapunov_solution_imports_python_control_only_with_slycot():
    """Without slycot python-control's lyap is SciPy's, and its import (with matplotlib)
    cost verify about 1 s: lyapunov_solution does not import it then."""
    from lrctl.stability.lyapunov import slycot_installed

    loaded = _top_level(_modules_after(
        "import numpy as np; from lrctl.stability.lyapunov import lyapunov_solution; "
        "lyapunov_solution(-np.eye(2), name='A')"))
    assert ("control" in loaded) == slycot_installed()
    assert "matplotlib" not in loaded or slycot_installed()


def test_the_initial_errors_of_verify_import_no_numba():
    """verify reads the reference and the disturbances at t = 0 from Python: the kernels
    compiled ahead of time answer, and numba (0.6-0.9 s with its cache) is not imported."""
    loaded = _top_level(_modules_after(
        "import lrctl.simulation; lrctl.simulation.KERNELS.ready(); "
        "from lrctl.scenario import default_scenario; "
        "from lrctl.stability.plant_eps import initial_errors; initial_errors(default_scenario())"))
    assert "numba" not in loaded
