"""Exceptions raised by lrctl.

Every class subclasses a built-in so callers that only know the built-ins still catch
them (the python-control convention).

Examples
--------
>>> import lrctl
>>> try:
...     lrctl.default_scenario().with_(plant={"m_Q": -1.0})
... except ValueError as err:  # a ConfigError is a ValueError
...     print(err.field, "|", err.detail)
plant.m_Q | -1.0 is not allowed; must be a finite number > 0 kg
"""

__all__ = ["LrctlError", "ConfigError", "SolverError"]


class LrctlError(Exception):
    """Base class of every error lrctl raises on purpose.

    The command line turns a :class:`ConfigError` into exit code 2 and any other
    ``LrctlError`` into exit code 1, with one line on stderr.

    Examples
    --------
    >>> import lrctl
    >>> issubclass(lrctl.ConfigError, lrctl.LrctlError)
    True
    """


class ConfigError(LrctlError, ValueError):
    """A scenario or an option is invalid.

    The message is one line naming the field, the value, what is allowed and the unit.
    The CLI maps it to exit code 2.

    Parameters
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"plant.m_Q"``; empty for file-level
        problems.
    detail : str
        What is wrong and what is allowed.

    Examples
    --------
    >>> from lrctl.exceptions import ConfigError
    >>> err = ConfigError("max_step", "-1.0 is not allowed; allowed: > 0 s")
    >>> str(err)
    'max_step: -1.0 is not allowed; allowed: > 0 s'
    >>> str(err.under("simulation"))
    'simulation.max_step: -1.0 is not allowed; allowed: > 0 s'
    """

    def __init__(self, field: str, detail: str):
        self.field = field
        self.detail = detail
        super().__init__(f"{field}: {detail}" if field else detail)

    def under(self, prefix: str) -> "ConfigError":
        """The same error with its field path prefixed by ``prefix`` (the loader uses it to
        name the table a nested error came from)."""
        return ConfigError(f"{prefix}.{self.field}" if self.field else prefix, self.detail)


class SolverError(LrctlError, RuntimeError):
    """Every SDP solver that was tried failed to return a usable answer (not the same as
    a proven-infeasible problem, which is a result, not an error).

    Examples
    --------
    >>> from lrctl.exceptions import SolverError
    >>> isinstance(SolverError("CLARABEL and SCS failed"), RuntimeError)
    True
    """
