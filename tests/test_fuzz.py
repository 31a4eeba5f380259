"""Fuzzing the scenario loader and the simulator through the command line (issue 12).

Hypothesis mutates one to three numeric fields of the default scenario (every number of
the file is a candidate, list entries and the tables of lists included): scaled by 10^k
for k in -12..12, sign flipped, set to 0, NaN, +-inf, a 400-digit integer, or swapped for
another type (string, boolean, list, table, integer or float). Each mutated file goes
through click's ``CliRunner`` into ``lrctl scenario show`` and a short ``lrctl simulate``;
any exit code other than 0, 1 or 2, any traceback, a multi-line error, or a run longer
than its budget fails the test.

Examples: ``scenario show`` 300 and ``simulate`` 15 by default (well under a minute here);
``LRCTL_FUZZ_EXAMPLES=N`` runs N of each with a random seed (the default run is
derandomized, so CI is reproducible).
"""

from __future__ import annotations

import math
import os
import time
import tomllib

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from lrctl.cli import cli
from lrctl.scenario import default_text, loads

EXAMPLES = int(os.environ.get("LRCTL_FUZZ_EXAMPLES", "0"))
SHOW_EXAMPLES = EXAMPLES or 300
SIMULATE_EXAMPLES = EXAMPLES or 15
#: The wall-clock budget given to every fuzzed run (--timeout), and what a run may take
#: beyond it (start-up, logging the samples, writing the files, a loaded machine).
BUDGET_S = 5.0
SLACK_S = 30.0


def _base() -> dict:
    """The default scenario, shortened so that a simulation is cheap."""
    data = tomllib.loads(default_text())
    data["simulation"].update(t_final=0.6, settle_time=0.2, output_dt=0.004)
    return data


def _numeric_paths(node, prefix=()) -> list[tuple]:
    """Paths (keys and list indices) of every number in ``node``."""
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _numeric_paths(v, (*prefix, k))]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _numeric_paths(v, (*prefix, i))]
    if isinstance(node, (int, float)) and not isinstance(node, bool):
        return [prefix]
    return []


BASE = _base()
PATHS = _numeric_paths(BASE)
HUGE = 10**400


def _get(data, path):
    for key in path:
        data = data[key]
    return data


def _set(data, path, value):
    for key in path[:-1]:
        data = data[key]
    data[path[-1]] = value


def _scaled(value, k: int):
    if isinstance(value, float):
        return value * 10.0**k
    return value * 10**k if k >= 0 else value // 10 ** (-k)  # exact, even for huge integers


def _as_other_number(value):
    if isinstance(value, float):
        return int(value) if math.isfinite(value) else 1
    return float(value) + 0.5 if abs(value) < 2**1000 else math.inf


def _mutate(value, how: str, k: int):
    """One mutation of the number ``value``."""
    if how == "scale":
        return _scaled(value, k)
    return {
        "negate": lambda: -value,
        "zero": lambda: 0,
        "nan": lambda: math.nan,
        "inf": lambda: math.inf,
        "-inf": lambda: -math.inf,
        "huge": lambda: HUGE,
        "-huge": lambda: -HUGE,
        "string": lambda: str(value),
        "bool": lambda: True,
        "list": lambda: [value],
        "table": lambda: {"value": value},
        "swap-number": lambda: _as_other_number(value),
    }[how]()


MUTATIONS = ["scale"] * 6 + ["negate", "zero", "nan", "inf", "-inf", "huge", "-huge", "string", "bool",
                             "list", "table", "swap-number"]

mutation = st.tuples(st.sampled_from(PATHS), st.sampled_from(MUTATIONS), st.integers(-12, 12))
scenarios = st.lists(mutation, min_size=1, max_size=3)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # nan, inf and -inf are TOML
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"


def _dump(data: dict, name: str = "") -> str:
    """TOML text of ``data``: sub-tables as [headers], everything in lists inline."""
    lines = [f"[{name}]"] if name else []
    lines += [f"{k} = {_toml(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(_dump(v, f"{name}.{k}" if name else k))
    return "\n".join(lines) + "\n"


def _mutated(changes) -> tuple[str, list]:
    import copy

    data = copy.deepcopy(BASE)
    applied = []
    for path, how, k in changes:
        try:
            old = _get(data, path)
        except (KeyError, IndexError, TypeError):  # an earlier mutation replaced a parent
            continue
        if isinstance(old, (int, float)) and not isinstance(old, bool):
            _set(data, path, _mutate(old, how, k))
            applied.append((".".join(map(str, path)), how, k))
    return _dump(data), applied


def _settings(examples: int):
    return settings(max_examples=examples, deadline=None, database=None, derandomize=not EXAMPLES,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _check(result, applied):
    event(f"exit {result.exit_code}")
    where = f"mutations {applied}"
    assert result.exit_code in (0, 1, 2), (where, result.exit_code, result.output, result.exception)
    assert result.exception is None or isinstance(result.exception, SystemExit), (where, result.exception)
    stderr = result.stderr
    assert "Traceback" not in stderr and "Traceback" not in result.stdout, (where, stderr[-2000:])
    if result.exit_code == 2:
        assert stderr.count("\n") == 1 and stderr.startswith("lrctl"), (where, stderr)


def test_the_base_scenario_is_valid():
    loads(_dump(BASE))
    assert len(PATHS) > 60  # every number of the file, the lists' entries included


@_settings(SHOW_EXAMPLES)
@given(changes=scenarios)
def test_fuzz_scenario_show(tmp_path_factory, changes):
    text, applied = _mutated(changes)
    path = tmp_path_factory.mktemp("show") / "fuzz.toml"
    path.write_text(text, encoding="utf-8")
    result = CliRunner().invoke(cli, ["scenario", "show", str(path)], prog_name="lrctl")
    _check(result, applied)
    if result.exit_code == 0:
        # What show prints loads back to the scenario the file gave.
        assert loads(result.stdout) == loads(text), applied


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """Run the base scenario once in every mode, so that numba's compilation (or loading
    its cache) is not counted against the first fuzzed run's budget."""
    folder = tmp_path_factory.mktemp("warm")
    path = folder / "base.toml"
    path.write_text(_dump(BASE), encoding="utf-8")
    for mode in ("ehgo", "state", "nominal"):
        result = CliRunner().invoke(cli, ["simulate", str(path), "--mode", mode, "--no-plots",
                                          "--out", str(folder / mode)], prog_name="lrctl")
        assert result.exit_code == 0, result.stderr


@_settings(SIMULATE_EXAMPLES)
@given(changes=scenarios)
def test_fuzz_simulate(tmp_path_factory, compiled, changes):
    text, applied = _mutated(changes)
    folder = tmp_path_factory.mktemp("sim")
    path = folder / "fuzz.toml"
    path.write_text(text, encoding="utf-8")
    start = time.monotonic()
    result = CliRunner().invoke(cli, ["simulate", str(path), "--no-plots", "--json", "--timeout", str(BUDGET_S),
                                      "--out", str(folder / "out")], prog_name="lrctl")
    elapsed = time.monotonic() - start
    _check(result, applied)
    assert elapsed < BUDGET_S + SLACK_S, (applied, elapsed)
    if result.exit_code in (0, 1) and result.stdout:
        import json

        doc = json.loads(result.stdout)
        event(f"status {doc['status']}")
        assert doc["status"] in ("ok", "not tracking", "diverged", "budget"), doc["status"]
        assert (doc["status"] in ("ok", "not tracking")) == (folder / "out" / "summary.json").exists()
