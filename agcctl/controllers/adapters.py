"""Registered RegD laws made from a gain vector or a discrete ``control.StateSpace``.

A controller designed with python-control on the plant of
:func:`agcctl.model.statespace.plant_statespace` reads some of the plant outputs a law sees
(:data:`agcctl.model.statespace.LAW_INPUTS`: ``p_ace_seen``, ``integral``, ``soc``,
``rega``, ``p_agc``, named as the plant names them) and gives ``regd``. :func:`register_statespace`
turns it into a law registered with :func:`agcctl.controllers.registry.register_law`, so
``build_controller``, both simulators, the compiled loop, the replay and ``agcctl analyze``
run it like a built-in law; :func:`register_gains` does the same for a static gain
RegD = −Σ K_i·y_i.

The law, with y the inputs in deviations from the operating point (``soc`` about
``soc_fraction``·E, the others about 0) and s its states (at most
:data:`~agcctl.controllers.registry.LAW_SLOTS`)::

    RegD[k] = clip(C s[k] + D y[k], ±C_d),   s[k+1] = A s[k] + B y[k]

with C_d the BES power of the config the controller is built from. The coefficients travel
as the law's table (:data:`COEFFICIENTS` numbers), so one compiled law function serves
every adapted controller; each gets a parameter type of its own, as the registry asks.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import NamedTuple

import numba
import numpy as np

from agcctl.config import Config
from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import LAW_SLOTS, register_law
from agcctl.errors import AgcctlError
from agcctl.model.agc import AgcParams
from agcctl.model.plant import JIT, clip
from agcctl.model.statespace import LAW_INPUTS

__all__ = ["COEFFICIENTS", "register_gains", "register_statespace", "statespace_law"]

_N = len(LAW_INPUTS)
_B = LAW_SLOTS * LAW_SLOTS  # where B, C and D start in the table
_C = _B + LAW_SLOTS * _N
_D = _C + LAW_SLOTS
COEFFICIENTS = _D + _N
"""Length of the coefficient table: A (2×2), B (2×5), C (1×2), D (1×5), row by row."""


@numba.njit(**JIT)
def statespace_law(p_ace: float, integral: float, soc: float, rega: float, p_agc: float,
                   s0: float, s1: float, p: tuple, table: np.ndarray
                   ) -> tuple[float, float, float]:
    """RegD[k] = clip(C s + D y, ±C_d), s[k+1] = A s + B y (see the module doc).

    Args:
        p_ace: P̃_ace[k], the filtered ACE (MW).
        integral: I[k].
        soc: S[k] (MWh).
        rega: RegA[k] (MW).
        p_agc: P_agc[k] (MW).
        s0: The controller's first state.
        s1: Its second state.
        p: ``(soc_ref_mwh, regd_cap_mw)``.
        table: The :data:`COEFFICIENTS` coefficients.

    Returns:
        ``(RegD[k], s0[k+1], s1[k+1])``.

    """
    y = (p_ace, integral, soc - p[0], rega, p_agc)
    c = table
    regd = c[_C] * s0 + c[_C + 1] * s1
    next0 = c[0] * s0 + c[1] * s1
    next1 = c[2] * s0 + c[3] * s1
    for i in range(_N):
        regd += c[_D + i] * y[i]
        next0 += c[_B + i] * y[i]
        next1 += c[_B + _N + i] * y[i]
    return clip(regd, p[1]), next0, next1


def register_gains(name: str, gains: Mapping[str, float], soc_fraction: float = 0.5,
                   module: str | None = None) -> type[AgcController]:
    """Register the static law RegD = clip(−Σ K_i·y_i, ±C_d) under ``name``.

    Args:
        name: The law's name (``--controller NAME``).
        gains: K by plant output (:data:`~agcctl.model.statespace.LAW_INPUTS`); absent
            outputs have gain 0.
        soc_fraction: The SoC (fraction of E) ``soc`` is measured from.
        module: The module the law's class belongs to; default the caller's.

    Returns:
        The registered controller class.

    Raises:
        AgcctlError: If a gain names no law input or is not a finite number.

    """
    unknown = sorted(set(gains) - set(LAW_INPUTS))
    if unknown:
        raise AgcctlError(f"{name}: gain(s) on {', '.join(unknown)}: a law reads only "
                          f"{', '.join(LAW_INPUTS)}")
    d = -np.array([[float(gains.get(k, 0.0)) for k in LAW_INPUTS]])
    return _register(name, np.zeros((0, 0)), np.zeros((0, _N)), np.zeros((1, 0)), d, None,
                     soc_fraction, module or _caller_module())


def register_statespace(name: str, system, soc_fraction: float = 0.5,
                        module: str | None = None) -> type[AgcController]:
    """Register a discrete ``control.StateSpace`` controller as the law ``name``.

    Args:
        name: The law's name (``--controller NAME``).
        system: Discrete ``control.StateSpace`` with one output (``regd``), inputs named
            among :data:`~agcctl.model.statespace.LAW_INPUTS` and at most
            :data:`~agcctl.controllers.registry.LAW_SLOTS` states; its ``dt`` must be the
            tick Δ of the config it is built for (checked then).
        soc_fraction: The SoC (fraction of E) ``soc`` is measured from.
        module: The module the law's class belongs to; default the caller's.

    Returns:
        The registered controller class.

    Raises:
        AgcctlError: If the system is not discrete, has another output, an input no law
            reads, more states than a law may have, or coefficients that are not finite.

    """
    if not system.isdtime(strict=True):
        raise AgcctlError(f"{name}: the controller must be discrete (dt = the tick Δ)")
    if system.noutputs != 1:
        raise AgcctlError(f"{name}: the controller must have one output, regd; it has "
                          f"{system.noutputs}")
    inputs = list(system.input_labels)
    unknown = [k for k in inputs if k not in LAW_INPUTS]
    if unknown:
        raise AgcctlError(f"{name}: input(s) {', '.join(unknown)}: a law reads only "
                          f"{', '.join(LAW_INPUTS)} (name the inputs as the plant's outputs)")
    if system.nstates > LAW_SLOTS:
        raise AgcctlError(f"{name}: {system.nstates} states, a law has at most {LAW_SLOTS}")
    columns = [inputs.index(k) if k in inputs else None for k in LAW_INPUTS]

    def spread(m: np.ndarray) -> np.ndarray:
        """Columns in LAW_INPUTS order (zero for an input the controller does not read)."""
        out = np.zeros((m.shape[0], _N))
        for j, col in enumerate(columns):
            if col is not None:
                out[:, j] = m[:, col]
        return out

    a, b, c, d = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C,
                                                       system.D))
    return _register(name, a, spread(b), c, spread(d), float(system.dt), soc_fraction,
                     module or _caller_module())


def _caller_module() -> str:
    """The module that called the public function that called this one."""
    return sys._getframe(2).f_globals.get("__name__", "__main__")


def _register(name: str, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray,
              dt_s: float | None, soc_fraction: float, module: str) -> type[AgcController]:
    """Pack the coefficients and register a controller class of its own for them."""
    ns = a.shape[0]
    pa, pb, pc = (np.zeros((LAW_SLOTS, LAW_SLOTS)), np.zeros((LAW_SLOTS, _N)),
                  np.zeros((1, LAW_SLOTS)))
    pa[:ns, :ns], pb[:ns], pc[:, :ns] = a, b, c
    table = np.concatenate([pa.ravel(), pb.ravel(), pc.ravel(), d.ravel()])
    if table.size != COEFFICIENTS or not np.all(np.isfinite(table)):
        raise AgcctlError(f"{name}: the controller's coefficients are not finite numbers")
    params_type = NamedTuple(f"{name}_params", [("soc_ref_mwh", float),  # noqa: UP014
                                                ("regd_cap_mw", float)])
    params_type.__module__ = module

    def from_config(cls, cfg: Config, agc: AgcParams,
                    table_: np.ndarray | None = None) -> AgcController:
        """Build the law for ``cfg``: SoC reference, RegD clip C_d; its tick must be dt."""
        cls.refuse_table(table_)
        if dt_s is not None and dt_s != cfg.simulation.dt_s:
            raise AgcctlError(f"{name}: the controller's dt {dt_s:g} s is not the tick "
                              f"simulation.dt_s = {cfg.simulation.dt_s:g} s")
        params = params_type(soc_fraction * cfg.bes.energy_mwh, cfg.bes.power_mw)
        return cls(agc, params, table)

    cls = type(f"{name}_controller", (AgcController,), {
        "__module__": module, "__doc__": f"RegD law {name!r} adapted by agcctl.controllers."
        "adapters.", "name": name, "law": statespace_law, "params_type": params_type,
        "state_names": tuple(f"{name}_s{i}" for i in range(ns)),
        "from_config": classmethod(from_config)})
    return register_law(cls)
