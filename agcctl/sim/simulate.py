"""Closed-loop simulation: a reference path over controller objects and a compiled fast path.

Both run the tick of :mod:`agcctl.model.loop` (docs/model.md, 'Tick order'):

1. observe P_ace[k] = w[k] + Pg[k] + Pe[k], I[k], S[k];
2. the controller computes RegA[k], RegD[k];
3. the plant gives Pg[k+1] from RegA[k] and Pe[k+1], S[k+1] from RegD[k], S[k];
4. the anti-windup integrator gives I[k+1].

The compiled path runs any registered law (:mod:`agcctl.controllers.registry`); the
reference path runs any object that follows the controller protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pandas as pd

from agcctl.controllers import Controller, Observation
from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import LAWS, built_in
from agcctl.errors import AgcctlError
from agcctl.model.agc import measure
from agcctl.model.loop import PLANT_STATE, Plant, PlantState, check_rega_path, settle
from agcctl.model.plant import bes_step
from agcctl.series import ace_series
from agcctl.sim.compiled import COLUMNS, STATE, closed_loop, closed_loop_uncached

__all__ = ["Quantization", "SimResult", "compiled", "simulate", "simulate_fast",
           "simulate_reference"]


@dataclass
class SimResult:
    """Tick series of one run and the state after its last tick.

    Attributes:
        data: Float64 array of shape (8, n); rows are :data:`agcctl.sim.compiled.COLUMNS`.
        final: Loop state after the last tick.
        controller_state: The controller's internal states after the last tick.
        dt_s: Tick length (s).

    """

    data: np.ndarray
    final: PlantState
    controller_state: dict[str, float]
    dt_s: float

    def __getitem__(self, name: str) -> np.ndarray:
        """Return one series by column name (a view, not a copy)."""
        return self.data[COLUMNS.index(name)]

    def __len__(self) -> int:
        return self.data.shape[1]

    def frame(self, start: pd.Timestamp | None = None) -> pd.DataFrame:
        """Return the series as a DataFrame, indexed by tick or by timestamp from ``start``."""
        n = len(self)
        index = (pd.RangeIndex(n, name="tick") if start is None else
                 pd.date_range(start, periods=n, freq=pd.Timedelta(seconds=self.dt_s),
                               name="timestamp"))
        return pd.DataFrame({c: self.data[i] for i, c in enumerate(COLUMNS)}, index=index)


def _series(n: int) -> np.ndarray:
    """The (8, n) output of a run, uninitialized: both loops write every tick's column."""
    return np.empty((len(COLUMNS), n))


def _checked(out: np.ndarray) -> np.ndarray:
    """The output of a run, refused if any value is not finite.

    Raises:
        AgcctlError: Naming the series and the first tick.
    """
    bad = ~np.isfinite(out)
    if bad.any():
        row, tick = (int(i[0]) for i in np.nonzero(bad))
        raise AgcctlError(
            f"simulation: {COLUMNS[row]} is {out[row, tick]} at tick {tick}; the loop left "
            "the range of finite numbers (check the controller's gains in the config)")
    return out


class Quantization(Protocol):
    """Rounding of the values that travel between the controller and the BES.

    The real-time runtime sends RegD to the BES in a CAN frame and reads Pe and SoC back
    from one (``runtime.messages.FrameQuantization`` implements this from the DBC file).
    """

    def regd(self, value: float) -> float:
        """RegD as the BES receives it (MW)."""

    def pe(self, value: float) -> float:
        """Delivered power as the controller receives it (MW)."""

    def soc(self, value: float) -> float:
        """State of charge as the controller receives it (MWh)."""


def simulate_reference(controller: Controller, w: np.ndarray, plant: Plant,
                       state: PlantState, quantize: Quantization | None = None) -> SimResult:
    """Run the loop in Python, calling ``controller.step`` once per tick.

    Works with any object that follows the :class:`~agcctl.controllers.Controller`
    protocol. The controller is used from its current internal state (call ``reset``
    first for a fresh run).

    With ``quantize``, the loop computes what a lock-step replay over the CAN message set
    computes: the BES runs on ``quantize.regd(RegD)`` (which is also the RegD of the
    series and of the integrator) and the controller observes ``quantize.pe(Pe)`` and
    ``quantize.soc(S)``. The series then hold the observed Pe and S; ``final`` holds the
    plant's own Pe and S, so a run continued from it continues the same replay.

    Args:
        controller: The controller.
        w: Uncorrected ACE per tick (MW).
        plant: Plant parameters.
        state: Initial loop state.
        quantize: Rounding of RegD, Pe and S between controller and BES; None for none.

    Returns:
        The tick series and final states.

    """
    check_rega_path(controller, plant)
    w = ace_series(w, "uncorrected ACE")
    out = _series(w.shape[0])
    pg, setpoint, pe, soc, integral, seen = (state.pg, state.setpoint, state.pe, state.soc,
                                             state.integral, state.ace_seen)
    q_regd, q_pe, q_soc = ((quantize.regd, quantize.pe, quantize.soc) if quantize
                           else (_same, _same, _same))
    pe_seen, soc_seen = q_pe(pe), q_soc(soc)
    for k in range(w.shape[0]):
        p_ace = w[k] + pg + pe_seen
        seen = measure(p_ace, seen, plant.agc)
        rega, regd = controller.step(Observation(seen, integral, soc_seen, pg, pe_seen))
        regd = q_regd(regd)
        out[:, k] = (w[k], p_ace, rega, regd, pg, pe_seen, soc_seen, integral)
        pe, soc = bes_step(soc, pe, regd, plant.bes)
        pe_seen, soc_seen = q_pe(pe), q_soc(soc)
        pg, setpoint, integral = settle(pg, setpoint, integral, seen, rega, regd, pe_seen,
                                        plant)
    return SimResult(_checked(out), PlantState(pg, setpoint, pe, soc, integral, seen),
                     controller.state(), plant.dt_s)


def _same(value: float) -> float:
    return value


def compiled(controller: object) -> bool:
    """Whether the compiled path runs ``controller``: an instance of a registered law."""
    return isinstance(controller, AgcController) and LAWS.get(controller.name) is type(
        controller)


def simulate_fast(controller: AgcController, w: np.ndarray, plant: Plant,
                  state: PlantState) -> SimResult:
    """Run the loop in the compiled kernel for a built-in controller.

    Gives the same series as :func:`simulate_reference` for the same controller and
    inputs. The controller's internal states are read at the start and updated at the
    end, as if it had been stepped tick by tick.

    Args:
        controller: An instance of a registered law (:func:`compiled`).
        w: Uncorrected ACE per tick (MW).
        plant: Plant parameters.
        state: Initial loop state.

    Returns:
        The tick series and final states.

    Raises:
        TypeError: For a controller the kernel does not implement.

    """
    if not compiled(controller):
        raise TypeError(f"no compiled path for {type(controller).__name__}; "
                        "use simulate_reference")
    check_rega_path(controller, plant)
    w = ace_series(w, "uncorrected ACE")
    out = _series(w.shape[0])
    names = type(controller).state_names
    cs = controller.state()
    n = len(PLANT_STATE)
    loop_state = np.zeros(len(STATE))
    loop_state[:n] = state.as_array()
    loop_state[n] = cs["rega"]
    loop_state[n + 1:n + 1 + len(names)] = [cs[name] for name in names]
    kernel = closed_loop if built_in(type(controller)) else closed_loop_uncached
    probe = kernel(w, plant, controller.params, controller.table, loop_state, out)
    if probe != 0.0:  # a value may not be finite: look at each (a pass over the series)
        _checked(out)
    controller.reset({"rega": loop_state[n], **dict(zip(names, loop_state[n + 1:]))})
    return SimResult(out, PlantState(*loop_state[:n]), controller.state(), plant.dt_s)


def simulate(controller: Controller, w: np.ndarray, plant: Plant,
             state: PlantState, *, fast: bool = True,
             quantize: Quantization | None = None) -> SimResult:
    """Simulate a closed loop, on the compiled path where one exists.

    Args:
        controller: Any controller; registered laws run compiled when ``fast``.
        w: Uncorrected ACE per tick (MW).
        plant: Plant parameters.
        state: Initial loop state.
        fast: Use the compiled path for built-in controllers.
        quantize: Rounding between controller and BES (see :func:`simulate_reference`);
            a quantized run always takes the reference path.

    Returns:
        The tick series and final states.

    """
    if fast and quantize is None and compiled(controller):
        return simulate_fast(controller, w, plant, state)
    return simulate_reference(controller, w, plant, state, quantize)
