"""Exception types that the CLI turns into one-line messages and exit code 2.

The rule: every error raised for bad input (a file, a config value, data, an argument) is an
:class:`AgcctlError`, and an ``AgcctlError`` is a ``ValueError``, so a caller catches "bad
input" in one ``except ValueError`` (or ``except AgcctlError``) and still tells it from a
failure of the operating system (``OSError``; :class:`OutputError` is both). Its message
is one line naming the file, line, field or option and what was expected. The one
exception is :class:`OptionError`, raised only by a command-line option's ``type`` while
argparse parses: argparse replaces the message of any ``ValueError`` raised there by a
generic one, so it is not a ``ValueError``; :func:`run_command` reports it like the others.

:func:`run_command` is the one place where a command's failures become one line on stderr:
a user error (:class:`AgcctlError`) or any operating-system error (``OSError``: a path that
cannot be read or written) ends in exit code :data:`EXIT_USAGE`; Ctrl-C (SIGINT) or SIGTERM
ends in 128 + the signal's number (130, 143), after the ``finally`` blocks and the atomic
writers (:mod:`agcctl.atomic`) have left the previous outputs as they were.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator

__all__ = ["AgcctlError", "ConfigError", "DataError", "EXIT_INTERRUPTED", "EXIT_USAGE",
           "OptionError", "OutputError", "PluginError", "Terminated", "TrainingError",
           "exit_now_if_interrupted", "os_error_line", "os_reason", "printable",
           "require_stdout", "run_command"]

EXIT_USAGE = 2
"""Exit code of a command that ended on a user error."""

EXIT_INTERRUPTED = 128 + signal.SIGINT
"""Exit code of a command ended by Ctrl-C (SIGINT): 130. SIGTERM gives 128 + 15 = 143."""


class AgcctlError(ValueError):
    """Base class of every user-facing error: bad input, bad config, bad data."""


class OptionError(Exception):
    """A command-line option's value is invalid (raised by its argparse ``type``).

    Not a ``ValueError``: argparse would catch it and print a generic message instead.
    """


class ConfigError(AgcctlError):
    """A configuration file or value is invalid; the message names the file and key."""


class DataError(AgcctlError):
    """A data file is unreadable or fails validation; the message names file, row and problem."""


class PluginError(AgcctlError):
    """A plug-in (``-p``, ``AGCCTL_PLUGINS``, an ``agcctl.laws`` entry point) cannot be loaded."""


class TrainingError(AgcctlError):
    """Training cannot run on the given data or settings (e.g. data shorter than a window)."""


class OutputError(AgcctlError, OSError):
    """An output path cannot be written; the message names it and the operating system's reason.

    It is an ``OSError`` too, so code that tolerates unwritable paths (caches) still can.
    """


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C while :func:`run_command` runs."""


def os_reason(exc: OSError) -> str:
    """The operating system's reason of an ``OSError``, on one line."""
    return exc.strerror or " ".join(str(exc).split()) or type(exc).__name__


def os_error_line(exc: OSError) -> str:
    """One line for an ``OSError``: the path(s) it names and the operating system's reason."""
    reason = os_reason(exc)
    names = [str(n) for n in (exc.filename, exc.filename2) if n is not None]
    return f"{' -> '.join(names)}: {reason}" if names else reason


def require_stdout(command: str) -> None:
    """Refuse, before any work, a command whose output is a closed standard output.

    With ``agcctl CMD >&-`` Python has no ``sys.stdout`` and prints nothing, without an
    error: the output would be lost silently.

    Args:
        command: The command's name, for the message.

    Raises:
        OutputError: If ``sys.stdout`` is None or closed.

    """
    if sys.stdout is None or sys.stdout.closed:
        raise OutputError(f"{command}: standard output is closed, so its output would be "
                          "lost; redirect it to a file (or to /dev/null)")


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While the block runs, SIGTERM raises :class:`Terminated` (if it had no handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            yield
            return
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except (ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def printable(text: str) -> str:
    r"""``text`` on one line with every control character escaped (``\x00``, ``\x1b``).

    A message may quote bytes of a bad file; written raw, a NUL, an escape sequence or a
    carriage return would garble the terminal or hide the rest of the line.
    """
    text = " ".join(text.splitlines())
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _say(line: str) -> None:
    with contextlib.suppress(OSError, ValueError):
        print(f"agcctl: error: {printable(line)}", file=sys.stderr, flush=True)


def run_command(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a command function; every failure it can meet ends in one line on stderr.

    Args:
        func: The command, returning its exit code.
        args: Its parsed arguments.

    Returns:
        The exit code: the command's, :data:`EXIT_USAGE` on a user or operating-system
        error, 130 on Ctrl-C and 143 on SIGTERM.

    """
    try:
        with _sigterm_raises():
            return func(args)
    except (AgcctlError, OptionError) as exc:
        _say(" ".join(str(exc).splitlines()))
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into a reader that stopped early (e.g. head)
        with contextlib.suppress(OSError):
            sys.stderr.close()
        return 0
    except OSError as exc:
        _say(os_error_line(exc))
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        sig = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        _say(f"interrupted ({sig.name}); outputs not yet written are left as they were")
        return 128 + sig


def exit_now_if_interrupted(code: int) -> None:
    """After Ctrl-C or SIGTERM (exit code 130 or 143), end the process at once.

    The command has cleaned up by then (its ``finally`` blocks ran, the previous outputs
    are intact); what is skipped is the interpreter's teardown, which takes seconds with
    the compiled kernels loaded and joins worker threads still finishing a chunk.
    Called by the ``agcctl`` entry point only, never when :func:`agcctl.cli.app.main` is
    called with arguments (tests, scripts).

    Args:
        code: The exit code of :func:`run_command`.

    """
    if code not in (128 + signal.SIGINT, 128 + signal.SIGTERM):
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)
