"""The one base of autoseg's user errors: what the CLI and the flows print as one line.

Every exception the library raises for bad input or a broken environment that the user can fix
(a campaign that cannot be used, a raster that cannot be read, a missing SAM checkpoint, an area
no provider covers, a geoid grid that is not installed...) derives from :class:`AutosegError`, so
callers above the library catch one class::

    try:
        ...
    except AutosegError as exc:
        print(f"error: {exc}")  # the message names what is wrong and how to fix it

The concrete classes keep their historical second base (``ValueError``, ``RuntimeError``), so
code that catches those still works. Programming errors (``TypeError``, ``KeyError``,
``AssertionError``...) are not :class:`AutosegError` and keep their tracebacks.
"""

from __future__ import annotations


class AutosegError(Exception):
    """A failure the user can fix; ``str(exc)`` says what is wrong and how to fix it."""


class UserInputError(AutosegError, ValueError):
    """A bad argument to a command or a flow (unknown preset, refiner that cannot start...)."""


def one_line(exc: BaseException) -> str:
    """``exc``'s message on one line: its lines joined by ``"; "``, whitespace collapsed."""
    lines = [" ".join(line.split()) for line in str(exc).splitlines()]
    return "; ".join(line for line in lines if line) or type(exc).__name__
