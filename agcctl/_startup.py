"""Ctrl-C while the ``agcctl`` command is still importing ends in one line and exit 130.

Importing numpy, pandas and numba takes seconds, and a KeyboardInterrupt there would end
in a traceback. The package imports this module first; when the process is the ``agcctl``
command (the console script or ``python -m agcctl``, not a library user or a test), it
replaces the default SIGINT handler until :mod:`agcctl.cli.app` has imported everything and
calls :func:`done`; from there :func:`agcctl.errors.run_command` handles Ctrl-C.
"""

from __future__ import annotations

import os
import signal
import sys
import threading


def _interrupted(signum: int, frame: object) -> None:
    os.write(2, b"agcctl: error: interrupted (SIGINT) while starting; nothing was written\n")
    os._exit(128 + signal.SIGINT)


def _is_command() -> bool:
    """Whether this process is the ``agcctl`` command line."""
    if os.path.basename(sys.argv[0] if sys.argv else "") in ("agcctl", "agcctl.exe"):
        return True
    argv = list(getattr(sys, "orig_argv", ()))
    return any(a == "-m" and b in ("agcctl", "agcctl.cli") for a, b in zip(argv, argv[1:]))


_installed = (_is_command() and threading.current_thread() is threading.main_thread()
              and signal.getsignal(signal.SIGINT) is signal.default_int_handler)
if _installed:
    signal.signal(signal.SIGINT, _interrupted)


def done() -> None:
    """Give Ctrl-C back to Python's default handler (KeyboardInterrupt)."""
    global _installed
    if _installed and signal.getsignal(signal.SIGINT) is _interrupted:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    _installed = False
