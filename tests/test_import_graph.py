"""The import graph of lrctl flows one way.

Data flows scenario -> model/reference -> control/observer -> closed loop ->
integrator/simulation -> stability -> study (sweeps) -> report -> cli, and so may the imports: a module may
import its own layer or a lower one, never a higher one. Every import is walked with
``ast``, at module level and inside functions alike: a function-level import that reaches
up is an upward edge too (deferring an import hides a cycle, it does not remove it). A
name of the lazy public API (``lrctl.simulate``, ``from lrctl import verify``) counts as an
import of the module it resolves to.

A second rule: no private name (``_name``) is imported from another module.

Every module of the package must be in :data:`LAYERS`; a new module is placed there on
purpose, with the layer its imports allow.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

import lrctl

PACKAGE = Path(lrctl.__file__).resolve().parent

#: Layers from the bottom up. A module is named exactly or by its package (a prefix).
LAYERS = [
    # jit: numba's decorators, applied when something is first compiled
    # operators: the arithmetic ufunc table the number types (jets, duals, intervals) share
    ("base", ["lrctl.exceptions", "lrctl.errors", "lrctl.jit", "lrctl.operators"]),
    ("scenario", ["lrctl.sections", "lrctl.as_built", "lrctl.scenario_data", "lrctl.scenario"]),
    ("model/reference", ["lrctl.model", "lrctl.reference", "lrctl.jets"]),
    ("control/observer", ["lrctl.control", "lrctl.observer"]),
    ("closed loop", ["lrctl.closed_loop", "lrctl.sampled"]),
    # output: the simulation's results (errors, summary, files); plots: its figures.
    ("integrator/simulation", ["lrctl.tableau", "lrctl.integrator", "lrctl.dopri5", "lrctl.radau5", "lrctl.aot",
                               "lrctl.simulation",
                               "lrctl.output", "lrctl.plots"]),
    # intervals (a package; its modules share this layer): the proven constants of the domain
    # (beside the sampled ones of stability.domain)
    # rest_point: the loop's linearization at rest, the empirical eps*'s check beyond t_final
    # held_set: the certificate's Omega in the loop's logged coordinates (empirical, sweeps, report)
    ("stability", ["lrctl.stability", "lrctl.held_set", "lrctl.empirical", "lrctl.rest_point", "lrctl.intervals"]),
    # studies run simulate and verify over many scenarios
    ("study", ["lrctl.study", "lrctl.sweeping"]),
    ("report", ["lrctl.reporting"]),
    ("cli", ["lrctl.cli"]),
]

#: Upward edges that exist today and are being removed, with who removes them and why
#: they are still here. Each is an expected failure (strict: once an edge is gone its
#: entry must go too); any edge not listed fails the suite.
KNOWN_UPWARD: dict[tuple[str, str], str] = {}

#: Private names imported across modules today, with the same rules as KNOWN_UPWARD.
KNOWN_PRIVATE: dict[tuple[str, str], str] = {}


@dataclass(frozen=True)
class Edge:
    source: str
    target: str
    line: int
    in_function: bool
    name: str = ""  # the imported name, for ``from M import name``


def module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def all_modules(package: Path = PACKAGE) -> dict[str, Path]:
    return {module_name(p, package): p for p in sorted(package.rglob("*.py"))}


def layer_of(module: str) -> int | None:
    for index, (_, names) in enumerate(LAYERS):
        if any(module == n or module.startswith(n + ".") for n in names):
            return index
    return None


def _resolve(source: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = source.split(".") if is_package else source.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _target_of_root_name(name: str, modules) -> str:
    """What ``from lrctl import name`` (or ``lrctl.name``) really imports."""
    if f"lrctl.{name}" in modules:
        return f"lrctl.{name}"
    if name in lrctl._LAZY:
        return lrctl._LAZY[name][0]
    return "lrctl.exceptions"  # __version__ and the exceptions: the base layer


def edges_of(source: str, text: str, modules, is_package: bool = False) -> list[Edge]:
    """Every import of an lrctl module in ``text`` (the source of module ``source``)."""
    tree = ast.parse(text)
    in_function = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            in_function.update(id(n) for n in ast.walk(fn) if n is not fn)
    out = []
    imports_root = False
    for node in ast.walk(tree):
        inside = id(node) in in_function
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "lrctl":
                    imports_root = True
                elif alias.name.startswith("lrctl."):
                    out.append(Edge(source, alias.name, node.lineno, inside))
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(source, is_package, node)
            if module != "lrctl" and not module.startswith("lrctl."):
                continue
            for alias in node.names:
                if module == "lrctl":
                    target = _target_of_root_name(alias.name, modules)
                else:
                    target = f"{module}.{alias.name}" if f"{module}.{alias.name}" in modules else module
                out.append(Edge(source, target, node.lineno, inside, alias.name))
    if imports_root:  # ``import lrctl`` then ``lrctl.simulate(...)``
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id == "lrctl"):
                out.append(Edge(source, _target_of_root_name(node.attr, modules), node.lineno,
                                id(node) in in_function))
    return out


def graph() -> list[Edge]:
    modules = all_modules()
    edges = []
    for name, path in modules.items():
        if name == "lrctl":
            continue  # the lazy facade: its names are resolved where they are used
        edges += edges_of(name, path.read_text(encoding="utf-8"), modules, path.name == "__init__.py")
    return edges


def upward(edges) -> list[Edge]:
    return [e for e in edges if layer_of(e.target) is not None and layer_of(e.source) is not None
            and layer_of(e.target) > layer_of(e.source)]


def private(edges) -> list[Edge]:
    return [e for e in edges if e.name.startswith("_") and not e.name.startswith("__")
            and e.target != e.source]


def _describe(e: Edge) -> str:
    where = "inside a function" if e.in_function else "at module level"
    return (f"{e.source} ({LAYERS[layer_of(e.source)][0]}) imports {e.target} "
            f"({LAYERS[layer_of(e.target)][0]}) on line {e.line}, {where}")


# --------------------------------------------------------------------------- the rules


def test_every_module_has_a_layer():
    missing = [m for m in all_modules() if m != "lrctl" and layer_of(m) is None]
    assert not missing, f"place these modules in LAYERS of tests/test_import_graph.py: {missing}"


def test_no_new_upward_import():
    found = {(e.source, e.target): e for e in upward(graph())}
    new = [_describe(e) for key, e in sorted(found.items()) if key not in KNOWN_UPWARD]
    assert not new, "imports against the data flow:\n" + "\n".join(new)


def test_no_new_private_import_across_modules():
    found = {(e.source, f"{e.target}.{e.name}"): e for e in private(graph())}
    new = [f"{s} imports the private {t} (line {e.line})" for (s, t), e in sorted(found.items())
           if (s, t) not in KNOWN_PRIVATE]
    assert not new, "\n".join(new)


def _known():
    for kind, known in (("upward", KNOWN_UPWARD), ("private", KNOWN_PRIVATE)):
        for key, reason in known.items():
            yield pytest.param(kind, key, id=f"{kind}:{key[0]}->{key[1]}",
                               marks=pytest.mark.xfail(strict=True, reason=reason))


if KNOWN_UPWARD or KNOWN_PRIVATE:  # an empty list would be a vacuous test
    @pytest.mark.parametrize(("kind", "edge"), list(_known()))
    def test_known_exception_is_gone(kind, edge):
        edges = graph()
        found = ({(e.source, e.target) for e in upward(edges)} if kind == "upward"
                 else {(e.source, f"{e.target}.{e.name}") for e in private(edges)})
        assert edge not in found


# --------------------------------------------------------------------------- the walker can fail

_FAKE_MODULES = {"lrctl.scenario", "lrctl.simulation", "lrctl.stability", "lrctl.stability.domain",
                 "lrctl.reporting", "lrctl.reporting.build", "lrctl.cli"}


def test_walker_sees_a_function_level_upward_import():
    text = "import numpy\n\ndef f():\n    from .simulation import simulate\n    return simulate\n"
    edges = upward(edges_of("lrctl.scenario", text, _FAKE_MODULES))
    assert [(e.target, e.in_function) for e in edges] == [("lrctl.simulation", True)]


def test_walker_resolves_relative_and_lazy_names():
    text = ("from ..simulation import simulate\nfrom .. import verify, __version__\n"
            "from . import build\nimport lrctl\n\ndef g():\n    return lrctl.report\n")
    edges = edges_of("lrctl.stability.domain", text, _FAKE_MODULES)
    targets = sorted({e.target for e in edges})
    assert targets == ["lrctl.exceptions", "lrctl.reporting", "lrctl.simulation",
                       "lrctl.stability", "lrctl.stability.certificate"]
    assert {e.target for e in upward(edges)} == {"lrctl.reporting"}


def test_walker_sees_private_names():
    edges = edges_of("lrctl.stability.domain", "from .lyapunov import _check_square, solve\n",
                     _FAKE_MODULES)
    assert [e.name for e in private(edges)] == ["_check_square"]


#: The most lines a module of the package may have (one concept a module; split by concept
#: before it grows past this).
MAX_MODULE_LINES = 600


def test_no_module_is_over_the_line_limit():
    lengths = {name: len(path.read_text(encoding="utf-8").splitlines()) for name, path in all_modules().items()}
    assert max(lengths.values()) > MAX_MODULE_LINES / 2  # the walk found the real modules
    assert {name: n for name, n in lengths.items() if n > MAX_MODULE_LINES} == {}
