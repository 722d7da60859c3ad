"""The errors wormti raises on purpose: one base, three kinds.

The CLI turns a `WormtiError` into one line on stderr and exit code 2; anything else is a bug and stays a
traceback. `InputError` (and so `CaseError`, `SweepError`, ...) also subclasses `ValueError` and
`EngineError` `RuntimeError`, so code catching those keeps working.
"""

from __future__ import annotations


class WormtiError(Exception):
    """Something the user can fix; the message names what is wrong and how to fix it."""


class InputError(WormtiError, ValueError):
    """A case, sweep, optimisation file, option or value that cannot be used."""


class FileError(WormtiError):
    """A file that cannot be read or written as asked (not a results file, a newer format, locked, ...)."""


class EngineError(WormtiError, RuntimeError):
    """The engine cannot run as asked (e.g. --arch cuda without a GPU, a GPU kernel that does not launch)."""
