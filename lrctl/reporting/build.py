"""``lrctl report``: gather the numbers, render one HTML file, print it to PDF, write both.

The numbers are never re-derived here. The certificate is the typed
:class:`~lrctl.stability.certificate.Certificate` of :func:`lrctl.stability.certificate.verify`
(read by attribute, here and in the template, so a renamed field fails loudly; its
:meth:`~lrctl.stability.certificate.Certificate.to_json` is what ``lrctl verify --json``
prints), the runs come from :func:`lrctl.simulation.simulate` and their errors from
:func:`lrctl.output.tracking_errors`; this module only arranges them.

:func:`build_report` is two stages, so that nothing is written before everything is ready:

1. :func:`gather` computes (verify, the ehgo and nominal runs, the carrier designs side by
   side (:mod:`lrctl.reporting.carrier`), the eps sweep);
2. :func:`write_report` draws the figures and renders the Jinja2 template
   (:func:`render_html`: autoescaping on, only our own SVG marked safe), prints that HTML
   with WeasyPrint (:func:`render_pdf`, imported lazily), and only then writes the files,
   each atomically.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import platform
import re
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from types import SimpleNamespace
from typing import Callable

import numpy as np

from .. import __version__
from ..exceptions import ConfigError
from ..output import atomic_write_bytes, atomic_write_text, json_clean, tracking_errors
from ..scenario import Scenario, dumps, field_table
from ..simulation import Simulation, simulate
from ..stability.certificate import Certificate, verify
from .carrier import FIGURE_ID as CARRIER_FIGURE
from .carrier import CarrierComparison, carrier_figure, compare, runs_needed
from .study import FIGURE_IDS as STUDY_FIGURES
from .study import StudyData, gather_study
from .study import context as study_context
from .study import figures as study_figures
from .presentation import caveat_title, fmt, fmt_pole, present_checks, si_unit, typeset

FORMATS = ("html", "pdf")
#: Packages whose versions the reproducibility section lists (the SDP solvers included).
VERSIONED = ("numpy", "scipy", "cvxpy", "clarabel", "scs", "control", "numba", "matplotlib",
             "jinja2", "weasyprint")
#: Instants of the system sketch, as fractions of the run.
SKETCH_FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: The values the report also prints in full, exactly as ``lrctl verify --json`` does: the
#: document's key, and the attribute of :class:`Certificate` it holds (a test checks that
#: each pair agrees).
EXACT_VALUES = (
    ("c_e", lambda c: c.omega.c_e),
    ("c_beta", lambda c: c.omega.c_beta),
    ("eps_star.khalil", lambda c: c.eps_star.khalil),
    ("eps_star.lmi", lambda c: c.eps_star.lmi),
    ("eps_star.empirical", lambda c: c.eps_star.empirical),
    ("eps", lambda c: c.eps),
    ("delta", lambda c: c.delta),
    ("delta_max", lambda c: c.omega.delta_max.value),
    ("lipschitz_e_beta.analytic", lambda c: c.omega.lipschitz),
    ("lipschitz_e_beta.sampled", lambda c: c.domain.evaluation.lipschitz),
    ("fixed_point_converged", lambda c: c.omega.fixed_point.converged),
    ("passed", lambda c: c.passed),
)
DISTURBANCE_CHANNELS = (("x", "σ<sub>x</sub>", "m/s^2"), ("y", "σ<sub>y</sub>", "m/s^2"),
                        ("alpha", "σ<sub>α</sub>", "rad/s^2"), ("beta", "σ<sub>β</sub>", "rad/s^2"))
#: The figures in the order they appear, numbered from 1.
FIGURE_ORDER = ("fig-bracket", "fig-reference", "fig-tracking-ehgo", "fig-tracking-nominal",
                "fig-estimation", "fig-lyapunov", "fig-sketch", "fig-eps-sweep", "fig-poles", CARRIER_FIGURE,
                *STUDY_FIGURES)
#: Numbered sections: (id, title), for the headings and the table of contents.
SECTIONS = (("summary", "Summary"), ("scenario", "Scenario"), ("model", "Model"),
            ("certificate", "Certificate"), ("figures", "Figures"),
            ("carrier", "The carrier observer: the paper’s design and the command filter"),
            ("errata", "Errata of the paper and how lrctl handles them"),
            ("reproducibility", "Reproducibility"))
#: The groups of the parameter table, by concern: (title, dotted prefixes).
PARAMETER_GROUPS = (
    ("Scenario", ("name", "description")),
    ("Plant", ("plant.",)),
    ("Controller gains", ("gains.",)),
    ("Observer", ("observer.",)),
    ("Observer: saturation levels of the estimates", ("observer.saturation.",)),
    ("Reference trajectory", ("reference.",)),
    ("Disturbances", ("disturbance.",)),
    ("Simulation", ("simulation.",)),
    ("Simulation: initial state", ("simulation.initial_state.",)),
    ("Simulation: initial estimate", ("simulation.initial_estimate.",)),
    ("Certificate", ("certificate.",)),
    ("The loop as built", ("implementation.", "measurement.", "actuators.")),
    ("The real plant, where it differs from the model", ("true_plant.",)),
)
#: What the report calls each source of a value.
SOURCES = {"paper": "paper (§V)", "toolbox": "toolbox's choice", "scenario": "this scenario"}


@dataclasses.dataclass(frozen=True)
class ReportData:
    """Everything the report shows, computed once.

    Attributes
    ----------
    scenario : Scenario
    certificate : Certificate
        What :func:`lrctl.verify` returned (its ``to_json()`` is ``lrctl verify --json``).
    ehgo, nominal : Simulation
        The runs at the scenario's eps: output feedback, and feedback linearization on the
        true states without disturbance estimate.
    sweep : list of dict or None
        One row per eps of ``certificate.eps_grid`` (ascending): ``eps``, ``ok``,
        ``message`` and ``errors`` (channel -> post-settle max; None when it diverged).
        None without ``--empirical``.
    fit : dict or None
        Least-squares slope of ``log`` post-settle max |x error| against ``log eps``.
    command_line : str
    carrier : CarrierComparison
        The carrier designs side by side (:func:`lrctl.reporting.carrier.compare`).
    study : StudyData or None
        The sweep of ``--study SPEC``, shown in its own section.
    """

    scenario: Scenario
    certificate: Certificate
    ehgo: Simulation
    nominal: Simulation
    sweep: list | None
    fit: dict | None
    command_line: str
    carrier: CarrierComparison
    study: StudyData | None = None  # lrctl report --study SPEC (lrctl/reporting/study.py)


# --------------------------------------------------------------------------- gathering


def gather(scenario: Scenario, *, empirical: bool = True, command_line: str = "",
           tick: Callable[[], None] | None = None) -> ReportData:
    """Run verify, the ehgo and nominal simulations and (with ``empirical``) the eps sweep.

    ``tick()`` is called once per unit of work: each simulation (those of the carrier
    designs too), and verify (plus once per empirical run of verify).
    """
    tick = tick or (lambda: None)
    certificate = verify(scenario, empirical=empirical, progress=lambda *_: tick())
    tick()
    ehgo = simulate(scenario, mode="ehgo")
    tick()
    nominal = simulate(scenario, mode="nominal")
    tick()
    carrier = compare(scenario, certificate, tick=tick, known=(ehgo,))
    sweep = eps_sweep(certificate) if empirical else None
    return ReportData(scenario=scenario, certificate=certificate, ehgo=ehgo, nominal=nominal,
                      sweep=sweep, fit=fit_slope(sweep) if sweep else None,
                      command_line=command_line, carrier=carrier)


def work_units(scenario: Scenario, empirical: bool) -> int:
    """How many times :func:`gather` ticks (the computing part of the progress bar)."""
    return 3 + runs_needed(scenario) + (len(scenario.certificate.eps_grid) if empirical else 0)


def eps_sweep(certificate: Certificate) -> list[dict]:
    """The eps sweep, ascending, from verify's empirical runs (no simulation of its own)."""
    return [{"eps": r.eps, "ok": r.status == "ok", "message": r.message, "errors": r.errors}
            for r in sorted(certificate.empirical.runs, key=lambda r: r.eps)]


def fit_slope(sweep: list[dict]) -> dict | None:
    """Slope of ``log`` post-settle max |x error| against ``log eps`` on the small-eps half.

    Theorem 1 predicts an O(eps) error as eps -> 0, so the fit uses the smaller half of the
    runs that stayed finite (at least two); None when there are fewer than two.
    """
    ok = [r for r in sweep if r["ok"] and r["errors"]["x"] > 0]
    used = ok[: max(2, math.ceil(len(ok) / 2))]
    if len(used) < 2:
        return None
    eps = np.array([r["eps"] for r in used])
    err = np.array([r["errors"]["x"] for r in used])
    slope, intercept = np.polyfit(np.log(eps), np.log(err), 1)
    return {"slope": float(slope), "intercept": float(intercept), "eps": eps.tolist()}


# --------------------------------------------------------------------------- rendering


def scenario_value(value) -> str:
    """A scenario input as written: numbers to 6 significant digits, lists in parentheses."""
    if isinstance(value, str):
        return value
    if isinstance(value, (tuple, list)):
        return "(" + ", ".join(scenario_value(v) for v in value) + ")"
    return fmt(value, digits=6)


def breakable(text: str):
    """``text`` escaped, with a line-break opportunity after every ``/`` (a long path in a
    command line wraps between folders, never inside a name)."""
    from markupsafe import Markup, escape

    return Markup(str(escape(text)).replace("/", "/<wbr>"))


def exact(value) -> str:
    """``value`` exactly as ``lrctl verify --json`` prints it (a non-finite number as null)."""
    return json.dumps(json_clean(value))


def versions() -> dict[str, str]:
    """Installed versions of lrctl, Python and :data:`VERSIONED` (read from metadata)."""
    out = {"lrctl": __version__, "python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


#: Longest file-name stem [characters]; file systems allow 255 bytes, the suffix needs a few.
STEM_LIMIT = 200


def report_stem(name: str) -> str:
    """The file name (without suffix) for the scenario ``name``: the whole name, escaped.

    ASCII letters, digits, ``-``, ``_`` and ``.`` (except a leading one) are kept; every
    other character is percent-encoded as its UTF-8 bytes (``%`` itself too), so distinct
    names give distinct files (``paper.v2`` is not ``paper``, ``a b`` is not ``a_b``). A
    stem longer than :data:`STEM_LIMIT` is cut and ends in a hash of the whole name.
    """
    stem = "".join(c if re.fullmatch(r"[A-Za-z0-9_.-]", c) else "".join(f"%{b:02X}" for b in c.encode())
                   for c in name)
    if stem.startswith("."):
        stem = "%2E" + stem[1:]
    if len(stem) > STEM_LIMIT:
        stem = f"{stem[:STEM_LIMIT - 17]}-{hashlib.sha256(name.encode()).hexdigest()[:16]}"
    return stem


def _environment():
    from jinja2 import Environment, PackageLoader, StrictUndefined

    env = Environment(loader=PackageLoader("lrctl.reporting", "templates"), autoescape=True,
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["fmt"] = fmt
    env.filters["pole"] = fmt_pole
    env.filters["typeset"] = typeset
    env.filters["unit"] = si_unit
    env.filters["breakable"] = breakable
    env.filters["exact"] = exact
    env.filters["scenario_value"] = scenario_value
    return env


def figures(data: ReportData) -> dict:
    """Every figure of the report as inline SVG markup, keyed by its HTML id."""
    from markupsafe import Markup

    from ..plots import estimation_figure, tracking_figure
    from . import figures as fg

    cert, sc = data.certificate, data.scenario
    t_final = data.ehgo.t[-1]
    runs = cert.empirical.runs if cert.empirical else None
    drawn = {
        "fig-bracket": fg.bracket_figure(cert.eps_star, sc.observer.eps, sc.certificate.eps_grid, runs),
        "fig-reference": fg.reference_figure(data.ehgo),
        "fig-tracking-ehgo": tracking_figure(data.ehgo, title=""),
        "fig-tracking-nominal": tracking_figure(data.nominal, title=""),
        "fig-estimation": estimation_figure(data.ehgo, title=""),
        "fig-lyapunov": fg.omega_figure({"ehgo": data.ehgo, "nominal": data.nominal}, cert.held),
        "fig-poles": fg.poles_figure(sc, sc.certificate.eps_grid),
        "fig-sketch": fg.sketch_figure(data.ehgo, [f * t_final for f in SKETCH_FRACTIONS]),
    }
    if data.sweep is not None:
        drawn["fig-eps-sweep"] = fg.eps_sweep_figure(data.sweep, data.fit, cert.eps_star, sc.observer.eps)
    drawn[CARRIER_FIGURE] = carrier_figure(data.carrier)
    if data.study is not None:
        drawn.update(study_figures(data.study, cert))
    # Our own SVG, from matplotlib: the only markup the template does not escape.
    return {key: Markup(fg.inline_svg(fig, key)) for key, fig in drawn.items()}


def figure_numbers(drawn) -> dict[str, int]:
    """``{figure id: number}`` for the figures that are drawn, in :data:`FIGURE_ORDER`."""
    return {key: i for i, key in enumerate((k for k in FIGURE_ORDER if k in drawn), start=1)}


def parameter_groups(sc: Scenario) -> list[dict]:
    """The scenario's leaves grouped by concern, each with its unit, meaning and source.

    The source of a leaf is "paper" when the scenario declares the field as the paper's
    (§V) and the value is the one of the default scenario; "toolbox" when the field is the
    toolbox's choice and the value is the default's; "scenario" when the value differs from
    the default (then it is neither the paper's nor the toolbox's default).
    """
    from ..scenario import default_scenario

    defaults = {path: value for path, value, *_ in field_table(default_scenario())}
    groups = [{"title": title, "prefixes": prefixes, "rows": []} for title, prefixes in PARAMETER_GROUPS]
    for path, value, unit, doc, toolbox in field_table(sc):
        declared = "toolbox" if toolbox else "paper"
        source = declared if path in defaults and defaults[path] == value else "scenario"
        # The group of the longest prefix: observer.saturation.e1 is a saturation level.
        prefix, group = max(((p, g) for g in groups for p in g["prefixes"]
                             if path == p or path.startswith(p)), key=lambda pg: len(pg[0]))
        group["rows"].append({"path": path, "leaf": path[len(prefix):] if prefix.endswith(".") else path,
                              "value": value, "unit": _leaf_unit(path, unit), "doc": doc,
                              "declared": declared, "source": source})
    return [g for g in groups if g["rows"]]


def _leaf_unit(path: str, unit: str) -> str:
    """The SI unit of a leaf; a disturbance term's "channel unit" is its channel's."""
    if unit == "channel unit":
        channel = path.split(".")[1].split("[")[0]
        unit = dict((ch, u) for ch, _, u in DISTURBANCE_CHANNELS)[channel]
    if unit == "state unit":
        return "SI unit of each state"
    return si_unit(unit)


def render_html(data: ReportData, *, generated: str | None = None) -> str:
    """The report as one self-contained HTML document.

    ``generated`` is the timestamp line's text (now, in UTC, by default); it is the only
    part of the output that differs between two runs on the same inputs.
    """
    sc, cert = data.scenario, data.certificate
    generated = generated or datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    checks = present_checks(cert.checks)
    drawn = figures(data)
    context = {
        "sc": sc,
        "cert": cert,
        "checks": checks,
        "failed": [c for c in checks if not c.passed],
        "caveats": [{"title": caveat_title(c.name), "reference": typeset(c.reference),
                     "detail": typeset(c.detail)} for c in cert.caveats],
        "sources": SOURCES,
        "sections": {key: (i, title) for i, (key, title)
                     in enumerate(SECTIONS + ((("study", "Study"),) if data.study else ()), start=1)},
        "study": study_context(data.study, cert) if data.study else None,
        "carrier": data.carrier,
        "figno": figure_numbers(drawn),
        "exact_values": [(key, value(cert)) for key, value in EXACT_VALUES],
        "groups": parameter_groups(sc),
        "disturbances": [(name, disturbance_formula(getattr(sc.disturbance, ch)), unit)
                         for ch, name, unit in DISTURBANCE_CHANNELS],
        "plant": sc.plant,
        "lambda_min_M": _lambda_min_mass(sc),
        "ehgo": _run_summary(data.ehgo),
        "nominal": _run_summary(data.nominal),
        "sweep_rows": _sweep_rows(data),
        "sweep_max": max(sc.certificate.eps_grid),
        "fit": data.fit,
        "fig": drawn,
        "sketch_times": [f * data.ehgo.t[-1] for f in SKETCH_FRACTIONS],
        "versions": versions(),
        "digest": sc.digest(),
        "scenario_toml": dumps(sc),
        "command_line": data.command_line,
        "generated": generated,
    }
    return _environment().get_template("report.html.j2").render(**context)


def disturbance_formula(terms) -> str:
    """``sum amplitude sin(omega t + phase) + offset`` of one channel, e.g. ``sin(2 t)``."""
    parts = []
    for s in terms:
        amplitude = "" if s.amplitude == 1.0 else f"{s.amplitude:g} "
        phase = f" {'+' if s.phase >= 0 else '−'} {abs(s.phase):g}" if s.phase else ""
        parts.append(f"{amplitude}sin({s.omega:g} t{phase})")
        if s.offset:
            parts.append(f"{s.offset:g}")
    return " + ".join(parts) or "0"


def _sweep_rows(data: ReportData) -> list[dict]:
    """verify's empirical runs, each with ``max v^T W v / level`` per factor of Omega (in
    ``empirical.held``'s order) and the sweep's x error."""
    emp = data.certificate.empirical
    if emp is None:
        return []
    errors = {r["eps"]: r["errors"] for r in data.sweep or []}
    rows = []
    for run in emp.runs:
        err = errors.get(run.eps)
        rows.append({
            "run": run,
            "used": [run.used[f.label] for f in emp.held],
            "x_error": None if err is None else err["x"],
        })
    return rows


def _lambda_min_mass(sc: Scenario) -> float:
    from ..model import lambda_min_mass

    return lambda_min_mass(sc.plant.as_array())


def _run_summary(result: Simulation) -> dict:
    """What the report prints of one run: mode, status and the tracking errors."""
    return {"mode": result.mode, "eps": result.eps, "ok": result.ok, "message": result.message,
            "errors": tracking_errors(result)}


def load_weasyprint():
    """Import WeasyPrint, lazily: only ``--format pdf`` needs it.

    Raises
    ------
    ImportError, OSError
        WeasyPrint, or a system library it needs (Pango, HarfBuzz), cannot load.
    """
    import weasyprint

    return weasyprint


def render_pdf(html: str, weasyprint) -> bytes:
    """Print the HTML with WeasyPrint (the module :func:`load_weasyprint` returned)."""
    return weasyprint.HTML(string=html).write_pdf()


# --------------------------------------------------------------------------- writing


def _no_progress(length: int, label: str):
    """A progress bar that shows nothing (when the caller passes none)."""
    return contextlib.nullcontext(SimpleNamespace(update=lambda n: None))


def build_report(scenario: Scenario, out_dir: Path, *, formats=FORMATS, empirical: bool = True,
                 progress=None, command_line: str = "", log: Callable[[str], None] | None = None,
                 study=None, study_out="sweep-out") -> list[Path]:
    """Compute, render and write ``out_dir/<name>.html`` and ``.pdf``; return the paths.

    Parameters
    ----------
    scenario : Scenario
    out_dir : Path
    formats : sequence of {"html", "pdf"}
    empirical : bool
        Include the empirical eps bracket of verify and the eps sweep figure.
    progress : callable, optional
        ``progress(length, label)`` returning a context manager with ``update(n)`` (the
        CLI's progress bar on stderr).
    command_line : str
        Printed in the reproducibility section.
    log : callable, optional
        Receives one-line messages for stderr.
    study, study_out : optional
        A study file and the folder of its table: the sweep is run (or resumed) and shown
        in a section of its own (:mod:`lrctl.reporting.study`).

    Raises
    ------
    ConfigError
        The PDF was asked for and WeasyPrint cannot load; the HTML has been written.
    """
    progress = progress or _no_progress
    studied = gather_study(study, study_out, log=log) if study is not None else None
    length = work_units(scenario, empirical) + 1 + ("pdf" in formats)
    with progress(length, f"report {scenario.name}") as bar:
        data = gather(scenario, empirical=empirical, command_line=command_line,
                      tick=lambda: bar.update(1))
        data = dataclasses.replace(data, study=studied)
        return write_report(data, out_dir, formats=formats, log=log, tick=lambda: bar.update(1))


def write_report(data: ReportData, out_dir: Path, *, formats=FORMATS,
                 log: Callable[[str], None] | None = None,
                 tick: Callable[[], None] | None = None) -> list[Path]:
    """Render ``data`` and write the requested files; return the paths written.

    Everything is rendered in memory first and only then written, each file atomically,
    so an existing report is replaced only by a complete new one. When WeasyPrint cannot
    load, the HTML is written anyway and :class:`ConfigError` says so. ``tick()`` is called
    after the HTML (with its figures) is rendered and after the PDF is printed, the two
    slow steps of writing.
    """
    log = log or (lambda message: None)
    tick = tick or (lambda: None)
    html = render_html(data)
    tick()
    stem = Path(out_dir) / report_stem(data.scenario.name)
    pdf, pdf_error = None, None
    if "pdf" in formats:
        try:
            weasyprint = load_weasyprint()
        except (ImportError, OSError) as exc:
            pdf_error = " ".join(str(exc).split()) or type(exc).__name__
        else:
            pdf = render_pdf(html, weasyprint)
            tick()
    written = []
    if "html" in formats or pdf_error:
        written.append(atomic_write_text(stem.parent / f"{stem.name}.html", html))
    if pdf is not None:
        written.append(atomic_write_bytes(stem.parent / f"{stem.name}.pdf", pdf))
    if pdf_error:
        raise ConfigError("--format", f"pdf output needs WeasyPrint, which cannot load: {pdf_error}; "
                          f"the HTML was written to {written[0]}")
    return written
