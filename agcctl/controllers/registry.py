"""The registry of RegD laws: one entry per law, read wherever a law is chosen or run.

A law is an :class:`~agcctl.controllers.base.AgcController` subclass that names itself
(``name``), its compiled law function (``law``), the NamedTuple type of its parameters
(``params_type``), its internal states (``state_names``, at most :data:`LAW_SLOTS`), the
config section of its parameters (``config_type``, read as ``[name]``) and how it is built
from a configuration (``from_config(cfg, agc, table=None)``). Decorating the class with
:func:`register_law` is all it takes for :func:`build_controller`, the command line's
``--controller``, both simulators, the compiled loop and the real-time replay to run it (the
way python-can's ``BACKENDS`` maps an interface name to a bus class). A law from another
package is loaded by :mod:`agcctl.plugins`.

The compiled loop dispatches on the type of the law's parameters: :func:`apply_law` is
resolved, while the loop is compiled, to the law registered for that type, so each law gets
its own specialization of the loop with the law inlined. The values are arguments of that
loop: every configuration of one law (its gains) runs in the same compiled loop.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba.core.errors import TypingError
from numba.extending import overload

from agcctl.config import LAW_SECTIONS, Config, declare_law_section
from agcctl.controllers.base import AgcController
from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant

__all__ = ["LAWS", "LAW_SLOTS", "apply_law", "build_controller", "built_in", "get_law",
           "register_law", "unregister_law"]

LAW_SLOTS = 2
"""Internal states a law may have (``s0``, ``s1`` of the compiled loop's state)."""

LAWS: dict[str, type[AgcController]] = {}
"""The registered laws by name, in registration order (the built-in ones first)."""

_BY_PARAMS: dict[type, Callable] = {}


def register_law(cls: type[AgcController]) -> type[AgcController]:
    """Register a RegD law (use as a class decorator).

    Args:
        cls: The law's controller class.

    Returns:
        ``cls``, unchanged.

    A parameter type belongs to one law function: a second law may share it only if it runs
    the same function (a subclass registered under another name, with a section of its
    own). One law has one parameter type and any number of value sets, one per config.

    Raises:
        ValueError: If the name is taken or not an identifier, the parameter type is not a
            NamedTuple or is another law function's, the law is not a compiled (numba)
            function, it has more than :data:`LAW_SLOTS` states, or its ``config_type`` is
            not a section :func:`agcctl.config.declare_law_section` accepts.

    """
    name, params_type = cls.name, cls.params_type
    if not isinstance(name, str) or not name.isidentifier() or name in LAWS:
        raise ValueError(f"law name {name!r} is not an identifier or is already registered")
    if not (isinstance(params_type, type) and issubclass(params_type, tuple)
            and hasattr(params_type, "_fields")):
        raise ValueError(f"law {name!r}: params_type must be a NamedTuple class, "
                         f"got {params_type!r}")
    if not hasattr(cls.law, "py_func"):
        raise ValueError(f"law {name!r}: law must be a numba.njit function")
    if _BY_PARAMS.get(params_type, cls.law) is not cls.law:
        owner = next((law.name for law in LAWS.values() if law.params_type is params_type),
                     "another")
        raise ValueError(f"law {name!r}: params_type {params_type.__name__} is the parameter "
                         f"type of law {owner!r}, which runs another law function")
    if len(cls.state_names) > LAW_SLOTS:
        raise ValueError(f"law {name!r}: {len(cls.state_names)} states, at most {LAW_SLOTS}")
    if cls.config_type is not None:
        declare_law_section(name, cls.config_type)
    LAWS[name] = cls
    _BY_PARAMS[params_type] = cls.law
    return cls


def unregister_law(name: str) -> type[AgcController]:
    """Remove a law registered from outside the package, with its config section.

    For a notebook that runs the cell defining a law again (a name is registered once),
    and for tests.

    Args:
        name: The law's name.

    Returns:
        The law's class.

    Raises:
        AgcctlError: If no such law is registered.
        ValueError: If it is a built-in law.

    """
    cls = get_law(name)
    if built_in(cls):
        raise ValueError(f"law {name!r} is built in; it cannot be unregistered")
    del LAWS[name]
    if all(law.params_type is not cls.params_type for law in LAWS.values()):
        _BY_PARAMS.pop(cls.params_type, None)
    LAW_SECTIONS.pop(name, None)
    return cls


def get_law(name: str) -> type[AgcController]:
    """The law registered under ``name``.

    Raises:
        AgcctlError: If there is none.

    """
    if name not in LAWS:
        raise AgcctlError(f"unknown controller {name!r}; expected one of {', '.join(LAWS)}")
    return LAWS[name]


def build_controller(cfg: Config, name: str, table: np.ndarray | None = None) -> AgcController:
    """Build a registered controller by name, with the plant's RegA path.

    Args:
        cfg: Configuration.
        name: A registered law (:data:`LAWS`): ``pjm``, ``lqr``, ``lookup`` or one
            registered by the user.
        table: Optional f_SoC table for ``lookup`` (overrides ``lookup.fsoc_file``); a law
            without a table refuses one.

    Returns:
        The controller, reset to zero internal state.

    Raises:
        AgcctlError: If the name is unknown, or a table is given to a law without one.

    """
    return get_law(name).from_config(cfg, Plant.from_config(cfg).agc, table)


def built_in(cls: type[AgcController]) -> bool:
    """Whether a law is part of this package (its compiled loop is then cached on disk).

    A law from elsewhere runs in a loop compiled in each process: the disk cache is keyed on
    this package's source only, and its index must not name modules another process may
    not be able to import.
    """
    return cls.__module__.split(".")[0] == __name__.split(".")[0]


def apply_law(params: tuple, p_ace: float, integral: float, soc: float, rega: float,
              p_agc: float, s0: float, s1: float, table: np.ndarray
              ) -> tuple[float, float, float]:
    """Run the law registered for the type of ``params``: ``(RegD[k], s0, s1)``.

    Args:
        params: The law's parameters (their type selects the law).
        p_ace: P_ace[k] (MW).
        integral: I[k].
        soc: S[k] (MWh).
        rega: RegA[k] (MW).
        p_agc: P_agc[k] (MW).
        s0: The law's first state.
        s1: The law's second state.
        table: The law's table (a placeholder for laws without one).

    Returns:
        RegD[k] (MW) and the law's states after the tick.

    """
    return _BY_PARAMS[type(params)](p_ace, integral, soc, rega, p_agc, s0, s1, params, table)


@overload(apply_law)
def _apply_law_compiled(params, p_ace, integral, soc, rega, p_agc, s0, s1, table):
    law = _BY_PARAMS.get(getattr(params, "instance_class", None))
    if law is None:
        raise TypingError(f"no RegD law is registered for parameters of type {params}")

    def impl(params, p_ace, integral, soc, rega, p_agc, s0, s1, table):
        return law(p_ace, integral, soc, rega, p_agc, s0, s1, params, table)

    return impl
