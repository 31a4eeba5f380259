"""Stability reports (HTML and PDF).

:func:`report` is the public entry point, ``lrctl.report(scenario, out=...)`` (``lrctl report``
on the command line). The work is done by :func:`lrctl.reporting.build.build_report`;
importing this package stays light (Jinja2, WeasyPrint and matplotlib are imported when a
report is built).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["report"]


def report(scenario, out="reports", formats=None, *, empirical: bool = True,
           progress=None, log=None, command_line: str = "", study=None, study_out="sweep-out") -> list[Path]:
    """Write the stability report of ``scenario``: one self-contained HTML file and the same
    report printed to PDF.

    Parameters
    ----------
    scenario : Scenario
        The scenario (change fields first with :meth:`Scenario.with_`, e.g. ``eps``).
    out : str or path-like, default ``"reports"``
        Folder for ``<name>.html`` and ``<name>.pdf`` (``<name>``: the whole scenario name with
        characters other than ASCII letters, digits, ``.``, ``-`` and ``_`` percent-encoded).
        Created if missing; checked to be writable before any work starts.
    formats : sequence of {"html", "pdf"}, optional
        Default: both.
    empirical : bool, default True
        Include the simulated eps bracket and the eps sweep (one run per
        ``certificate.eps_grid`` entry).
    progress : callable, optional
        ``progress(length, label)`` returning a context manager with ``update(n)``.
    log : callable, optional
        Receives one-line progress messages.
    command_line : str, optional
        Printed in the reproducibility section.
    study : str or path-like, optional
        A study file (``lrctl sweep``): its sweep is run, or resumed from ``study_out``, and
        shown in a section of its own (the eps trade-off, the error across the draws, the
        probability of leaving Omega).
    study_out : str or path-like, default ``"sweep-out"``
        The folder of the study's table and index, as for ``lrctl sweep --out``.

    Returns
    -------
    list of Path
        The files written. An existing report is replaced only by a complete new one.

    Raises
    ------
    ConfigError
        ``out`` is not a writable folder, ``formats`` holds something other than html and
        pdf, or the PDF was asked for and WeasyPrint cannot load (the HTML is then written
        anyway).

    Examples
    --------
    >>> import lrctl
    >>> lrctl.report(lrctl.default_scenario(), out="reports", formats=["docx"])
    Traceback (most recent call last):
    ...
    lrctl.exceptions.ConfigError: formats: ['docx'] is not allowed; allowed: a non-empty list of html, pdf

    A short report, HTML only, without the eps sweep (about 10 s)::

        paths = lrctl.report(lrctl.default_scenario().with_(t_final=3.0), out="reports",
                             formats=["html"], empirical=False)
    """
    from ..exceptions import ConfigError
    from ..output import writable_folder
    from .build import FORMATS, build_report

    wanted = list(FORMATS) if formats is None else [formats] if isinstance(formats, str) else list(formats)
    if not wanted or any(f not in FORMATS for f in wanted):
        raise ConfigError("formats", f"{wanted!r} is not allowed; allowed: a non-empty list of {', '.join(FORMATS)}")
    return build_report(scenario, writable_folder(out, "out"), formats=wanted, empirical=empirical,
                        progress=progress, command_line=command_line, log=log, study=study, study_out=study_out)

