"""Exceptions raised by lrctl.

Every class subclasses a built-in so callers that only know the built-ins still catch
them (the python-control convention).
"""


class LrctlError(Exception):
    """Base class of every error lrctl raises on purpose."""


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
    """

    def __init__(self, field: str, detail: str):
        self.field = field
        self.detail = detail
        super().__init__(f"{field}: {detail}" if field else detail)

    def under(self, prefix: str) -> "ConfigError":
        """The same error with its field path prefixed by ``prefix``."""
        return ConfigError(f"{prefix}.{self.field}" if self.field else prefix, self.detail)


class DivergenceError(LrctlError, ArithmeticError):
    """A simulation left its domain (non-finite state, |beta| >= pi/2, u1 <= 0, solver
    failure). The CLI maps it to exit code 1."""


class SolverError(LrctlError, RuntimeError):
    """Every SDP solver that was tried failed to return a usable answer (not the same as
    a proven-infeasible problem, which is a result, not an error)."""
