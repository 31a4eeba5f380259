"""Regression: ``verify --json`` and ``simulate --json`` against stored documents.

The stored documents (``tests/data/regression_*.json``) were written by the CLI before the
issue-8 refactors, so any drift of a number, a key or a message is caught. Numbers are
compared with a relative tolerance (``RTOL``); numbers that are round-off by nature
(Lyapunov residuals) only have to stay round-off; vectors and matrices are compared
relative to their largest entry (an LMI solver's off-diagonal 1e-19 is noise); strings
are compared with their numbers masked (a note that prints ``5.33463e+09`` may print
the last digit differently, the words may not change). Timings, hashes and output paths
are not compared.

When a change of the numbers is deliberate (a better bound, a fixed formula), regenerate
the stored documents from the repository root and commit them with the change that
explains why::

    python3 tests/test_regression_json.py --write

and review ``git diff tests/data``; ``tests/test_api_docs.py`` then names the numbers of
docs/theory.md that must follow.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import sys
from pathlib import Path

import pytest

import lrctl
from lrctl.cli import main

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"

#: (stored file, command-line arguments after ``lrctl``, relative tolerance on numbers).
CASES = {
    "verify_paper": (["verify", "--json"], 1e-6),
    "verify_certifiable": (["verify", "analysis/certifiable.toml", "--json"], 1e-6),
    "simulate_paper": (["simulate", "--json", "--no-plots"], 5e-6),
    "simulate_certifiable": (["simulate", "analysis/certifiable.toml", "--json", "--no-plots"], 5e-6),
}

#: Keys never compared: wall-clock times, content hashes, where files were written, whether
#: a proof was reused from the cache.
VOLATILE = {"timing", "timings", "lmi_seconds", "seconds", "scenario_sha256", "outputs", "sha256",
            "cached"}

#: Leaves that are round-off by nature: both values must stay below ROUNDOFF.
ROUNDOFF_KEYS = re.compile(r"residual")
ROUNDOFF = 1e-10

_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def run_case(name: str, out_dir: Path, verify=None) -> dict:
    """Run the CLI for ``name`` (in this process, from the repository root) and return its
    ``--json`` document without volatile keys. ``verify``: what ``lrctl.verify``, which the
    CLI calls, is meanwhile (the tests pass the run's shared certificates, conftest.verified:
    the other modules verify the same two scenarios; ``--write`` computes them afresh)."""
    args, _ = CASES[name]
    if args[0] == "simulate":
        args = [*args, "--out", str(out_dir / name)]
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out):
        mp.chdir(ROOT)
        if verify is not None:
            mp.setattr(lrctl, "verify", verify)
        code = main(args)
    assert code in (0, 1), code
    return strip_volatile(json.loads(out.getvalue()))


def strip_volatile(doc):
    if isinstance(doc, dict):
        return {k: strip_volatile(v) for k, v in doc.items() if k not in VOLATILE}
    if isinstance(doc, list):
        return [strip_volatile(v) for v in doc]
    return doc


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _numbers(x) -> list | None:
    """The flattened entries of a (nested) list of numbers, or None if it is not one."""
    if _is_number(x):
        return [x]
    if isinstance(x, list) and x:
        flat = []
        for item in x:
            sub = _numbers(item)
            if sub is None:
                return None
            flat += sub
        return flat
    return None


def differences(stored, new, path: str = "", rtol: float = 1e-6) -> list[str]:
    """Every place where ``new`` departs from ``stored``, as readable lines."""
    if isinstance(stored, dict) and isinstance(new, dict):
        out = []
        for key in stored.keys() - new.keys():
            out.append(f"{path}.{key}: missing (stored: {json.dumps(stored[key])[:80]})")
        for key in new.keys() - stored.keys():
            out.append(f"{path}.{key}: new key (value: {json.dumps(new[key])[:80]})")
        for key in stored.keys() & new.keys():
            out += differences(stored[key], new[key], f"{path}.{key}", rtol)
        return out
    if ROUNDOFF_KEYS.search(path.rsplit(".", 1)[-1]) and _is_number(stored) and _is_number(new):
        ok = abs(stored) <= ROUNDOFF and abs(new) <= ROUNDOFF
        return [] if ok else [f"{path}: {new!r} is no longer round-off (stored {stored!r}, limit {ROUNDOFF})"]
    if isinstance(stored, list) and isinstance(new, list):
        a, b = _numbers(stored), _numbers(new)
        if a is not None and b is not None and len(stored) == len(new) and len(a) == len(b):
            if any(isinstance(x, int) != isinstance(y, int) for x, y in zip(a, b)):
                return [f"{path}: number types changed"]
            scale = max(max(abs(x) for x in a), max(abs(y) for y in b))
            bad = [i for i, (x, y) in enumerate(zip(a, b)) if abs(x - y) > rtol * scale]
            return [f"{path}: entry {bad[0]} is {b[bad[0]]!r}, stored {a[bad[0]]!r} "
                    f"(tolerance {rtol:g} x {scale:.3g})"] if bad else []
        if len(stored) != len(new):
            return [f"{path}: {len(new)} entries, stored {len(stored)}"]
        out = []
        for i, (x, y) in enumerate(zip(stored, new)):
            out += differences(x, y, f"{path}[{i}]", rtol)
        return out
    if _is_number(stored) and _is_number(new):
        if isinstance(stored, int) and isinstance(new, int):  # counts: exact
            return [] if stored == new else [f"{path}: {new!r}, stored {stored!r}"]
        close = math.isclose(stored, new, rel_tol=rtol, abs_tol=0.0)
        return [] if close else [f"{path}: {new!r}, stored {stored!r} (rtol {rtol:g})"]
    if isinstance(stored, str) and isinstance(new, str):
        same = _NUMBER.sub("#", stored) == _NUMBER.sub("#", new)
        return [] if same else [f"{path}: {new!r}, stored {stored!r}"]
    if stored != new:  # bool, None, or a changed type
        return [f"{path}: {new!r}, stored {stored!r}"]
    return []


# --------------------------------------------------------------------------- the tests


@pytest.mark.parametrize("name", sorted(CASES))
def test_json_document_unchanged(name, tmp_path, verified):
    stored = json.loads((DATA / f"regression_{name}.json").read_text())
    new = run_case(name, tmp_path, verify=verified)
    diff = differences(stored, new, rtol=CASES[name][1])
    assert not diff, (
        f"{len(diff)} differences from tests/data/regression_{name}.json "
        "(if deliberate: python3 tests/test_regression_json.py --write):\n" + "\n".join(diff[:30]))


# The comparison itself must be able to fail: known drifts are caught, noise is not.


def test_comparison_catches_a_drifted_number():
    assert differences({"c_e": 2861.1}, {"c_e": 2861.1 * (1 + 1e-5)})
    assert not differences({"c_e": 2861.1}, {"c_e": 2861.1 * (1 + 1e-8)})
    assert differences({"n": 1005}, {"n": 1006})


def test_comparison_catches_changed_structure_and_words():
    assert differences({"a": 1.0}, {"a": 1.0, "b": 2.0})
    assert differences({"a": 1.0, "b": 2.0}, {"a": 1.0})
    assert differences({"a": [1.0, 2.0]}, {"a": [1.0, 2.0, 3.0]})
    assert differences({"passed": True}, {"passed": False})
    assert differences({"v": None}, {"v": 0.0})
    assert differences({"note": "diverged after 2 iterations"}, {"note": "converged after 2 iterations"})
    assert not differences({"note": "c_e = 5.33463e+09"}, {"note": "c_e = 5.33464e+09"})


def test_comparison_of_matrices_is_relative_to_their_scale():
    stored = {"P": [[1.0, 1e-19], [1e-19, 2.0]]}
    assert not differences(stored, {"P": [[1.0, -3e-18], [-3e-18, 2.0]]})
    assert differences(stored, {"P": [[1.0, 1e-4], [1e-4, 2.0]]})


def test_roundoff_leaves_must_stay_roundoff():
    assert not differences({"residual": 4e-16}, {"residual": 7e-15})
    assert differences({"residual": 4e-16}, {"residual": 1e-6})


def write_all() -> None:
    """Regenerate every stored document from the current code."""
    import tempfile

    DATA.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in sorted(CASES):
            doc = run_case(name, Path(tmp))
            (DATA / f"regression_{name}.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
            print(f"wrote tests/data/regression_{name}.json", file=sys.stderr)


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python3 tests/test_regression_json.py --write  (regenerates tests/data/regression_*.json)")
    write_all()
