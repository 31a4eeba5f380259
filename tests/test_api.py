"""The public Python API: the names of ``lrctl``, ``Scenario.with_`` and ``replace``.

``with_`` must validate exactly as the loader does: each bad change is also written into
the TOML text of the default scenario and loaded, and both must give the same error.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import lrctl
from lrctl.exceptions import ConfigError
from lrctl.scenario import SHORTCUTS, Plant, dumps, loads

from conftest import edit_toml, run_lrctl

ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- the namespace


def test_every_public_name_resolves_and_is_documented():
    for name in lrctl.__all__:
        value = getattr(lrctl, name)
        if name != "__version__":
            assert value.__doc__ and len(value.__doc__) > 40, name
    assert set(lrctl.__all__) <= set(dir(lrctl))


def test_unknown_names_raise_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        lrctl.simulat  # noqa: B018


def test_version_matches_the_package_metadata():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert lrctl.__version__ == project["version"]


def test_public_names_are_the_modules_objects():
    from lrctl import scenario

    assert lrctl.Scenario is scenario.Scenario
    assert lrctl.load_scenario is scenario.load
    assert lrctl.default_scenario() == scenario.default_scenario()


def test_exceptions_subclass_builtins():
    assert issubclass(lrctl.ConfigError, ValueError) and issubclass(lrctl.ConfigError, lrctl.LrctlError)
    assert issubclass(lrctl.SolverError, RuntimeError)


def test_report_rejects_an_unknown_format():
    with pytest.raises(ConfigError) as err:
        lrctl.report(lrctl.default_scenario(), out="unused", formats=["html", "docx"])
    assert err.value.field == "formats" and "html, pdf" in err.value.detail


#: Every public function of the facade, and the module that defines it.
PUBLIC_FUNCTIONS = {"simulate": "lrctl.simulation", "verify": "lrctl.stability.certificate",
                    "report": "lrctl.reporting", "sweep": "lrctl.sweeping", "load_scenario": "lrctl.scenario",
                    "default_scenario": "lrctl.scenario", "example_path": "lrctl.scenario"}


def test_no_submodule_is_named_like_a_public_name():
    """A submodule ``lrctl.X`` with X in ``__all__`` would replace the public ``lrctl.X`` as soon
    as it is imported (``import lrctl.X`` binds the module as the package's attribute), so
    ``lrctl.X`` would depend on import order."""
    package = Path(lrctl.__file__).parent
    submodules = {p.stem for p in package.glob("*.py")} | {p.parent.name for p in package.glob("*/__init__.py")}
    assert not submodules & set(lrctl.__all__), sorted(submodules & set(lrctl.__all__))


def test_modules_and_public_functions_are_what_they_say_whatever_the_import_order():
    # A fresh interpreter per order: the clash this guards against appears only when the
    # module is imported before (or after) the lazy name is first read.
    check = ("import importlib, inspect, types, lrctl\n"
             f"functions = {PUBLIC_FUNCTIONS!r}\n"
             "for name, module in functions.items():\n"
             "    mod = importlib.import_module(module)\n"
             "    assert isinstance(mod, types.ModuleType), module\n"
             "    assert inspect.isfunction(getattr(lrctl, name)), name\n"
             "    assert getattr(lrctl, name).__module__ == module, (name, getattr(lrctl, name).__module__)\n")
    for first in ("import lrctl.sweeping as m; import lrctl.reporting as r\n"
                  "assert isinstance(m, types.ModuleType) and isinstance(r, types.ModuleType)\n",
                  "import lrctl; lrctl.sweep, lrctl.report\n"
                  "import lrctl.sweeping as m; import lrctl.reporting as r\n"
                  "assert m.sweep is lrctl.sweep and r.report is lrctl.report\n"):
        code = "import types\n" + first + check
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr


def test_report_checks_the_folder_before_any_work(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(ConfigError) as err:
        lrctl.report(lrctl.default_scenario(), out=blocker / "sub", formats=["html"])
    assert err.value.field == "out" and "not a writable folder" in err.value.detail


def test_load_scenario_reads_a_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(dumps(lrctl.default_scenario().with_(name="from-file")))
    assert lrctl.load_scenario(path).name == "from-file"
    assert lrctl.load_scenario(str(path)) == lrctl.load_scenario(path)


# --------------------------------------------------------------------------- with_ and replace


@pytest.fixture(scope="module")
def sc():
    return lrctl.default_scenario()


@pytest.mark.parametrize("shortcut", sorted(SHORTCUTS))
def test_every_shortcut_changes_its_field_and_nothing_else(sc, shortcut):
    path = SHORTCUTS[shortcut]
    section, leaf = path.split(".")
    old = getattr(getattr(sc, section), leaf)
    new = {"eps": 0.004, "poles": (-1.0, -2.0, -3.0), "mode": "state", "t_final": 4.0,
           "settle_time": 0.5, "rtol": 1e-7, "atol": 1e-9, "delta": 0.05, "max_wall_s": 60.0}[shortcut]
    assert new != old
    changed = sc.with_(**{shortcut: new})
    assert getattr(getattr(changed, section), leaf) == new
    assert dataclasses.replace(getattr(changed, section), **{leaf: old}) == getattr(sc, section)
    assert all(getattr(changed, f.name) == getattr(sc, f.name)
               for f in dataclasses.fields(sc) if f.name != section)


def test_nested_changes_keep_the_other_fields(sc):
    changed = sc.with_(plant={"m_Q": 2.0}, observer={"saturation": {"e1": 1.0}})
    assert changed.plant == dataclasses.replace(sc.plant, m_Q=2.0)
    assert changed.observer.saturation == dataclasses.replace(sc.observer.saturation, e1=1.0)
    assert changed.observer.eps == sc.observer.eps and changed.gains == sc.gains


def test_a_section_object_replaces_the_section(sc):
    plant = Plant(m_Q=2.0, m_P=0.5, L=0.8, I_Q=0.04, I_P=0.02, g=9.81)
    assert sc.with_(plant=plant).plant == plant


def test_numpy_values_and_tuples_are_accepted(sc):
    changed = sc.with_(eps=np.float64(0.02), poles=np.array([-1.0, -2.0, -3.0]),
                       certificate={"samples": np.int64(500)})
    assert changed.observer.eps == 0.02 and changed.observer.poles == (-1.0, -2.0, -3.0)
    assert changed.certificate.samples == 500 and type(changed.certificate.samples) is int


def test_replace_takes_dotted_paths_at_any_depth(sc):
    changed = sc.replace(**{"simulation.initial_state.beta": 0.05, "gains.k1": 5.0})
    assert changed.simulation.initial_state.beta == 0.05 and changed.gains.k1 == 5.0
    assert changed == sc.with_(simulation={"initial_state": {"beta": 0.05}}, gains={"k1": 5.0})


def test_the_original_is_unchanged(sc):
    sc.with_(eps=0.5, plant={"m_Q": 3.0})
    assert sc == lrctl.default_scenario()


def test_no_change_is_the_same_scenario(sc):
    assert sc.with_() == sc and sc.replace() == sc


# Each bad change, and the same change written into the scenario file: (with_ keywords,
# TOML section, key, new line).
BAD = [
    ({"eps": -1.0}, "observer", "eps", "eps = -1.0"),
    ({"eps": "0.1"}, "observer", "eps", 'eps = "0.1"'),
    ({"plant": {"m_Q": 0.0}}, "plant", "m_Q", "m_Q = 0.0"),
    ({"plant": {"mQ": 1.0}}, "plant", "m_Q", "mQ = 1.0"),
    ({"gains": {"k2": -4.0}}, "gains", "k2", "k2 = -4.0"),
    ({"poles": [-1.0, 1.0, -1.0]}, "observer", "poles", "poles = [-1.0, 1.0, -1.0]"),
    ({"poles": [-1.0, -1.0]}, "observer", "poles", "poles = [-1.0, -1.0]"),
    ({"mode": "ideal"}, "simulation", "mode", 'mode = "ideal"'),
    ({"settle_time": 20.0}, "simulation", "settle_time", "settle_time = 20.0"),
    ({"delta": 2.0}, "certificate", "delta", "delta = 2.0"),
    ({"certificate": {"samples": 1.5}}, "certificate", "samples", "samples = 1.5"),
    ({"observer": {"saturation": {"e1": -1.0}}}, "observer.saturation", "e1", "e1 = -1.0"),
    ({"simulation": {"initial_state": {"beta": 2.0}}}, "simulation.initial_state", "beta", "beta = 2.0"),
]


@pytest.mark.parametrize(("changes", "section", "key", "line"), BAD, ids=[str(b[0]) for b in BAD])
def test_with_fails_exactly_as_the_loader(sc, shown_text, changes, section, key, line):
    with pytest.raises(ConfigError) as from_file:
        loads(edit_toml(shown_text, section, key, line))
    with pytest.raises(ConfigError) as from_code:
        sc.with_(**changes)
    assert str(from_code.value) == str(from_file.value)
    assert from_code.value.field.count(".") >= 1  # the dotted field, not a bare name


def test_unknown_keyword_names_the_closest_shortcut(sc):
    with pytest.raises(ConfigError) as err:
        sc.with_(epsilon=0.1)
    assert err.value.field == "epsilon" and "did you mean 'eps'?" in err.value.detail


def test_unknown_dotted_path_names_the_closest_key(sc):
    with pytest.raises(ConfigError) as err:
        sc.replace(**{"observr.eps": 0.1})
    assert str(err.value) == "observr: unknown key; did you mean 'observer'?"


@pytest.mark.parametrize("changes", [
    {"eps": 0.1, "observer": {"eps": 0.2}},
    {"observer": {"eps": 0.2}, "eps": 0.1},
])
def test_a_field_given_twice_is_an_error(sc, changes):
    with pytest.raises(ConfigError) as err:
        sc.with_(**changes)
    assert err.value.field == "observer.eps" and "twice" in err.value.detail


def test_a_wrong_type_for_a_section_is_an_error(sc):
    with pytest.raises(ConfigError, match=r"^plant: 3 has the wrong type; expected a table$"):
        sc.with_(plant=3)


# --------------------------------------------------------------------------- the CLI uses with_


def test_cli_error_names_the_option_that_was_given(tmp_path):
    proc = run_lrctl("verify", "analysis/certifiable.toml", "--delta", "3", cwd=ROOT)
    assert proc.returncode == 2
    assert proc.stderr == ("lrctl: error: certificate.delta (--delta): 3.0 is not allowed; "
                           "allowed: 0 < delta < pi/2 rad\n")


def test_cli_report_errors_name_the_options(tmp_path):
    proc = run_lrctl("report", "--format", "html,docx", "--out", tmp_path / "r")
    assert proc.returncode == 2 and proc.stderr.startswith("lrctl: error: --format: ")
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    proc = run_lrctl("report", "--out", blocker / "sub")
    assert proc.returncode == 2 and proc.stderr.startswith("lrctl: error: --out: ")
    assert proc.stderr.count("\n") == 1


def test_every_subpackage_is_installed():
    """``pip install .`` must ship every package under lrctl/ (the console script imports
    the installed copy, not the source tree)."""
    import setuptools

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = set(setuptools.find_packages(where=str(ROOT), **config["packages"]["find"]))
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "lrctl").rglob("__init__.py")}
    assert on_disk == found


@pytest.mark.parametrize("module", ["lrctl", "lrctl.exceptions", "lrctl.scenario", "lrctl.sections",
                                    "lrctl.reporting", "lrctl.cli"])
def test_every_name_in_all_exists(module):
    import importlib

    mod = importlib.import_module(module)
    missing = [name for name in mod.__all__ if not hasattr(mod, name)]
    assert not missing and len(set(mod.__all__)) == len(mod.__all__), missing
