"""Ctrl-C or SIGTERM while the ``agcctl`` command is still importing: one line, 130 or 143.

Importing numpy, pandas and numba takes seconds, and a KeyboardInterrupt there would end
in a traceback (and SIGTERM, left to its default, in no line at all). The package imports
this module first; when the process is the ``agcctl`` command (the console script or
``python -m agcctl``, not a library user or a test), it replaces the default SIGINT and
SIGTERM handlers until :mod:`agcctl.cli.app` has imported everything and calls
:func:`done`; from there :func:`agcctl.errors.run_command` handles both.
"""

from __future__ import annotations

import os
import signal
import sys
import threading


def _interrupted(signum: int, frame: object) -> None:
    name = signal.Signals(signum).name
    os.write(2, f"agcctl: error: interrupted ({name}) while starting; nothing was "
                "written\n".encode())
    os._exit(128 + signum)


_DEFAULTS = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
"""The handlers this module replaces, each only where it is still Python's default."""


def _is_command() -> bool:
    """Whether this process is the ``agcctl`` command line."""
    if os.path.basename(sys.argv[0] if sys.argv else "") in ("agcctl", "agcctl.exe"):
        return True
    argv = list(getattr(sys, "orig_argv", ()))
    return any(a == "-m" and b in ("agcctl", "agcctl.cli") for a, b in zip(argv, argv[1:]))


_installed = [sig for sig, default in _DEFAULTS.items()
              if _is_command() and threading.current_thread() is threading.main_thread()
              and signal.getsignal(sig) is default]
for _sig in _installed:
    signal.signal(_sig, _interrupted)


def done() -> None:
    """Give Ctrl-C and SIGTERM back to Python's defaults (KeyboardInterrupt; SIG_DFL)."""
    for sig in _installed:
        if signal.getsignal(sig) is _interrupted:
            signal.signal(sig, _DEFAULTS[sig])
    _installed.clear()
