"""Exceptions with one-line messages; the CLI turns them into exit codes without a traceback."""


class DemDrumError(Exception):
    """Base class.  ``exit_code`` is what the CLI exits with."""

    exit_code = 1


class InputError(DemDrumError):
    """Bad input that is not a config value: a missing or unreadable file, an output that
    exists and would be overwritten, an incompatible checkpoint."""

    exit_code = 2


class UnstableError(DemDrumError):
    """A requested run cannot be integrated stably (time step above the stable limit,
    non-finite state detected).  The message says what to change."""

    exit_code = 3


class StepLimitError(UnstableError):
    """A finite field whose explicit terms exceed their stability limit at the requested step.
    Raised before the state changes, so a caller that can shorten the step may retry it."""
