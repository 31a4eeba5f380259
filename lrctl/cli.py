"""Command line: ``lrctl simulate | verify | report | sweep | benchmark-eps | scenario show``.

Exit codes follow linters (ruff, mypy): 0 pass, 1 a check failed or a run diverged, 2 bad
usage or config. ``--json`` documents go to stdout; logs and progress go to stderr. Errors
are one line, without a traceback.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import time

import click

import lrctl

from . import __version__
from .errors import GuardedGroup, escape
from .exceptions import ConfigError
from .scenario import SHORTCUTS

__all__ = ["cli", "main", "EXIT_OK", "EXIT_FAIL", "EXIT_USAGE"]

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
#: A simulate run shows its progress bar only once it has run this long (seconds): a bar
#: that flashes for a 20 ms run is noise. The environment variable of the same name
#: (``LRCTL_PROGRESS_AFTER_S``) changes it, e.g. 0 for a bar from the start.
PROGRESS_AFTER_S = 2.0


def _log(message: str) -> None:
    click.echo(message, err=True)


def _blame(err: ConfigError, options: dict[str, str]) -> ConfigError:
    """``err`` naming the command-line option behind its field.

    ``options`` maps a keyword of the public call (a :meth:`Scenario.with_` shortcut such as
    ``eps``, or a parameter such as ``out``) to the option that set it; only options the
    user gave are passed, so an error is never blamed on an option that was not used.
    """
    # A limit across fields (settle_time < t_final, samples = t_final / output_dt) names
    # the other field in its message: name the option that set it too.
    others = [f"{key} set by {option}" for key, option in options.items()
              if key in SHORTCUTS and not err.field.startswith(SHORTCUTS[key])
              and re.search(rf"\b{re.escape(key)}\b", err.detail)]
    detail = err.detail + (f" ({', '.join(others)})" if others else "")
    for key, option in options.items():
        if err.field == key:
            return ConfigError(option, detail)
        if key in SHORTCUTS and err.field.startswith(SHORTCUTS[key]):
            return ConfigError(f"{err.field} ({option})", detail)
    return ConfigError(err.field, detail) if others else err


def scenario_from(path: str | None, **changes):
    """The scenario at ``path`` (the embedded default without one) with the options that
    were given applied through :meth:`Scenario.with_` (``None`` means not given)."""
    sc = lrctl.default_scenario() if path is None else lrctl.load_scenario(path)
    given = {key: value for key, value in changes.items() if value is not None}
    if not given:
        return sc
    try:
        return sc.with_(**given)
    except ConfigError as err:
        raise _blame(err, {key: OPTIONS[key] for key in given}) from None


#: The option of each public-call keyword, for error messages (see :func:`_blame`).
OPTIONS = {"eps": "--eps", "delta": "--delta", "mode": "--mode", "t_final": "--t-final",
           "settle_time": "--settle", "out": "--out", "formats": "--format", "max_wall_s": "--timeout"}

# Shared options, defined once.
scenario_argument = click.argument("scenario", required=False, type=click.Path(dir_okay=False))
eps_option = click.option("--eps", type=float, default=None, metavar="E",
                          help="Observer parameter epsilon [s], overriding observer.eps.")
json_option = click.option("--json", "as_json", is_flag=True,
                           help="Print a JSON document (with schema_version) on stdout; logs go to stderr.")


def out_option(default: str, what: str):
    """``--out DIR``: the folder a command writes into (created; checked writable first)."""
    return click.option("--out", "out_dir", type=click.Path(file_okay=False), default=default,
                        show_default=True, help=what)


def progress_bar(length: int, label: str):
    """A progress bar on stderr (hidden when stderr is not a terminal)."""
    return click.progressbar(length=length, label=label, file=sys.stderr, show_pos=True)


@contextlib.contextmanager
def stage_bars():
    """``update(label, length)`` for the stages of one long call, each with its own
    :func:`progress_bar`, one after another: a stage's bar opens at its first update and
    closes when the next stage's opens (the last one when the call returns)."""
    state = {"label": None, "bar": None}

    def update(label: str, length: int):
        if label != state["label"]:
            if state["bar"] is not None:
                state["bar"].__exit__(None, None, None)
            state["label"], state["bar"] = label, progress_bar(length, label).__enter__()
        state["bar"].update(1)

    try:
        yield update
    finally:
        if state["bar"] is not None:
            state["bar"].__exit__(None, None, None)


@click.group(cls=GuardedGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="lrctl")
@click.option("--debug", is_flag=True, help="Print the traceback of an internal error instead of saving it to a file.")
def cli(debug):
    """lrctl: numbers for the stability proof of a carrier UAV with a suspended bi-rotor
    platform (feedback linearization through flat outputs and an extended high-gain
    observer).

    SCENARIO arguments are TOML files (see `lrctl scenario show`); without one, the
    embedded default scenario is used (docs/theory.md, "The default scenario").

    Exit codes: 0 pass; 1 a check failed, or a run diverged, ran out of its budget or is
    not tracking; 2 bad usage or config; 70 an internal error (a bug).
    """


@cli.group()
def scenario():
    """Inspect scenario files."""


@scenario.command("show")
@click.argument("file", required=False, type=click.Path(dir_okay=False))
def scenario_show(file):
    """Print the effective scenario FILE (default: the embedded one) as TOML.

    The output loads back to the same scenario.
    """
    from .scenario import dumps

    click.echo(dumps(scenario_from(file)), nl=False)


@cli.command()
@scenario_argument
@click.option("--mode", type=click.Choice(["state", "ehgo", "nominal"]), default=None,
              help="ehgo: output feedback (Theorem 1, the default); state: true states and "
                   "disturbances (Lemma 1); nominal: true states, no disturbance estimate.")
@eps_option
@click.option("--t-final", type=float, default=None, metavar="T", help="End time [s], overriding simulation.t_final.")
@click.option("--settle", type=float, default=None, metavar="T",
              help="Errors after this time are reported as max_after_settle [s], overriding simulation.settle_time.")
@out_option("lrctl-out", "Folder for the time series, summary.json and figures.")
@click.option("--format", "fmt", type=click.Choice(["csv", "npz"]), default="csv", show_default=True,
              help="Format of the time series file.")
@click.option("--no-plots", is_flag=True, help="Do not draw the figures.")
@click.option("--timeout", type=float, default=None, metavar="S",
              help="Wall-clock budget of the run [s], overriding simulation.max_wall_s; a run that "
                   "needs longer stops with status 'budget', exit 1.")
@json_option
def simulate(scenario, mode, eps, t_final, settle, out_dir, fmt, no_plots, timeout, as_json):
    """Simulate the closed loop of SCENARIO and write what it did.

    Writes OUT/timeseries.csv (or .npz) with t, q1, q1_dot, beta, beta_dot, q^d, beta^c,
    the estimates and their errors (ehgo), u1, u2, u3, V_e and V_beta; OUT/summary.json;
    and unless --no-plots OUT/fig2_tracking.{png,svg} (the paper's Fig. 2) and, for ehgo,
    OUT/estimation_errors.{png,svg}. OUT is replaced as a whole (stale files of an earlier
    run go). A run that diverged or ran out of its budget writes nothing and exits 1; a run
    that finished but is not tracking (post-settle error above the scenario's tolerance) is
    written and exits 1.
    """
    from .output import OutputFolder, dumps_json, summary, write_run

    sc = scenario_from(scenario, mode=mode, eps=eps, t_final=t_final, settle_time=settle, max_wall_s=timeout)
    out = OutputFolder(out_dir, "--out")
    try:
        omega = sc.observer.filter_bandwidth  # an eps-scaled filter's at this eps (--eps)
        _log(f"simulating {escape(repr(sc.name))}: mode {sc.simulation.mode}, eps = {sc.observer.eps:g} s, "
             + (f"carrier filter omega = {omega:.4g} rad/s, " if omega is not None else "")
             + f"t_final = {sc.simulation.t_final:g} s")
        with _run_progress(enabled=not as_json) as progress:
            result = lrctl.simulate(sc, mode=sc.simulation.mode, progress=progress)
        doc = summary(result)
        if result.ok:
            write_run(out, result, doc, fmt=fmt, plots=not no_plots)
    finally:
        out.abort()
    if as_json:
        click.echo(dumps_json(doc), nl=False)
    else:
        _print_simulation(doc)
    if not result.ok:
        _log(f"lrctl: simulation {escape(result.message)}; no results were written")
        raise SystemExit(EXIT_FAIL)
    if doc["status"] != "ok":
        _log(f"lrctl: {doc['status']}: {escape(doc['message'])}")
        raise SystemExit(EXIT_FAIL)


@contextlib.contextmanager
def _run_progress(*, enabled: bool):
    """``progress(t, t_final)`` for the integrator: a bar on stderr once the integration has run
    longer than ``PROGRESS_AFTER_S`` when stderr is a terminal and the command does not print
    ``--json``; nothing otherwise (a short run prints no bar at all)."""
    delay = _progress_delay()
    if not (enabled and sys.stderr.isatty()):
        yield None
        return
    steps = 1000
    # The clock starts at the integrator's first report, not here: loading the compiled
    # kernels can take seconds on a busy machine, and that is not the run being long.
    state = {"bar": None, "done": 0, "start": None}

    def progress(t, t_final):
        if state["bar"] is None:
            now = time.perf_counter()
            if state["start"] is None:
                state["start"] = now
            if now - state["start"] < delay:
                return
            state["bar"] = progress_bar(steps, "simulate").__enter__()
        n = min(steps, int(steps * t / t_final))
        if n > state["done"]:
            state["bar"].update(n - state["done"])
            state["done"] = n

    try:
        yield progress
    finally:
        if state["bar"] is not None:
            state["bar"].__exit__(None, None, None)


def _progress_delay() -> float:
    """:data:`PROGRESS_AFTER_S`, or the number of seconds in ``LRCTL_PROGRESS_AFTER_S``."""
    text = os.environ.get("LRCTL_PROGRESS_AFTER_S")
    if text is None:
        return PROGRESS_AFTER_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError("LRCTL_PROGRESS_AFTER_S", f"{escape(text)!r} is not allowed; allowed: a number of seconds >= 0")
    return value


def _print_simulation(doc) -> None:
    click.echo(f"status: {doc['status']} ({doc['message']}); integration {doc['timing']['simulate_s']:.3f} s")
    if doc["errors"]:
        click.echo(f"{'error':<8}{'max':>12}{'rms':>12}{'max after ' + str(doc['settle_time']) + ' s':>20}")
        for name, e in doc["errors"].items():
            click.echo(f"{name:<8}{e['max']:>12.4e}{e['rms']:>12.4e}{e['max_after_settle']:>20.4e}")
    for path in doc.get("outputs", []):
        click.echo(f"wrote {path}")


@cli.command()
@scenario_argument
@click.option("--delta", type=float, default=None, metavar="D",
              help="Bound on |beta~1| [rad] guaranteed by Omega_beta, overriding certificate.delta.")
@eps_option
@click.option("--empirical", is_flag=True, help="Also find eps* by simulation: certificate.eps_grid, then a bisection of the exit from Omega (slow).")
@json_option
def verify(scenario, delta, eps, empirical, as_json):
    """Compute every constant of the paper's stability proof for SCENARIO and check every
    hypothesis; certify a range of eps.

    Exit 0 when every check passes, 1 when any fails (including a configured eps above the
    certified eps*), 2 for bad usage or config.
    """
    from .output import dumps_json
    from .reporting.terminal import render_table, table_width

    sc = scenario_from(scenario, delta=delta, eps=eps)
    with stage_bars() as update:
        result = lrctl.verify(
            sc, empirical=empirical,
            progress=lambda i, n, run: update("empirical eps sweep", n),
            lmi_progress=lambda i, n: update("cross-term LMI solves", n))
    doc = result.to_json()
    if as_json:
        click.echo(dumps_json(doc), nl=False)
    else:
        click.echo(render_table(result, table_width()))
    raise SystemExit(EXIT_OK if doc["passed"] else EXIT_FAIL)


#: Magnitudes the validation case is tested on (tests/test_cli_benchmark_eps.py runs both
#: ends); outside them its linear algebra overflows.
BENCHMARK_GAINS = (1e-3, 1e3)
BENCHMARK_THETA = 1e3
BENCHMARK_POLES = (1e-2, 1e2)


def _magnitude(lo: float, hi: float, unit: str):
    """A click callback: the value is finite with ``lo <= |value| <= hi`` (``lo = 0``: zero allowed)."""
    def check(ctx, param, value):
        if not (lo <= abs(value) <= hi or (lo == 0 and value == 0)):
            allowed = f"{lo:g} <= |value| <= {hi:g}" if lo else f"|value| <= {hi:g}"
            raise click.BadParameter(f"{value!r} is outside the range this case is tested on; allowed: {allowed} {unit}".rstrip())
        return value
    return check


def _poles(ctx, param, value):
    try:
        poles = [float(v) for v in value.split(",")]
    except ValueError:
        raise click.BadParameter(f"{escape(repr(value))} is not a comma-separated list of numbers") from None
    lo, hi = BENCHMARK_POLES
    if len(poles) != 3 or not all(p < 0 and lo <= -p <= hi for p in poles):
        raise click.BadParameter(f"{escape(repr(value))}: need 3 normalized poles, each < 0 with {lo:g} <= |p| <= {hi:g}")
    return poles


@cli.command("benchmark-eps")
@click.option("--k1", type=float, default=4.0, show_default=True, callback=_magnitude(0, BENCHMARK_GAINS[1], "1/s^2"),
              help="Position gain [1/s^2] (> 0).")
@click.option("--k2", type=float, default=4.0, show_default=True, callback=_magnitude(0, BENCHMARK_GAINS[1], "1/s"),
              help="Velocity gain [1/s] (> 0).")
@click.option("--theta1", type=float, default=1.0, show_default=True, callback=_magnitude(0, BENCHMARK_THETA, "1/s^2"),
              help="Model error sigma = theta1 x + theta2 x_dot.")
@click.option("--theta2", type=float, default=0.5, show_default=True, callback=_magnitude(0, BENCHMARK_THETA, "1/s"),
              help="See --theta1.")
@click.option("--poles", type=str, default="-1,-1,-1", show_default=True, callback=_poles, help="Normalized observer poles P,P,P.")
@json_option
def benchmark_eps(k1, k2, theta1, theta2, poles, as_json):
    """The linear validation case (docs/theory.md; a double integrator with model error
    and an EHGO): the exact eps* (eigenvalue sweep), Khalil's bound and the LMI bound, by
    the same code paths that `lrctl verify` uses."""
    from .output import dumps_json
    from .stability.validation import benchmark

    if k1 <= 0 or k2 <= 0:
        raise ConfigError("--k1/--k2", f"({k1!r}, {k2!r}) make the double-integrator loop non-Hurwitz; allowed: k1 > 0 and k2 > 0")
    if min(k1, k2) < BENCHMARK_GAINS[0]:
        raise ConfigError("--k1/--k2", f"({k1!r}, {k2!r}) is outside the range this case is tested on; "
                                       f"allowed: {BENCHMARK_GAINS[0]:g} <= k <= {BENCHMARK_GAINS[1]:g}")
    res = benchmark(k1, k2, theta1, theta2, poles)
    if as_json:
        click.echo(dumps_json(res.to_json()), nl=False)
    else:
        click.echo(f"exact eps*  {res.exact:.6g} s  (first loss of Hurwitz-ness of the closed loop)")
        click.echo(f"LMI eps*    {res.lmi:.6g} s  (S-procedure certificate of (0, eps*])")
        click.echo(f"Khalil eps* {res.khalil:.6g} s  (composite Lyapunov, Khalil §11.5)")
    ok = res.ordered
    if not ok:
        _log("lrctl: ordering khalil <= lmi <= exact violated")
    raise SystemExit(EXIT_OK if ok else EXIT_FAIL)


@cli.command()
@scenario_argument
@out_option("reports", "Folder for OUT/<name>.html and .pdf, <name> being the whole scenario name with "
                      "characters other than ASCII letters, digits, '.', '-' and '_' percent-encoded.")
@click.option("--format", "formats", default="html,pdf", show_default=True, metavar="html,pdf",
              help="Comma-separated outputs: html, pdf.")
@eps_option
@click.option("--empirical/--no-empirical", default=True, show_default=True,
              help="Include the simulated eps bracket and the eps sweep.")
@click.option("--study", type=click.Path(dir_okay=False), default=None, metavar="SPEC",
              help="Add a section on this study (lrctl sweep SPEC), run or resumed from --study-out.")
@click.option("--study-out", type=click.Path(file_okay=False), default="sweep-out", show_default=True,
              help="Folder of the study's table and index (as lrctl sweep --out).")
def report(scenario, out_dir, formats, eps, empirical, study, study_out):
    """Write the stability report of SCENARIO: one self-contained HTML file and the same
    report printed to PDF.

    An existing report is replaced only when the new one is complete. Exit 2 when the PDF
    cannot be produced (the HTML is still written).
    """
    sc = scenario_from(scenario, eps=eps)
    wanted = [f.strip() for f in formats.split(",") if f.strip()]
    try:
        written = lrctl.report(sc, out=out_dir, formats=wanted, empirical=empirical, progress=progress_bar,
                               command_line="lrctl " + " ".join(sys.argv[1:]), log=_log,
                               study=study, study_out=study_out)
    except ConfigError as err:
        raise _blame(err, {"out": "--out", "formats": "--format"}) from None
    for path in written:
        click.echo(f"wrote {path}")


@cli.command("sweep")
@click.argument("spec", type=click.Path(dir_okay=False))
@out_option("sweep-out", "Folder for OUT/<name>.parquet (the table) and OUT/<name>.index.jsonl (the runs done).")
@click.option("--workers", type=int, default=1, show_default=True, metavar="N",
              help="Local processes (1: in this process). Ignored with a Dask scheduler.")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Run on this existing Dask scheduler (needs lrctl[dask]); overrides the study's [dask] table.")
@json_option
def sweep(spec, out_dir, workers, scheduler, as_json):
    """Run the study SPEC (a TOML file: a base scenario, grid axes, Monte Carlo draws) and
    write one table with a row per run.

    Resumable: rerunning the same command runs only what OUT's index lacks. A diverged run
    is a row with its status. Exit 0 when the table is complete, 2 for a bad study or
    option (including an unreachable scheduler).
    """
    from .output import dumps_json, writable_folder
    from .sweeping import sweep as run

    writable_folder(out_dir, "--out")
    bar = {}

    def progress(done, total):
        if "bar" not in bar:
            bar["bar"] = progress_bar(total, "sweep").__enter__()
            bar["at"] = 0
        bar["bar"].update(done - bar["at"])
        bar["at"] = done

    info = {}
    try:
        run(spec, out=out_dir, workers=workers, scheduler=scheduler, progress=progress, log=_log, info=info)
    finally:
        if "bar" in bar:
            bar["bar"].__exit__(None, None, None)
    if as_json:
        click.echo(dumps_json(info), nl=False)
    else:
        counts = ", ".join(f"{n} {s}" for s, n in info["statuses"].items())
        click.echo(f"wrote {info['table']} ({info['runs']} runs: {counts}; {info['reused']} reused, "
                   f"{info['ran']} run in {info['elapsed_s']:.1f} s)")


def main(argv=None) -> int:
    """Entry point: run the CLI; every error ends in one line and an exit code
    (:func:`lrctl.errors.handle`)."""
    return cli.main(args=argv, prog_name="lrctl", standalone_mode=False)


if __name__ == "__main__":
    sys.exit(main())
