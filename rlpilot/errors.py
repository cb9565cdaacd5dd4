"""Exceptions shared across rlpilot's packages (the lowest module: it imports nothing).

- :class:`CliError`: a user error on the command line or in a file it names; the
  ``rlpilot`` entry point prints it as one line and exits with status 2.
"""

from __future__ import annotations


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""
