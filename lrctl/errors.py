"""User strings in messages: escaped and truncated, so that an error is always one line.

Anything a user typed (a key, a value, a path, a scenario name) can contain a newline, a
terminal escape sequence or a million characters. Messages show such strings through
:func:`show` (one value) and the command line prints every message through
:func:`one_line` (the whole message).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

#: Longest value shown inside a message [characters].
VALUE_LIMIT = 80
#: Longest message printed [characters].
MESSAGE_LIMIT = 400


def _escape_char(c: str) -> str:
    if c == "\n":
        return "\\n"
    if c == "\r":
        return "\\r"
    if c == "\t":
        return "\\t"
    code = ord(c)
    if code < 0x20 or 0x7F <= code < 0xA0 or c in "\u2028\u2029\u200e\u200f\u202a\u202b\u202c\u202d\u202e":
        return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"
    return c


def escape(text: str) -> str:
    """``text`` with control characters (newlines, escapes, bidi marks) written as escapes."""
    return "".join(_escape_char(c) for c in text)


def truncate(text: str, limit: int) -> str:
    """``text`` cut to at most ``limit`` characters, saying how much was cut."""
    if len(text) <= limit:
        return text
    cut = len(text) - limit
    return f"{text[:limit]}... ({cut} more characters)"


def show(value, limit: int = VALUE_LIMIT) -> str:
    """A short, one-line representation of a user value for a message.

    Huge integers are described by their number of digits (their ``repr`` alone can be
    megabytes, or raise beyond Python's 4300-digit limit); long lists by their length.
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 200:
        digits = int(value.bit_length() * 0.30103) + 1
        return f"{'-' if value < 0 else ''}<an integer of about {digits} digits>"
    if isinstance(value, (list, tuple)) and len(value) > 10:
        head = ", ".join(show(v, 20) for v in value[:3])
        return f"[{head}, ...] ({len(value)} entries)"
    if isinstance(value, dict) and len(value) > 10:
        return f"<a table of {len(value)} keys>"
    try:
        text = repr(value)
    except ValueError:  # a nested huge integer
        text = f"<{type(value).__name__}>"
    return truncate(escape(text), limit)


def one_line(message: str, limit: int = MESSAGE_LIMIT) -> str:
    """The message as one printable line of at most about ``limit`` characters."""
    return truncate(escape(str(message)), limit)


# --------------------------------------------------------------------------- the error path

#: Exit codes (the linters' convention, plus sysexits' EX_SOFTWARE for our own bugs).
EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_BUG = 0, 1, 2, 70


def _print(message: str) -> None:
    click.echo(one_line(message), err=True)


def _save_traceback(exc: BaseException) -> str:
    """Write the traceback of ``exc`` to a fresh file in the temporary folder; its path."""
    import tempfile
    import traceback

    fd, path = tempfile.mkstemp(prefix="lrctl-crash-", suffix=".txt")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write("".join(traceback.format_exception(exc)))
    return path


def handle(exc: BaseException, *, debug: bool, prog: str = "lrctl") -> int:
    """Print ``exc`` as one line on stderr and return its exit code.

    2: bad usage or bad input (click's usage errors, :class:`~lrctl.exceptions.ConfigError`,
    a file that cannot be written); 1: a failed check or a run that did not finish
    (other :class:`~lrctl.exceptions.LrctlError`, out of memory, interrupted); 70: a bug
    in lrctl (anything else), with the traceback saved to a file, or printed with
    ``--debug``.
    """
    from .exceptions import ConfigError, LrctlError

    if isinstance(exc, click.exceptions.Exit):
        return exc.exit_code
    if isinstance(exc, SystemExit):
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_FAIL)
    if isinstance(exc, getattr(click.exceptions, "NoArgsIsHelpError", ())):
        click.echo(exc.ctx.get_help(), err=True)  # a bare group: its help, as click does
        return EXIT_USAGE
    if isinstance(exc, click.UsageError):
        where = exc.ctx.command_path if exc.ctx is not None else prog
        hint = f" (see '{where} --help')" if exc.ctx is not None else ""
        _print(f"{where}: error: {exc.format_message()}{hint}")
        return EXIT_USAGE
    if isinstance(exc, click.ClickException):
        _print(f"{prog}: error: {exc.format_message()}")
        return exc.exit_code
    if isinstance(exc, (click.exceptions.Abort, KeyboardInterrupt)):
        _print(f"{prog}: aborted")
        return EXIT_FAIL
    if isinstance(exc, ConfigError):
        _print(f"{prog}: error: {exc}")
        return EXIT_USAGE
    if isinstance(exc, LrctlError):
        _print(f"{prog}: error: {exc}")
        return EXIT_FAIL
    if isinstance(exc, OSError):
        _print(f"{prog}: error: cannot write {exc.filename or ''}: {exc.strerror or exc}")
        return EXIT_USAGE
    if isinstance(exc, MemoryError):
        _print(f"{prog}: error: out of memory; reduce the problem size (simulation.output_dt, "
               "--t-final, certificate.samples)")
        return EXIT_FAIL
    if debug:
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
        return EXIT_BUG
    path = _save_traceback(exc)
    _print(f"{prog}: internal error (a bug in lrctl, please report it): {type(exc).__name__}: {exc}; "
           f"traceback saved to {path} (or rerun with --debug)")
    return EXIT_BUG


class _OneLineWarnings:
    """Warnings printed as one line each; numerical ones (RuntimeWarning: overflow,
    invalid value, ...) counted, because they make a passing result untrustworthy."""

    def __init__(self):
        self.numerical = 0

    def __call__(self, message, category, filename, lineno, file=None, line=None):
        if issubclass(category, RuntimeWarning):
            self.numerical += 1
            if self.numerical > 3:
                return
        _print(f"lrctl: warning: {category.__name__}: {message} ({Path(filename).name}:{lineno})")


def run_guarded(main, args, *, prog: str = "lrctl") -> int:
    """Run ``main(args)`` (click's ``main`` in non-standalone mode) and return its exit code,
    every exception ending in one line (:func:`handle`), every warning in one line."""
    import warnings

    args = list(sys.argv[1:] if args is None else args)
    debug = "--debug" in args[: args.index("--")] if "--" in args else "--debug" in args
    debug = debug or os.environ.get("LRCTL_DEBUG", "") not in ("", "0")
    sink = _OneLineWarnings()
    with warnings.catch_warnings():
        warnings.simplefilter("always", RuntimeWarning)
        warnings.showwarning = sink
        try:
            result = main(args)
            code = result if isinstance(result, int) else EXIT_OK
        except BaseException as exc:  # noqa: BLE001 - this is the one place that maps them all
            code = handle(exc, debug=debug, prog=prog)
    if sink.numerical and code == EXIT_OK:
        _print(f"{prog}: error: {sink.numerical} numerical warning(s) (overflow or invalid values) "
               "during the computation; the result is not trustworthy")
        code = EXIT_FAIL
    return code


class GuardedGroup(click.Group):
    """A ``click.Group`` whose ``main`` runs through :func:`run_guarded`, so that click's
    own usage errors, lrctl's errors and any bug end the same way, also under
    ``click.testing.CliRunner``."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        prog = prog_name or "lrctl"
        code = run_guarded(
            lambda a: click.Group.main(self, a, prog, complete_var, standalone_mode=False, **extra),
            args, prog=prog)
        if standalone_mode:
            sys.exit(code)
        return code
