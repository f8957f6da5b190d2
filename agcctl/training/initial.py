"""Window starts and initial states of the training windows (docs/training.md).

The states at each window start t0 come from one reference closed-loop run over the
training data, so that the SoC, the generator and the integrator at t0 are what the loop
actually had after the ACE that preceded t0: an empty battery coincides with the sustained
events that emptied it (the effect the paper sees below 10 % SoC).
"""

from __future__ import annotations

import numba
import numpy as np

from agcctl.config import Config
from agcctl.controllers.lookup import LookupParams
from agcctl.errors import TrainingError
from agcctl.model.loop import Plant, PlantState
from agcctl.model.plant import JIT
from agcctl.training.search import WINDOW_STATE, lookup_tick

__all__ = ["initial_states", "reference_states", "stratified_soc", "window_starts"]


@numba.njit(**JIT)
def reference_states(w: np.ndarray, initial: np.ndarray, gain: float, plant: Plant,
                     law: LookupParams) -> np.ndarray:
    """Loop state at the start of every tick of a run with the lookup law at a constant gain.

    Args:
        w: Uncorrected ACE (MW).
        initial: State at tick 0, rows :data:`~agcctl.training.search.WINDOW_STATE`.
        gain: Constant recharge gain (MW/MWh) of the reference run.
        plant: Plant parameters.
        law: Lookup law parameters.

    Returns:
        Array of shape (7, len(w)): column k is the state entering tick k.

    """
    out = np.empty((len(WINDOW_STATE), w.shape[0]))
    pg, setpoint, pe, soc, integral, seen, rega = (
        initial[0], initial[1], initial[2], initial[3], initial[4], initial[5], initial[6])
    for k in range(w.shape[0]):
        out[0, k], out[1, k], out[2, k], out[3, k] = pg, setpoint, pe, soc
        out[4, k], out[5, k], out[6, k] = integral, seen, rega
        _, pg, setpoint, pe, soc, integral, seen, rega = lookup_tick(
            w[k], pg, setpoint, pe, soc, integral, seen, rega, gain, plant, law)
    return out


def window_starts(n_ticks: int, window_ticks: int, stride: int) -> np.ndarray:
    """Window starts t0 = 0, s, 2s, … < n − T over a series of ``n_ticks`` ticks.

    A window needs T + 1 ticks (T commands and the state they lead to), so there are n − T
    starts at stride 1, the paper's t0 = 1 … H − T.

    Raises:
        TrainingError: If the series is shorter than one window.

    """
    if n_ticks < window_ticks + 1:
        raise TrainingError(
            f"training data has {n_ticks} ticks, shorter than one window of "
            f"training.window_ticks + 1 = {window_ticks + 1} ticks")
    return np.arange(0, n_ticks - window_ticks, stride, dtype=np.int64)


def stratified_soc(count: int, cfg: Config) -> np.ndarray:
    """SoC of the i-th window in the stratified sweep: centre of bin i mod N (MWh).

    Only bins whose centre lies within [S_min, S_max] are used, in increasing order.
    """
    bes = cfg.bes
    energy = bes.energy_mwh
    bins = cfg.lookup.bins
    centres = (np.arange(bins) + 0.5) * energy / bins
    usable = centres[(centres >= bes.soc_min_fraction * energy)
                     & (centres <= bes.soc_max_fraction * energy)]
    if usable.size == 0:
        raise TrainingError("no SoC bin centre lies within [bes.soc_min_fraction, "
                            "bes.soc_max_fraction]; use training.initial_soc = \"reference\"")
    return usable[np.arange(count) % usable.size]


def initial_states(w: np.ndarray, t0: np.ndarray, cfg: Config, plant: Plant,
                   law: LookupParams) -> np.ndarray:
    """Initial states of the windows (rows :data:`~agcctl.training.search.WINDOW_STATE`).

    Every state at t0 comes from one reference run over the whole training series: the
    closed loop with the lookup law at the constant gain ``training.reference_gain``, from
    the config's initial state. With ``training.initial_soc = "stratified"`` the SoC is then
    replaced by :func:`stratified_soc`.

    Args:
        w: Training ACE (MW).
        t0: Window starts.
        cfg: Configuration.
        plant: Plant parameters of ``cfg``.
        law: Lookup law parameters of ``cfg``.

    Returns:
        Array of shape (7, len(t0)).

    """
    start = PlantState.from_config(cfg)
    initial = np.append(start.as_array(), 0.0)  # the RegA filter starts at 0
    run = reference_states(w, initial, cfg.training.reference_gain, plant, law)
    states = np.ascontiguousarray(run[:, t0])
    if cfg.training.initial_soc == "stratified":
        states[WINDOW_STATE.index("soc")] = stratified_soc(t0.size, cfg)
    return states
