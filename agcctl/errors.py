"""Exception types that the CLI turns into one-line messages and exit code 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

EXIT_USAGE = 2
"""Exit code of a command that ended on a user error."""


class AgcctlError(Exception):
    """Base class of every user-facing error: bad input, bad config, bad data."""


class ConfigError(AgcctlError):
    """A configuration file or value is invalid; the message names the file and key."""


class DataError(AgcctlError):
    """A data file is unreadable or fails validation; the message names file, row and problem."""


class TrainingError(AgcctlError):
    """Training cannot run on the given data or settings (e.g. data shorter than a window)."""


def run_command(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a command function; a user error ends in one line on stderr and :data:`EXIT_USAGE`.

    Args:
        func: The command, returning its exit code.
        args: Its parsed arguments.

    Returns:
        The exit code.

    """
    try:
        return func(args)
    except AgcctlError as exc:
        print(f"agcctl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into a reader that stopped early (e.g. head)
        sys.stderr.close()
        return 0
