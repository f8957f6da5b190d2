"""The hindsight MPC run closed-loop on the true nonlinear plant, its metrics and regrets."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from agcctl.config import Config
from agcctl.controllers import Observation, build_controller
from agcctl.controllers.registry import LAWS
from agcctl.errors import AgcctlError
from agcctl.metrics import ace2_mean, e2_mean
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc.controller import MpcController, MpcStats
from agcctl.mpc.forecast import Forecast, HindsightForecast
from agcctl.sim.simulate import SimResult, simulate, simulate_reference

__all__ = ["BASELINES", "REGRET_UNDEFINED", "MpcRun", "objective", "reference_warning",
           "regret", "regrets", "replay_ticks", "rival_regrets", "rivals_on", "series_objective",
           "simulate_mpc"]

BASELINES = tuple(LAWS)
"""The causal controllers an MPC run is compared with."""


@dataclass
class MpcRun:
    """One MPC replay.

    Attributes:
        result: Tick series and final states (as from :func:`agcctl.sim.simulate.simulate`).
        stats: Counters and timings of the controller.
        soc_weight: w_e of the objective.
        energy_mwh: BES energy E (for e = S − E/2).
        state: The initial loop state.
    """

    result: SimResult
    stats: MpcStats
    soc_weight: float
    energy_mwh: float
    state: PlantState

    @property
    def objective(self) -> float:
        """J = mean P_ace² + w_e · mean e² over the run (MW²)."""
        return objective(self.result, self.soc_weight, self.energy_mwh)


def objective(result: SimResult, soc_weight: float, energy_mwh: float) -> float:
    """J = mean P_ace² + w_e · mean e² of a run (MW²), e = S − E/2."""
    return series_objective(result["p_ace"], result["soc"], soc_weight, energy_mwh)


def series_objective(p_ace: np.ndarray, soc: np.ndarray, soc_weight: float,
                     energy_mwh: float) -> float:
    """J = mean P_ace² + w_e · mean e² of tick series (MW²), e = S − E/2."""
    return ace2_mean(p_ace) + soc_weight * e2_mean(soc, energy_mwh)


class _Progress:
    """A controller wrapper that advances a progress bar once per tick."""

    def __init__(self, controller: MpcController, bar: tqdm) -> None:
        self._controller = controller
        self._bar = bar
        self.name = controller.name

    def reset(self, state=None) -> None:
        self._controller.reset(state)

    def state(self) -> dict[str, float]:
        return self._controller.state()

    def step(self, obs: Observation) -> tuple[float, float]:
        out = self._controller.step(obs)
        self._bar.update(1)
        return out


def replay_ticks(cfg: Config, n_data: int, n_ticks: int | None = None) -> int:
    """Number of ticks a replay on ``n_data`` ticks of ACE can cover with the horizon.

    Args:
        cfg: Configuration (``mpc.horizon_ticks`` = N).
        n_data: Length of the ACE series.
        n_ticks: Ticks asked for; None means as many as the data allow (n_data − N).

    Raises:
        AgcctlError: If the data cannot cover ``n_ticks`` plus the horizon.
    """
    n_max = n_data - cfg.mpc.horizon_ticks
    n = n_max if n_ticks is None else n_ticks
    if n < 1 or n > n_max:
        raise AgcctlError(
            f"MPC replay of {n} ticks with a {cfg.mpc.horizon_ticks}-tick horizon needs "
            f"{n + cfg.mpc.horizon_ticks} ticks of ACE, but the data have {n_data}")
    return n


def simulate_mpc(cfg: Config, w: np.ndarray, n_ticks: int | None = None, *,
                 soc_weight: float | None = None, state: PlantState | None = None,
                 progress: bool = False, forecast: Forecast | None = None) -> MpcRun:
    """Replay the MPC in closed loop on the true nonlinear plant.

    The loop is :func:`agcctl.sim.simulate.simulate_reference` (the plant's own step
    functions); the MPC reads ``w`` ahead as its forecast, or plans on ``forecast``.

    Args:
        cfg: Configuration.
        w: Uncorrected ACE (MW); the replay covers ticks 0 … n_ticks − 1 and, with the
            hindsight forecast, reads up to tick n_ticks − 1 + N.
        n_ticks: Ticks to replay; None means ``len(w) − N`` (``len(w)`` with a causal
            forecast).
        soc_weight: w_e; None means :func:`~agcctl.mpc.controller.soc_weight_of` ``(cfg)``.
        state: Initial loop state; None means :meth:`PlantState.from_config`.
        progress: Show a progress bar on stderr.
        forecast: A causal forecast (:mod:`agcctl.mpc.forecast`); None: hindsight (``w``).

    Returns:
        The run.

    Raises:
        AgcctlError: On bad input: data too short for the horizon, NaN in ``w``, w_e < 0,
            an initial SoC outside its bounds.
    """
    hindsight = HindsightForecast(w)
    if forecast is None:
        forecast = hindsight
        n = replay_ticks(cfg, len(hindsight), n_ticks)
    else:
        n = len(hindsight) if n_ticks is None else n_ticks
        if not 1 <= n <= len(hindsight):
            raise AgcctlError(f"MPC replay of {n} ticks needs {n} ticks of ACE, but the data "
                              f"have {len(hindsight)}")
    state = state or PlantState.from_config(cfg)
    controller = MpcController(cfg, forecast, soc_weight)
    controller.reset({"setpoint": state.setpoint})
    plant = Plant.from_config(cfg)
    with tqdm(total=n, desc="mpc", unit="tick", disable=not progress, smoothing=0.05) as bar:
        result = simulate_reference(_Progress(controller, bar), hindsight.w[:n], plant, state)
    return MpcRun(result, controller.stats, controller.model.soc_weight, cfg.bes.energy_mwh,
                  state)


def regrets(cfg: Config, w: np.ndarray, run: MpcRun,
            controllers: tuple[str, ...] = BASELINES,
            table: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """Run causal controllers on the same ticks and state; their J and regret vs the MPC.

    Args:
        cfg: Configuration (the controllers as built by
            :func:`agcctl.controllers.build_controller`).
        w: The uncorrected ACE of the MPC run (only its first ``len(run.result)`` ticks
            are used).
        run: The MPC run.
        controllers: Controller names.
        table: f_SoC table of the lookup controller; None means its configured source.

    Returns:
        Per controller: ``ace2_mean``, ``e2_mean``, ``objective`` J and
        ``regret`` = (J − J_mpc) / J_mpc.
    """
    return rival_regrets(w, run, {name: (cfg, name, table if name == "lookup" else None)
                                  for name in controllers})


def rival_regrets(w: np.ndarray, run: MpcRun,
                  rivals: Mapping[str, tuple[Config, str, np.ndarray | None]]
                  ) -> dict[str, dict[str, float]]:
    """:func:`regrets` of controllers that each have their own configuration.

    Args:
        w: The uncorrected ACE of the MPC run.
        run: The MPC run.
        rivals: By the name to report: (configuration, controller name, f_SoC table or
            None), each of the same plant as the MPC's (a table row's causal columns).

    Returns:
        By name, as :func:`regrets`; J with the MPC run's w_e.
    """
    return rivals_on(w, len(run.result), run.state, run.soc_weight, run.energy_mwh,
                     run.objective, rivals)


def rivals_on(w: np.ndarray, n_ticks: int, state: PlantState, soc_weight: float,
              energy_mwh: float, mpc_objective_mw2: float,
              rivals: Mapping[str, tuple[Config, str, np.ndarray | None]]
              ) -> dict[str, dict[str, float]]:
    """:func:`rival_regrets` against an MPC J of ``n_ticks`` ticks from ``state``.

    Args:
        w: Uncorrected ACE (only its first ``n_ticks`` ticks are used).
        n_ticks: Ticks of the MPC's run.
        state: Its initial loop state.
        soc_weight: w_e of J.
        energy_mwh: BES energy E (for e = S − E/2).
        mpc_objective_mw2: The MPC's J (MW²).
        rivals: As :func:`rival_regrets`.

    Returns:
        As :func:`rival_regrets`.
    """
    out = {}
    for label, (cfg, name, table) in rivals.items():
        controller = build_controller(cfg, name, table)
        result = simulate(controller, np.asarray(w)[:n_ticks], Plant.from_config(cfg), state)
        j = objective(result, soc_weight, energy_mwh)
        out[label] = {"ace2_mean": ace2_mean(result["p_ace"]),
                      "e2_mean": e2_mean(result["soc"], energy_mwh), "objective": j,
                      "regret": regret(j, mpc_objective_mw2)}
    return out


REGRET_UNDEFINED = ("undefined: the MPC's J is 0 (no ACE and the SoC at E/2 throughout) and "
                    "this controller's is not")
"""Why a regret is null in a metrics file (:func:`regret` is then infinite)."""


def regret(objective_mw2: float, mpc_objective_mw2: float) -> float:
    """(J − J_mpc) / J_mpc; 0 where both are 0, infinite where only J_mpc is."""
    if mpc_objective_mw2 == 0:
        return 0.0 if objective_mw2 == 0 else math.inf
    return (objective_mw2 - mpc_objective_mw2) / mpc_objective_mw2


def reference_warning(cfg: Config, objective_mw2: float, rivals: dict[str, float],
                  counts: dict[str, float], ticks: int) -> str | None:
    """Why an MPC run's J is not what is left to gain, in one line; None when nothing says so.

    The MPC reference is no proven bound: a causal controller can beat it where its model
    leaves something out (the generator deadband after the next tick) or on a span short
    against its horizon.

    Two things show it: moves that were fallbacks after failed solves (J then holds PJM's
    or stale plans' moves), and a causal controller with a lower J on the same ticks.

    Args:
        cfg: Configuration of the run (for the generator deadband named in the text).
        objective_mw2: The MPC's J (MW²).
        rivals: J of each causal controller run on the same ticks (MW²), by name.
        counts: The controller's counters (``fallback_plan_moves``, ``fallback_pjm_moves``).
        ticks: Ticks replayed.

    Returns:
        The warning's text (without a prefix), or None.
    """
    plan, pjm = counts.get("fallback_plan_moves", 0), counts.get("fallback_pjm_moves", 0)
    if plan + pjm:
        return (f"{plan + pjm:.0f} of {ticks:,} moves were fallbacks after failed solves (the "
                f"last good plan's {plan:.0f}, PJM's {pjm:.0f}): J is not the MPC "
                "reference's, nor are the regrets measured against it (docs/mpc.md, 'Fallback "
                "and counters')")
    better = [f"{name} (J = {j:.6g})" for name, j in rivals.items() if j < objective_mw2]
    if not better:
        return None
    deadband = Plant.from_config(cfg).gen.deadband_mw
    return (f"{', '.join(better)} beat the MPC reference (J = {objective_mw2:.6g} MW²) on these "
            f"{ticks:,} ticks: here it is no bound, and the regrets are not what is left to gain. "
            f"Known causes: ACE moves of the size of the generator deadband ({deadband:g} MW), "
            "which the plan leaves out after the next tick, and a span short against the "
            "horizon, whose plan may give up its first ticks for later ones (docs/mpc.md, "
            "'When the MPC is no bound')")

