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
from agcctl.metrics import ace2_mean, e2_mean, fallback_validity
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc.controller import MpcController, MpcStats
from agcctl.mpc.error_bar import ErrorBar, error_pieces, with_replan
from agcctl.mpc.forecast import Forecast, HindsightForecast
from agcctl.sim.simulate import SimResult, simulate, simulate_reference
from agcctl.timebase import check_day_ticks

__all__ = ["BASELINES", "REGRET_UNDEFINED", "MpcRun", "column_error_bar", "reference_warning",
           "mpc_table_column", "objective", "regret", "regrets", "replay_ticks", "rival_regrets",
           "held_past_end", "simulate_mpc"]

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
    return ace2_mean(result["p_ace"]) + soc_weight * e2_mean(result["soc"], energy_mwh)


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
    n = len(run.result)
    j_mpc = run.objective
    out = {}
    for label, (cfg, name, table) in rivals.items():
        controller = build_controller(cfg, name, table)
        result = simulate(controller, np.asarray(w)[:n], Plant.from_config(cfg), run.state)
        j = objective(result, run.soc_weight, run.energy_mwh)
        out[label] = {"ace2_mean": ace2_mean(result["p_ace"]),
                      "e2_mean": e2_mean(result["soc"], run.energy_mwh), "objective": j,
                      "regret": regret(j, j_mpc)}
    return out


REGRET_UNDEFINED = ("undefined: the MPC's J is 0 (no ACE and the SoC at E/2 throughout) and "
                    "this controller's is not")
"""Why a regret is null in a metrics file (:func:`regret` is then infinite)."""


def regret(objective_mw2: float, mpc_objective_mw2: float) -> float:
    """(J − J_mpc) / J_mpc; 0 where both are 0, infinite where only J_mpc is."""
    if mpc_objective_mw2 == 0:
        return 0.0 if objective_mw2 == 0 else math.inf
    return (objective_mw2 - mpc_objective_mw2) / mpc_objective_mw2


def mpc_table_column(cfg: Config, w_test: np.ndarray, w_e: float, *,
                     table: np.ndarray | None = None, n_ticks: int | None = None,
                     progress: bool = False,
                     rivals: Mapping[str, tuple[Config, str, np.ndarray | None]] | None = None
                     ) -> dict[str, float]:
    """The MPC column of the performance table for one storage size, with the regrets.

    Replays the MPC with w_e on ``w_test`` from the config's initial state for ``n_ticks``
    ticks (reading N ticks further ahead), replanning every ``mpc.table_replan_ticks``
    ticks, then runs the causal controllers (by default PJM, LQR and the lookup controller
    with ``table``) on the same ticks from the same state, and measures the column's error
    bar against the every-tick re-solve (:func:`column_error_bar`).

    Cost: one OSQP solve per replan, a few ms each (``docs/mpc.md`` has the measured
    figures), so minutes per simulated day; the error bar adds the every-tick re-solve of
    two pieces (one piece is the column's own span when that is the piece length).

    Args:
        cfg: Configuration of the storage size.
        w_test: Uncorrected ACE of the test period (MW).
        w_e: SoC weight of the objective (≥ 0).
        table: The lookup controller's f_SoC table; None means its configured source.
        n_ticks: Ticks to replay, at most ``len(w_test)``; None means ``len(w_test) − N``.
            Past ``len(w_test) − N`` the last plans see the last ACE value held
            (:func:`held_past_end`).
        progress: Show a progress bar on stderr.
        rivals: The causal controllers instead, by the name to report them under, as in
            :func:`rival_regrets` (a table row's columns, designed ones included).

    Returns:
        ``ace2_mean`` (MW²), ``e2_mean`` (MWh²), ``objective`` J (MW²), ``ticks``,
        :meth:`ErrorBar.metrics <agcctl.mpc.error_bar.ErrorBar.metrics>` (``replan_ticks``,
        ``error_bar``, …), the controller's counters (``solves``, ``solve_failures``,
        ``time_limit``, ``fallback_plan_moves``, ``fallback_pjm_moves``, ...),
        :func:`~agcctl.metrics.fallback_validity`'s ``fallback_share`` and ``valid``
        (1.0 or 0.0), and for each causal
        controller c ``objective_<c>`` and ``regret_<c>`` = (J_c − J_mpc) / J_mpc.

    Raises:
        AgcctlError: If ``w_test`` cannot cover ``n_ticks`` plus the horizon, or on the
            bad input :func:`simulate_mpc` rejects.
    """
    run = simulate_mpc(with_replan(cfg, cfg.mpc.table_replan_ticks),
                       held_past_end(w_test, n_ticks, cfg.mpc.horizon_ticks), n_ticks,
                       soc_weight=w_e, progress=progress)
    out = {"ace2_mean": ace2_mean(run.result["p_ace"]),
           "e2_mean": e2_mean(run.result["soc"], run.energy_mwh), "objective": run.objective,
           "ticks": float(len(run.result))}
    out.update(column_error_bar(cfg, w_test, w_e, len(run.result), run.objective,
                                progress=progress).metrics())
    out.update({k: float(v) for k, v in sorted(run.stats.counts.items())})
    out.update(fallback_validity(run.stats.counts, len(run.result)))
    compared = (rival_regrets(w_test, run, rivals) if rivals is not None
                else regrets(cfg, w_test, run, table=table))
    for name, row in compared.items():
        out[f"objective_{name}"] = row["objective"]
        out[f"regret_{name}"] = row["regret"]
    return out


def held_past_end(w: np.ndarray, n_ticks: int | None, horizon_ticks: int) -> np.ndarray:
    """``w``, its last value held for the plans of a replay that runs to its end.

    A replay of ``n_ticks`` ticks reads N = ``horizon_ticks`` ticks ahead; where that
    passes the end of the data (the MPC column over the whole test split) the plans made in
    the last N ticks see the last ACE value held, as a persistence forecast would.

    Returns:
        ``w`` itself where it covers ``n_ticks`` + N ticks (or ``n_ticks`` is None), else
        ``w`` followed by its last value up to that length.
    """
    missing = 0 if n_ticks is None else n_ticks + horizon_ticks - len(w)
    if missing <= 0 or n_ticks > len(w):  # too short even without the horizon: refused later
        return w
    return np.concatenate([w, np.full(missing, w[-1])])


def column_error_bar(cfg: Config, w_test: np.ndarray, soc_weight: float, column_ticks: int,
                     column_objective: float, *, progress: bool = False) -> ErrorBar:
    """Replay the pieces with the column's replan interval and with the every-tick re-solve.

    Args:
        cfg: Configuration of the size (``mpc.table_replan_ticks``, ``mpc.error_days``).
        w_test: Uncorrected ACE of the test split (MW).
        soc_weight: w_e of J.
        column_ticks: Ticks the column replayed from the start of the split.
        column_objective: The column's J; reused as the first piece's where the piece is
            the column's span (same ticks, state and setting).
        progress: Show a progress bar per replay on stderr.

    Returns:
        The error bar. With m = 1 the column is the every-tick re-solve: no piece is
        replayed and the error bar is 0.

    Raises:
        ConfigError: If ``mpc.error_days`` is less than one tick.
    """
    m = cfg.mpc.table_replan_ticks
    piece = min(column_ticks, check_day_ticks(f"{cfg.name}: mpc.error_days =",
                                              cfg.mpc.error_days, cfg.simulation.dt_s))
    if m == 1:
        return ErrorBar(1, piece, (), (), ())
    starts = tuple(error_pieces(w_test, piece, cfg.mpc.horizon_ticks))
    span = piece + cfg.mpc.horizon_ticks

    def piece_objective(start: int, replan: int) -> float:
        if replan == m and start == 0 and piece == column_ticks:
            return column_objective
        return simulate_mpc(with_replan(cfg, replan), w_test[start:start + span], piece,
                            soc_weight=soc_weight, progress=progress).objective

    return ErrorBar(m, piece, starts, tuple(piece_objective(s, m) for s in starts),
                    tuple(piece_objective(s, 1) for s in starts))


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

