"""Full-horizon oracle: one plan over a whole run, solved at once.

The oracle is the MPC's first plan with the horizon stretched over the whole run
(N = ticks of the run): the same model, the same passes that settle the direction and clip
patterns (up to ``mpc.oracle_passes``), no time budget, and the same weight per stage: the
model's objective is a mean over the horizon times ``mpc.cost_scale``, so the oracle's cost
scale is ``mpc.cost_scale · N / mpc.horizon_ticks`` (at the configured one, a day's stages
weigh 96 times less against the constraints than the MPC's, and OSQP stops unconverged:
docs/mpc.md, 'Full-horizon oracle'). Its model objective is the second,
tighter reference of ``docs/mpc.md``; its plan played open loop on the true plant shows
what the model leaves out (the deadband).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from agcctl.config import Config
from agcctl.controllers import Observation, PjmController
from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc.controller import MpcController, MpcStats
from agcctl.mpc.forecast import HindsightForecast
from agcctl.mpc.model import Prediction
from agcctl.mpc.run import objective, replay_ticks
from agcctl.sim.simulate import SimResult, simulate_reference

__all__ = ["OracleResult", "PlanPlayback", "oracle_cost_scale", "solve_oracle"]


class PlanPlayback:
    """Plays a fixed RegD sequence open loop, with the shared RegA path (a controller).

    Args:
        cfg: Configuration (the RegA path).
        regd: RegD per tick (MW), from tick 0.
    """

    name = "playback"

    def __init__(self, cfg: Config, regd: np.ndarray) -> None:
        self._regd = np.asarray(regd, dtype=float)
        self._rega = PjmController.from_config(cfg, Plant.from_config(cfg).agc)
        self.reset()

    def reset(self, state: Mapping[str, float] | None = None) -> None:
        """Restart from tick 0 with the RegA filter at ``state["rega"]`` (default 0)."""
        self._rega.reset({"rega": (state or {}).get("rega", 0.0)})
        self._tick = 0

    def state(self) -> dict[str, float]:
        """Return the RegA filter state."""
        return {"rega": self._rega.state()["rega"]}

    def step(self, obs: Observation) -> tuple[float, float]:
        """RegA by the shared path, RegD from the sequence."""
        rega, _ = self._rega.step(obs)
        regd = float(self._regd[self._tick])
        self._tick += 1
        return rega, regd


@dataclass
class OracleResult:
    """The oracle's plan, its objective and its cost.

    Attributes:
        plan: RegD[0 … n−1] and the model's prediction of ticks 1 … n.
        objective: J = mean over ticks 1 … n of P_ace² + w_e·e² in the model (MW²).
        relaxed_objective: The same with both directions open at every stage, the final
            clip pattern kept: a lower bound of ``objective`` for that pattern (MW²).
        ace2_mean: Mean P_ace² of the prediction (MW²).
        e2_mean: Mean e² of the prediction (MWh²).
        replay: The plan played open loop on the true plant (ticks 0 … n−1).
        replay_objective: J of the replay (mean over ticks 0 … n−1, MW²).
        build_s: Time to build and compile the problem (s).
        solve_s: Wall time of all solves (s).
        stats: Counters and per-solve timings (one solve per pass).
    """

    plan: Prediction
    objective: float
    relaxed_objective: float
    ace2_mean: float
    e2_mean: float
    replay: SimResult
    replay_objective: float
    build_s: float
    solve_s: float
    stats: MpcStats


def oracle_cost_scale(cfg: Config, n: int) -> float:
    """The oracle's cost scale over ``n`` stages: the MPC's weight per stage kept.

    Args:
        cfg: Configuration (``mpc.cost_scale``, ``mpc.horizon_ticks``).
        n: Stages of the oracle's QP.

    Returns:
        ``mpc.cost_scale · n / mpc.horizon_ticks``.
    """
    return cfg.mpc.cost_scale * n / cfg.mpc.horizon_ticks


def solve_oracle(cfg: Config, w: np.ndarray, n_ticks: int | None = None, *,
                 soc_weight: float | None = None, state: PlantState | None = None,
                 initial_regd: np.ndarray | None = None) -> OracleResult:
    """Solve one QP over ticks 0 … n−1 of ``w`` at once.

    The direction pattern of the plan is a local optimum reached from its start; started
    from a receding-horizon MPC run's RegD (``initial_regd``), the oracle's plan is at
    least as good as that run in the model.

    Args:
        cfg: Configuration; ``mpc.oracle_passes`` bounds the passes.
        w: Uncorrected ACE (MW); needs ticks 0 … n.
        n_ticks: Ticks of the run; None means ``len(w) − 1``.
        soc_weight: w_e; None means the configured one.
        state: Initial loop state; None means :meth:`PlantState.from_config`.
        initial_regd: RegD (MW) of ticks 0 … n−1 to start the patterns from (e.g. the
            ``regd`` series of :func:`~agcctl.mpc.run.simulate_mpc` on the same ticks);
            None starts from the convex relaxation.

    Returns:
        The oracle's plan, objective, replay and timings.

    Raises:
        AgcctlError: On bad input (as :func:`~agcctl.mpc.run.simulate_mpc`), or if no
            pass solves.
    """
    forecast = HindsightForecast(w)
    n = replay_ticks(dataclasses.replace(cfg, mpc=dataclasses.replace(
        cfg.mpc, horizon_ticks=1)), len(forecast), n_ticks)
    if n < 2:
        raise AgcctlError(f"oracle needs at least 2 ticks, got {n}")
    oracle_cfg = dataclasses.replace(cfg, mpc=dataclasses.replace(
        cfg.mpc, horizon_ticks=n, initial_passes=cfg.mpc.oracle_passes,
        cost_scale=oracle_cost_scale(cfg, n), time_budget_s=0.0))  # no budget
    state = state or PlantState.from_config(cfg)
    start = time.perf_counter()
    controller = MpcController(oracle_cfg, forecast, soc_weight, initial_regd)
    controller.reset({"setpoint": state.setpoint})
    build_s = time.perf_counter() - start
    plant = Plant.from_config(cfg)
    obs = Observation(forecast.at(0) + state.pg + state.pe, state.integral, state.soc,
                      state.pg, state.pe)
    start = time.perf_counter()
    controller.step(obs)
    solve_s = time.perf_counter() - start
    plan = controller.plan
    if plan is None or controller.stats.counts["fallback_pjm_moves"]:
        raise AgcctlError(f"oracle: no pass solved ({dict(controller.stats.counts)})")
    model = controller.model
    model.set_directions(None)
    relaxed = controller.qp.solve(values=model.values)
    if not relaxed.solved:
        raise AgcctlError(f"oracle: the relaxation did not solve ({relaxed.status})")
    relaxed_objective = model.cost(model.prediction(controller.qp.value)) / n
    replay = simulate_reference(PlanPlayback(cfg, plan.regd), forecast.w[:n], plant, state)
    e = plan.soc - 0.5 * cfg.bes.energy_mwh
    return OracleResult(
        plan=plan, objective=model.cost(plan) / n, relaxed_objective=relaxed_objective,
        ace2_mean=float(np.mean(plan.p_ace ** 2)), e2_mean=float(np.mean(e ** 2)),
        replay=replay, replay_objective=objective(replay, model.soc_weight,
                                                  cfg.bes.energy_mwh),
        build_s=build_s, solve_s=solve_s, stats=controller.stats)
