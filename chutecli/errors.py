"""The package's exceptions: one base class, so that a caller can catch everything chutecli raises on purpose.

Every message is one line that names where the problem is: the file and key,
the command-line option, or the Python argument.

- :class:`ChuteError` — the base of all of them.
- :class:`CaseError` — an invalid case file, ``--set`` override or case value (also a ``ValueError``).
- :class:`DataError` — a bad measurement file (also a ``ValueError``).
- :class:`ArgumentError` — a bad argument of a Python API function (also a ``ValueError``).
- :class:`ArgumentTypeError` — an argument of the wrong type (also a ``TypeError``).
- :class:`OutputError` — an output folder that cannot be written, or one another run is writing.
- :class:`SolverError` — no converged solution (also a ``RuntimeError``).

This module imports nothing of the package, so every layer may use it.
"""

from __future__ import annotations


def one_line(message) -> str:
    """The message with every run of white space (newlines included) made one space."""
    return " ".join(str(message).split())


class ChuteError(Exception):
    """Base class of the errors chutecli raises on purpose; the message is one line."""

    def __init__(self, message=""):
        super().__init__(one_line(message))


class CaseError(ChuteError, ValueError):
    """An invalid case file, override or flow setting.

    The message is a single line ``"<source>: <section.key>: <what was wrong>"``.
    """


class DataError(ChuteError, ValueError):
    """A bad measurement file: ``"<file>: line <n>: column <c>: <why>"`` (one line)."""

    def __init__(self, path, line, column, why):
        self.path, self.line, self.column, self.why = str(path), line, column, why
        where = self.path + (f": line {line}" if line else "") + (f": column {column}" if column else "")
        super().__init__(f"{where}: {why}")


class ArgumentError(ChuteError, ValueError):
    """A bad value of a Python API argument: ``"<function>: <argument>: <why>"``."""


class ArgumentTypeError(ChuteError, TypeError):
    """An API argument of the wrong type: ``"<function>: <argument>: <why>"``."""


class OutputError(ChuteError, OSError):
    """An output folder that cannot be written, or that another run is writing now."""


class SolverError(ChuteError, RuntimeError):
    """The solver did not converge; the message says where and how far off."""

    def __init__(self, message, *, residual_norm=float("nan"), iterations=0, parameters=None):
        super().__init__(message)
        self.residual_norm = residual_norm
        self.iterations = iterations
        self.parameters = parameters
