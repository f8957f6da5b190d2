"""Calling compiled (numba) functions from the Python loops without per-call type dispatch.

A numba dispatcher called from Python works out the numba type of every argument on every
call. For a NamedTuple of parameters that costs several times the function's own work
(about 4 µs against 1 µs on a desktop CPU; 50 µs against 15 µs in the QEMU guest). The
runtime's loops call the same few functions with the same argument types every tick, so
they call the compiled overload's entry point instead: the same machine code, without the
dispatch.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["entry_point"]


def entry_point(dispatcher, *args) -> Callable:
    """The compiled entry point of ``dispatcher`` for the argument types of ``args``.

    Args:
        dispatcher: A ``numba.njit`` function.
        *args: Example arguments with the types of every later call (the overload is
            compiled, or loaded from the cache, by calling the dispatcher with them once).

    Returns:
        A callable that runs that overload directly; it must only be given arguments of the
        same types.

    """
    dispatcher(*args)
    types = tuple(dispatcher.typeof_pyval(a) for a in args)
    return dispatcher.overloads[types].entry_point
