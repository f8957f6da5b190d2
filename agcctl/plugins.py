"""Plug-ins: modules from outside agcctl whose import registers RegD laws.

They are found the way python-can finds its interfaces (the ``can.interface`` entry points)
and loaded the way pytest loads its plug-ins (``pytest -p``), from three sources, in this
order:

1. every entry point of the group :data:`ENTRY_POINT_GROUP` (``agcctl.laws``) of the
   installed distributions, by entry-point name: each names a module, or an object of one
   (``module:attribute``), whose import registers laws;
2. the modules listed in the environment variable :data:`ENVIRONMENT_VARIABLE`
   (``AGCCTL_PLUGINS=mod1,mod2``);
3. the modules of the ``agcctl`` command's global ``-p MODULE`` options, in order
   (``-p no:NAME`` skips the entry point NAME instead).

The command loads them before it builds its parser, so ``--controller`` and ``agcctl
laws`` know their laws; a library user calls :func:`load_plugins`. A plug-in that cannot
be imported is one line naming the module and where it was named (:class:`PluginError`).
Where each law came from is kept for ``agcctl laws`` (:func:`law_origin`).
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback
from collections.abc import Callable, Iterable, Sequence
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path

from agcctl.errors import PluginError

__all__ = ["ENTRY_POINT_GROUP", "ENVIRONMENT_VARIABLE", "SKIP_PREFIX", "command_line_plugins",
           "law_origin", "load_entry_points", "load_module", "load_plugins", "loaded_modules"]

ENTRY_POINT_GROUP = "agcctl.laws"
"""Entry-point group of the installed packages' laws: ``name = "module"`` or
``name = "module:object"``, imported for the laws it registers."""

ENVIRONMENT_VARIABLE = "AGCCTL_PLUGINS"
"""Environment variable naming plug-in modules, separated by commas."""

SKIP_PREFIX = "no:"
"""``-p no:NAME`` skips the entry point NAME of :data:`ENTRY_POINT_GROUP` (as in pytest)."""

_ORIGINS: dict[str, tuple[type, str]] = {}
"""Each law loaded by this module, by name: its class and where it came from."""

_MODULES: dict[str, str] = {}
"""Each module this module imported, with where it was named, in order (:func:`loaded_modules`)."""

_IMPORT_MACHINERY = (str(Path(importlib.__file__).parent), __file__)

_NOT_FOUND = ("install it, or put its folder on PYTHONPATH; expected a module name such as "
              "my_laws, not a file")


def law_origin(name: str) -> str:
    """Where the registered law ``name`` came from, in words.

    Returns:
        ``built-in``, ``entry point NAME from DIST VERSION``, ``-p MODULE``,
        ``AGCCTL_PLUGINS (MODULE)``, or ``module MODULE`` for a law registered by code that
        imported it otherwise (a script, a notebook).

    Raises:
        KeyError: If no law of that name is registered.

    """
    from agcctl.controllers.registry import LAWS, built_in  # numba: loaded where laws are

    cls = LAWS[name]
    loaded, origin = _ORIGINS.get(name, (None, ""))
    if loaded is cls:
        return origin
    return "built-in" if built_in(cls) else f"module {cls.__module__}"


def _where(exc: BaseException) -> str:
    """`` (FILE, line N)`` of the innermost frame outside the import machinery, or ""."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if not f.filename.startswith(("<", *_IMPORT_MACHINERY))]
    return f" ({frames[-1].filename}, line {frames[-1].lineno})" if frames else ""


def _reason(exc: Exception, module: str, missing: str) -> str:
    """Why importing ``module`` failed, on one line; ``missing`` is said if it does not exist."""
    if isinstance(exc, ModuleNotFoundError) and exc.name == module.split(".")[0]:
        return f"no module named {exc.name!r} ({missing})"
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}{': ' + text if text else ''}{_where(exc)}"


def loaded_modules() -> list[tuple[str, str]]:
    """The plug-in modules loaded so far, each with where it was named, in loading order.

    A worker process that runs a law (:mod:`agcctl.parallel` spawns fresh interpreters)
    loads the same modules with :func:`load_module`, so it knows the same laws. A module
    since removed from ``sys.modules`` is left out.
    """
    return [(module, origin) for module, origin in _MODULES.items() if module in sys.modules]


def _registering(module: str, origin: str, load: Callable[[], object]) -> list[str]:
    """Run ``load``, which imports ``module``; record ``origin`` for the laws it registered.

    Returns:
        The names of those laws.

    """
    from agcctl.controllers.registry import LAWS

    before = set(LAWS)
    load()
    _MODULES.setdefault(module, origin)
    new = [name for name in LAWS if name not in before]
    for name in new:
        _ORIGINS[name] = (LAWS[name], origin)
    return new


def load_module(module: str, origin: str | None = None) -> list[str]:
    """Import one plug-in module for the laws it registers.

    Args:
        module: A dotted module name, importable from ``sys.path``.
        origin: Where it was named, for :func:`law_origin` and the message
            (default ``-p MODULE``).

    Returns:
        The names of the laws its import registered (none if it was imported before).

    Raises:
        PluginError: ``ORIGIN: cannot import MODULE: WHY`` if the name is not a module name
            or importing it fails, whatever the exception.

    """
    origin = origin or f"-p {module}"
    if not all(part.isidentifier() for part in module.split(".")):
        raise PluginError(f"{origin}: {module!r} is not a module name; expected a dotted "
                          "module name such as my_laws (its folder on PYTHONPATH)")
    try:
        return _registering(module, origin, lambda: importlib.import_module(module))
    except Exception as exc:  # any failure of a plug-in's import is the plug-in's: one line
        raise PluginError(f"{origin}: cannot import {module}: "
                          f"{_reason(exc, module, _NOT_FOUND)}") from exc


def _distribution(entry: EntryPoint) -> str:
    """``NAME VERSION`` of the distribution that declares ``entry``."""
    dist = entry.dist
    return f"{dist.name} {dist.version}" if dist is not None else "an unknown distribution"


def load_entry_points(skip: Iterable[str] = ()) -> list[str]:
    """Load every entry point of :data:`ENTRY_POINT_GROUP`, in the order of their names.

    Args:
        skip: Names of entry points not to load.

    Returns:
        The names of the laws they registered.

    Raises:
        PluginError: ``entry point NAME = 'VALUE' (agcctl.laws of DIST): cannot import: WHY
            (skip it with -p no:NAME)`` for the first one that cannot be loaded.

    """
    skipped = set(skip)
    laws: list[str] = []
    for entry in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        if entry.name in skipped:
            continue
        dist = _distribution(entry)
        try:
            laws += _registering(entry.module, f"entry point {entry.name} from {dist}",
                                 entry.load)
        except Exception as exc:  # any failure of a plug-in's import is the plug-in's
            reason = _reason(exc, entry.module, "its distribution is broken: reinstall it")
            raise PluginError(
                f"entry point {entry.name} = {entry.value!r} ({ENTRY_POINT_GROUP} of {dist}): "
                f"cannot import {entry.module}: {reason} (skip it with "
                f"-p {SKIP_PREFIX}{entry.name})") from exc
    return laws


def _environment_modules() -> list[str]:
    text = os.environ.get(ENVIRONMENT_VARIABLE, "")
    return [item.strip() for item in text.split(",") if item.strip()]


def load_plugins(modules: Sequence[str] = (), *, entry_points: bool = True,
                 environment: bool = True) -> list[str]:
    """Load the plug-ins the ``agcctl`` command loads: entry points, ``AGCCTL_PLUGINS``, ``-p``.

    Loading is idempotent: a module imported before registers nothing again.

    Args:
        modules: Module names, as given to ``-p`` (``no:NAME`` skips the entry point NAME).
        entry_points: Load the :data:`ENTRY_POINT_GROUP` entry points.
        environment: Load the modules of :data:`ENVIRONMENT_VARIABLE`.

    Returns:
        The names of the laws this call registered, in registration order.

    Raises:
        PluginError: One line naming the first module or entry point that cannot be
            imported, and where it was named.

    """
    skip = [m.removeprefix(SKIP_PREFIX) for m in modules if m.startswith(SKIP_PREFIX)]
    laws = load_entry_points(skip) if entry_points else []
    if environment:
        named = os.environ.get(ENVIRONMENT_VARIABLE, "")
        for module in _environment_modules():
            laws += load_module(module, f"{ENVIRONMENT_VARIABLE}={named} ({module})")
    for module in modules:
        if not module.startswith(SKIP_PREFIX):
            laws += load_module(module)
    return laws


def command_line_plugins(argv: Sequence[str]) -> list[str]:
    """The values of the global ``-p MODULE`` options of an ``agcctl`` command line.

    Only the options before the subcommand count (``-p MODULE``, ``-pMODULE``), as they are
    the global ones; a ``-p`` without a value is left to the parser to refuse.

    Args:
        argv: The arguments, without the program name.

    Returns:
        The modules, in order.

    """
    found: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args) and args[i].startswith("-"):
        arg = args[i]
        if arg == "-p":
            if i + 1 < len(args):
                found.append(args[i + 1])
            i += 2
            continue
        if arg.startswith("-p") and not arg.startswith("--"):
            found.append(arg[2:].removeprefix("="))
        i += 1
    return found
