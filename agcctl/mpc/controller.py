"""The MPC behind the common controller protocol: a hindsight reference, or deployable.

Driving it::

    forecast = HindsightForecast(w)           # the whole uncorrected-ACE series
    mpc = MpcController(cfg, forecast)        # tick 0 of the loop is w[0]
    result = simulate_reference(mpc, w[:n], plant, state)   # n ≤ len(w) − N

Each ``step(obs)`` is one tick: the controller counts ticks itself (from the ``tick`` of
:meth:`MpcController.reset`, 0 by default) and hands the measured uncorrected ACE
(``obs.p_ace − obs.pg − obs.pe``) to the forecast. The hindsight forecast checks that it
matches ``w[tick]``, so a forecast that is not aligned with the loop is an error, not a
silent wrong answer; a causal forecast (:class:`~agcctl.mpc.forecast.PersistenceForecast`,
:class:`~agcctl.mpc.forecast.ArForecast`) learns from it, and the MPC then reads nothing
of the future. The observation must carry ``pg`` and ``pe``.

RegA is the shared path (it runs a :class:`~agcctl.controllers.PjmController` alongside,
whose RegD is the fallback). Every ``replan_ticks`` ticks the controller solves the model
over the next N ticks (:class:`~agcctl.mpc.model.MpcModel` through
:class:`~agcctl.mpc.qp.CompiledQp`) and sends the plan's moves; if a solve fails or runs
past ``time_budget_s`` (none by default, so that the bound does not depend on the machine's
speed), it sends the next move of the last good plan, or the PJM RegD once that plan is used
up, and counts the event in :attr:`MpcController.stats`.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from agcctl.config import Config
from agcctl.controllers import Observation, PjmController
from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant, settle
from agcctl.mpc.forecast import Forecast
from agcctl.mpc.model import MpcModel, Prediction
from agcctl.mpc.qp import (
    NON_FINITE_STATUS,
    TIME_LIMIT_STATUS,
    UPDATE_REJECTED_STATUS,
    CompiledQp,
    OsqpSettings,
    SolveInfo,
)
from agcctl.mpc.rollout import ClipPattern

__all__ = ["CLIP_SETTLED_MW", "COST_SETTLED_RTOL", "MAX_EVENTS",
           "MpcController", "MpcStats", "osqp_settings", "soc_weight_of"]

CLIP_SETTLED_MW = 0.01
"""A clip pattern that moves by less than this (MW) between passes counts as settled."""

COST_SETTLED_RTOL = 1e-5
"""A plan whose predicted J moves by less than this (relative) between passes is settled."""

MAX_EVENTS = 100
"""Failed solves whose description :attr:`MpcStats.events` keeps (the first ones)."""


def soc_weight_of(cfg: Config) -> float:
    """w_e of the MPC objective: ``training.soc_weight`` or ``mpc.soc_weight`` (per source)."""
    if cfg.mpc.soc_weight_source == "training":
        return cfg.training.soc_weight
    return cfg.mpc.soc_weight


def osqp_settings(cfg: Config) -> OsqpSettings:
    """OSQP settings from the ``[mpc]`` section."""
    m = cfg.mpc
    return OsqpSettings(eps_abs=m.eps_abs, eps_rel=m.eps_rel, max_iter=m.max_iter,
                        polishing=m.polishing, check_termination=m.check_termination,
                        alpha=m.alpha)


@dataclass
class MpcStats:
    """Counters and per-tick timings of an MPC run.

    Attributes:
        counts: Event counters: ``replans``, ``solves``, ``status:<status>`` (OSQP's
            status text, or one of :mod:`agcctl.mpc.qp`'s for a solve not run or not
            usable: ``update rejected``, ``warm start rejected``, ``settings rejected``,
            ``solve error``, ``non-finite solution``), ``solve_failures`` (every solve
            not ``solved``, and every replan left without the time to start one),
            ``time_limit``, ``update_rejected``, ``non_finite_solutions``,
            ``fallback_plan_moves``, ``fallback_pjm_moves``, ``direction_flips``,
            ``polish_failures``.
        events: ``"tick k: <status>: <what happened>"`` for the first
            :data:`MAX_EVENTS` failed solves.
        tick_s: Wall time of every ``step`` (s).
        tick_solver_s: OSQP's run time within every ``step`` (s; 0 without a replan).
        solver_s: OSQP's run time of every solve (s).
        solve_s: Wall time of every solve call: parameter map, update, OSQP (s).
        iterations: ADMM iterations of every solve.
        max_simultaneous_mw: Largest min(discharge, charge) of any accepted plan (MW).
    """

    counts: Counter = field(default_factory=Counter)
    events: list[str] = field(default_factory=list)
    tick_s: list[float] = field(default_factory=list)
    tick_solver_s: list[float] = field(default_factory=list)
    solver_s: list[float] = field(default_factory=list)
    solve_s: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    max_simultaneous_mw: float = 0.0

    def record(self, info: SolveInfo, tick: int = -1) -> None:
        """Count one solve; a failed one also under its kind and in :attr:`events`.

        Args:
            info: The solve's outcome.
            tick: The tick it was made at (for the event's text).
        """
        self.counts["solves"] += 1
        self.counts[f"status:{info.status}"] += 1
        self.counts["polish_failures"] += int(info.polish_failed)
        self.solver_s.append(info.solver_s)
        self.solve_s.append(info.total_s)
        self.iterations.append(info.iterations)
        if not info.solved:
            self.failure(tick, info.status, info.detail)
            if info.status == TIME_LIMIT_STATUS:
                self.counts["time_limit"] += 1
            elif info.status == UPDATE_REJECTED_STATUS:
                self.counts["update_rejected"] += 1
            elif info.status == NON_FINITE_STATUS:
                self.counts["non_finite_solutions"] += 1

    def failure(self, tick: int, status: str, detail: str = "") -> None:
        """Count a failed solve (or one not started) and describe it in :attr:`events`.

        Args:
            tick: The tick it was made at.
            status: Its status.
            detail: What went wrong, in words.
        """
        self.counts["solve_failures"] += 1
        if len(self.events) < MAX_EVENTS:
            self.events.append(f"tick {tick}: {status}" + (f": {detail}" if detail else ""))

    def summary(self) -> dict[str, float]:
        """Counters, and medians / 99th percentiles of the timings (ms) and iterations."""
        out: dict[str, float] = {k: float(v) for k, v in sorted(self.counts.items())}
        for name, values, scale in (("tick", self.tick_s, 1e3), ("solver", self.solver_s, 1e3),
                                    ("solve", self.solve_s, 1e3),
                                    ("iterations", self.iterations, 1.0)):
            if values:
                v = np.asarray(values, dtype=float) * scale
                unit = "" if name == "iterations" else "_ms"
                out[f"{name}_median{unit}"] = float(np.median(v))
                out[f"{name}_p99{unit}"] = float(np.percentile(v, 99))
                out[f"{name}_max{unit}"] = float(np.max(v))
        out["max_simultaneous_mw"] = self.max_simultaneous_mw
        return out


class MpcController:
    """Receding-horizon MPC on a forecast of the uncorrected ACE.

    With :class:`~agcctl.mpc.forecast.HindsightForecast` it knows the future exactly (the
    reference); with a causal forecast it is a controller that can be deployed.

    Args:
        cfg: Configuration (plant, ``[mpc]`` settings, PJM fallback).
        forecast: The uncorrected ACE of the whole run, or a causal forecast of it.
        soc_weight: w_e; None means :func:`soc_weight_of` ``(cfg)``.
        initial_regd: RegD (MW) over the first horizon to take the first plan's directions
            and clip pattern from; None takes them from the convex relaxation.

    Raises:
        AgcctlError: If w_e is negative or ``initial_regd`` is not N finite values.
    """

    name = "mpc"
    state_names = ("tick", "setpoint", "ace_seen", "rega", "regd_fast", "regd_energy")

    def __init__(self, cfg: Config, forecast: Forecast,
                 soc_weight: float | None = None, initial_regd: np.ndarray | None = None
                 ) -> None:
        self.cfg = cfg
        self.plant = Plant.from_config(cfg)
        self.forecast = forecast
        self.horizon = cfg.mpc.horizon_ticks
        if initial_regd is not None:
            initial_regd = np.asarray(initial_regd, dtype=float)
            if initial_regd.shape != (self.horizon,) or not np.all(np.isfinite(initial_regd)):
                raise AgcctlError(f"mpc: initial_regd must be {self.horizon} finite values, "
                                  f"got shape {initial_regd.shape}")
        self.initial_regd = initial_regd
        self.model = MpcModel(self.plant, self.horizon,
                              soc_weight_of(cfg) if soc_weight is None else soc_weight,
                              cfg.mpc.cost_scale)
        self.qp = CompiledQp(self.model.problem, osqp_settings(cfg))
        self._discharge_rows = self.qp.bound_rows(self.model.p_d)
        self._charge_rows = self.qp.bound_rows(self.model.p_c)
        self._clips = ClipPattern(self.plant)
        self._pjm = PjmController.from_config(cfg, self.plant.agc)
        self._zero_tol = cfg.mpc.eps_abs
        self.stats = MpcStats()
        self.reset()

    # ---- protocol -----------------------------------------------------------------------

    def reset(self, state: Mapping[str, float] | None = None) -> None:
        """Set the tick index, the generator setpoint s[k−1] and the RegA/PJM filters.

        Absent keys are zero; the plan, warm start and patterns are dropped.

        Raises:
            ValueError: If ``state`` has a key this controller does not know.
        """
        values = dict(state or {})
        unknown = set(values) - set(self.state_names)
        if unknown:
            raise ValueError(f"mpc: unknown state key(s) {sorted(unknown)}; expected "
                             f"{list(self.state_names)}")
        self._tick = int(values.get("tick", 0))
        self._setpoint = float(values.get("setpoint", 0.0))
        self._seen = float(values.get("ace_seen", 0.0))  # P̃_ace[k−1]: checks the observation
        self._pjm.reset({k: values[k] for k in ("rega", "regd_fast", "regd_energy")
                         if k in values})
        self._plan: Prediction | None = None
        self._plan_age = 0         # ticks since the plan was made
        self._discharging: np.ndarray | None = None
        self.qp.cold_start()
        self.forecast.reset()

    def state(self) -> dict[str, float]:
        """Return the tick index, the setpoint and the RegA/PJM filter states."""
        return {"tick": float(self._tick), "setpoint": self._setpoint, "ace_seen": self._seen,
                **self._pjm.state()}

    def step(self, obs: Observation) -> tuple[float, float]:
        """Compute ``(RegA[k], RegD[k])`` for the current tick k and advance k.

        Raises:
            AgcctlError: If the observation holds a NaN or infinity, SoC is outside its
                bounds, or the observation does not match the forecast at this tick.
            DataError: If the forecast ends before the horizon does.
        """
        start = time.perf_counter()
        solves_before = len(self.stats.solver_s)
        k = self._tick
        self._check(obs, k)
        rega, regd_pjm = self._pjm.step(obs)
        # Pg[k+1] and I[k+1] as the model has them: RegD delivered, RegD − Pe[k+1] = 0
        pg1, self._setpoint, integral1 = settle(obs.pg, self._setpoint, obs.integral,
                                                obs.p_ace, rega, 0.0, 0.0, self.plant)
        replanned = None
        if self._plan is None or self._plan_age >= self.cfg.mpc.replan_ticks:
            replanned = self._replan(k, obs, pg1, integral1, rega, start)
        if self._plan is not None and self._plan_age < self.horizon:
            regd = float(self._plan.regd[self._plan_age])
            if replanned is False:
                self.stats.counts["fallback_plan_moves"] += 1
        else:
            regd = regd_pjm
            self.stats.counts["fallback_pjm_moves"] += 1
        self._plan_age += 1
        self._tick += 1
        self.stats.tick_s.append(time.perf_counter() - start)
        self.stats.tick_solver_s.append(sum(self.stats.solver_s[solves_before:]))
        return rega, regd

    @property
    def plan(self) -> Prediction | None:
        """The last good plan and the model's prediction for it (None before the first)."""
        return self._plan

    # ---- internals ----------------------------------------------------------------------

    def _check(self, obs: Observation, k: int) -> None:
        bad = [name for name, v in zip(Observation._fields, obs) if not np.isfinite(v)]
        if bad:
            raise AgcctlError(f"mpc: observation at tick {k} is not finite: "
                              + ", ".join(f"{name} = {getattr(obs, name)!r}" for name in bad))
        bes = self.plant.bes
        if not bes.soc_min_mwh <= obs.soc <= bes.soc_max_mwh:
            raise AgcctlError(
                f"mpc: infeasible state at tick {k}: SoC = {obs.soc!r} MWh is outside "
                f"[{bes.soc_min_mwh:g}, {bes.soc_max_mwh:g}] MWh")
        gamma, last = self.plant.agc.ace_gamma, self._seen
        self._seen = obs.p_ace
        p_ace = obs.p_ace if gamma == 1.0 else last + (obs.p_ace - last) / gamma  # unfiltered
        self.forecast.observe(k, p_ace - obs.pg - obs.pe)

    def _replan(self, k: int, obs: Observation, pg1: float, integral1: float, rega0: float,
                start: float) -> bool:
        """Solve for a new plan; keep the last good one if the solves fail or time out.

        Returns:
            Whether a new plan was made.
        """
        stats = self.stats
        stats.counts["replans"] += 1
        model = self.model
        w = self.forecast.window(k, self.horizon)
        soc = obs.soc
        model.set_inputs(w, pg1, integral1, rega0, soc, obs.p_ace, obs.pe)
        mpc = self.cfg.mpc
        first = self._discharging is None
        if first and self.initial_regd is not None:
            regd_guess = self.initial_regd.copy()
            passes = mpc.initial_passes
        elif first:
            # the relaxation's directions and plan are the first guess; where it does not
            # converge (ACE far smaller than the battery: simultaneous charge and discharge
            # is then an almost flat direction of its objective), a plan of zeros is instead
            model.set_directions(None)
            relaxed = self._solve(start)
            if relaxed is None and self._time_left(start) == 0.0:
                return False
            regd_guess = np.zeros(self.horizon) if relaxed is None else relaxed.regd
            passes = mpc.initial_passes
        else:
            self.qp.shift_warm_start(self._plan_age)
            regd_guess = _shifted(self._plan.regd, self._plan_age)
            passes = mpc.passes
        discharging = (regd_guess >= 0.0 if first
                       else _shifted(self._discharging, self._plan_age))
        clips, cost = None, None
        made = False
        for _ in range(passes):
            if made and self._time_left(start) == 0.0:
                break
            new_clips = self._clips(regd_guess, w, pg1, soc, integral1, rega0, obs.p_ace,
                                    obs.pe)
            model.set_clips(*new_clips)
            model.set_directions(discharging)
            plan = self._solve(start)
            if plan is None:
                break
            made = True
            flipped = self._flip_directions(discharging, plan)
            new_cost = model.cost(plan)
            settled = clips is not None and (
                max(np.max(np.abs(a - b)) for a, b in zip(clips, new_clips)) < CLIP_SETTLED_MW
                or abs(new_cost - cost) <= COST_SETTLED_RTOL * abs(cost))
            clips, cost, regd_guess = new_clips, new_cost, plan.regd
            self._plan, self._plan_age, self._discharging = plan, 0, discharging
            stats.max_simultaneous_mw = max(stats.max_simultaneous_mw,
                                            float(np.max(np.minimum(plan.discharge,
                                                                    plan.charge))))
            if first and (flipped.any() or not settled):
                continue
            if not first and flipped[0]:
                continue
            break
        return made

    def _time_left(self, start: float) -> float | None:
        """Seconds left of the tick's time budget (0.0 when spent), None without a budget."""
        budget = self.cfg.mpc.time_budget_s
        if budget == 0:
            return None
        return max(0.0, budget - (time.perf_counter() - start))

    def _solve(self, start: float) -> Prediction | None:
        """One OSQP solve within the tick's remaining budget; None (and counted) on failure."""
        stats = self.stats
        left = self._time_left(start)
        if left == 0.0:
            stats.failure(self._tick, "no time left", "the tick's time budget is spent")
            stats.counts["time_limit"] += 1
            return None
        info = self.qp.solve(time_limit_s=0.0 if left is None else left,
                             values=self.model.values)
        stats.record(info, self._tick)
        if not info.solved:
            return None
        return self.model.prediction(self.qp.value)

    def _flip_directions(self, discharging: np.ndarray, plan: Prediction) -> np.ndarray:
        """Flip stages that sit at zero power while the blocked direction would lower J.

        At such a stage the dual of the blocked part's bound (OSQP's y > 0 at an active
        upper bound) says that opening it lowers the objective; the current plan stays
        feasible after the flip, so no pass makes the plan worse. Changes ``discharging``
        in place and returns the mask of flipped stages.
        """
        y = self.qp.y
        tol = self._zero_tol * self.model.power_base_mw
        to_charge = discharging & (plan.discharge <= tol) & (y[self._charge_rows] > 0)
        to_discharge = ~discharging & (plan.charge <= tol) & (y[self._discharge_rows] > 0)
        flipped = to_charge | to_discharge
        discharging[flipped] = ~discharging[flipped]
        self.stats.counts["direction_flips"] += int(flipped.sum())
        return flipped


def _shifted(values: np.ndarray, stages: int) -> np.ndarray:
    """``values`` moved ``stages`` ahead, the last entry repeated to keep the length."""
    if stages == 0:
        return values.copy()
    stages = min(stages, values.shape[0] - 1)
    return np.concatenate([values[stages:], np.repeat(values[-1:], stages)])
