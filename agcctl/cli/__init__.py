"""The ``agcctl`` command line, one module a command group.

- :mod:`agcctl.cli.app`: the parser, ``simulate``, ``lqr``, ``config-keys`` and :func:`main`;
- :mod:`agcctl.cli.options`: the options several commands share, each defined once (the
  runtime's commands import them too);
- :mod:`agcctl.cli.data`, :mod:`agcctl.cli.table`, :mod:`agcctl.cli.mpc`,
  :mod:`agcctl.cli.analyze`: the other command groups.

This module imports none of them, so ``from agcctl.cli.options import …`` loads only the
options; :func:`main` imports the command line when it is called.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``agcctl`` command line (see :func:`agcctl.cli.app.main`)."""
    from agcctl.cli.app import main as run

    return run(argv)
