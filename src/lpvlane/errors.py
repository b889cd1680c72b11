"""Exception hierarchy of lpvlane. Every class subclasses a built-in so callers may catch either."""

from __future__ import annotations


class LpvlaneError(Exception):
    """Base class of all lpvlane errors."""


class ParameterError(LpvlaneError, ValueError):
    """A parameter or configuration value is out of its allowed range.

    The message names the field, the value and the allowed range.
    """

    def __init__(self, field: str, value: object, allowed: str, context: str = "") -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        where = f"{context}: " if context else ""
        super().__init__(f"{where}{field} = {value!r} is invalid; allowed: {allowed}")


class ConfigError(LpvlaneError, ValueError):
    """A configuration file cannot be read or has unknown/missing keys."""


class SimulationError(LpvlaneError, RuntimeError):
    """A simulation stopped: non-finite input, speed below the minimum or a diverging state.

    ``time_s`` is when it happened and ``result`` holds the log up to that point (may be None).
    """

    def __init__(self, message: str, time_s: float | None = None, result: object = None) -> None:
        self.time_s = time_s
        self.result = result
        when = f" at t = {time_s:.3f} s" if time_s is not None else ""
        super().__init__(f"{message}{when}")


class SchedulingError(LpvlaneError, ValueError):
    """A scheduling point lies outside the polytope and projection was not allowed."""


class InfeasibleError(LpvlaneError, RuntimeError):
    """An LMI problem is infeasible. ``diagnosis`` names the failing conditions and what to relax."""

    def __init__(self, message: str, diagnosis: dict | None = None) -> None:
        self.diagnosis = diagnosis or {}
        super().__init__(message)


class CertificateError(LpvlaneError, RuntimeError):
    """A controller failed the independent numpy re-verification of its LMI certificate."""


class SolverFailure(LpvlaneError, RuntimeError):
    """Every solver in the list raised an error or returned no usable status (LMI synthesis)."""


class OutputError(LpvlaneError, OSError):
    """An output path cannot be written (read-only, wrong kind, locked by another run)."""

    def __str__(self) -> str:  # OSError would format (errno, strerror) pairs; keep one line
        return str(self.args[0]) if self.args else ""
