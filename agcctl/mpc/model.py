"""The convex prediction model of the hindsight MPC, built once as a DPP cvxpy problem.

A plan made at tick k chooses RegD[k … k+N−1]; stage t of a predicted series is tick
k + 1 + t. Everything the loop makes known at tick k enters as a cvxpy
:class:`~cvxpy.Parameter` (the uncorrected ACE over the horizon, Pg[k+1], I[k+1], RegA[k],
S[k], and with the loop's response dynamics P̃_ace[k] and Pe[k]), and so do the two
patterns that stand in for the plant's non-convex parts: the charge/discharge direction of
each stage, and the clip pattern (the stages where RegA is pinned at ±C_a, and what the
generator's ramp clip takes off its linear update). Every parameter enters only the
right-hand sides of the constraints, so the problem is DPP with constant matrices: compiled
once, re-solved with new values (see ``docs/mpc.md`` for the formulation and
:mod:`agcctl.mpc.qp` for the fast path).

All quantities are per unit: power over the BES rating C_d, SoC deviation over the energy
E, the integrator over C_d (MW·min / MW); the objective is J / (N·C_d²) times a cost scale.

The decisions are the discharge and charge parts of the power the BES *delivers*,
Pe[k+1 … k+N]. Without a BES response lag that is RegD[k … k+N−1] itself; with one (α_b < 1),
RegD[k+t] = (Pe[k+1+t] − (1 − α_b)·Pe[k+t])/α_b, which is linear in the decisions and bounded
by ±C_d. With an ACE measurement filter (γ < 1) the RegA path and the integrator see
P̃_ace, a linear filter of the predicted P_ace. Both are built only where the loop has
them, so a loop without them solves the very problem it solved before they existed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant

__all__ = ["MpcModel", "Prediction", "UNBOUNDED"]

UNBOUNDED = np.inf
"""The parametric bound of a free RegA or cut (OSQP and Clarabel take ±∞ as no bound)."""


@dataclass(frozen=True)
class Prediction:
    """A plan and the trajectory the model predicts for it, in physical units.

    Attributes:
        regd: RegD[k … k+N−1] (MW), the commands.
        discharge: Discharge part of the delivered Pe[k+1 … k+N] (MW, ≥ 0); without a BES
            response lag, of RegD.
        charge: Charge part (MW, ≥ 0).
        p_ace: P_ace[k+1 … k+N] (MW).
        soc: S[k+1 … k+N] (MWh).
        pg: Pg[k+1 … k+N] (MW).
        rega: RegA[k+1 … k+N−1] (MW).
        integral: I[k+1 … k+N−1] (MW·min).
    """

    regd: np.ndarray
    discharge: np.ndarray
    charge: np.ndarray
    p_ace: np.ndarray
    soc: np.ndarray
    pg: np.ndarray
    rega: np.ndarray
    integral: np.ndarray


class MpcModel:
    """The convex model over a horizon of N ticks.

    Args:
        plant: Plant parameters (the same ones the simulator runs).
        horizon: N, the number of RegD moves planned (≥ 2).
        soc_weight: w_e of J = Σ P_ace² + w_e·e² (MW²/MWh², ≥ 0).
        cost_scale: The objective is the per-unit mean over the horizon times this.

    Attributes:
        problem: The cvxpy problem (DPP).
        horizon: N.
        soc_weight: w_e.
        decisions: The decision variables (discharge and charge parts); the others are
            determined by them through the equalities and the pinning bounds.
        values: The parameter values (per unit) by parameter id. The setters write here;
            :class:`~agcctl.mpc.qp.CompiledQp` reads them directly, and :meth:`sync`
            copies them into the cvxpy parameters for a solve through cvxpy.

    Raises:
        AgcctlError: If the horizon is shorter than 2 or w_e is negative or not finite.
    """

    def __init__(self, plant: Plant, horizon: int, soc_weight: float,
                 cost_scale: float = 1.0) -> None:
        if horizon < 2:
            raise AgcctlError(f"MPC horizon must be at least 2 ticks, got {horizon}")
        if not (np.isfinite(soc_weight) and soc_weight >= 0):
            raise AgcctlError(f"MPC soc weight w_e = {soc_weight!r}: expected a number >= 0")
        n = horizon
        gen, bes, agc = plant.gen, plant.bes, plant.agc
        self.plant = plant
        self.horizon = n
        self.soc_weight = float(soc_weight)
        self.power_base_mw = bes.power_mw
        self.energy_base_mwh = bes.energy_mwh
        self._rega_cap = agc.rega_cap_mw / bes.power_mw
        # SoC change per tick of a per-unit power: Δ_h · C_d / E
        kappa = bes.tick_h * bes.power_mw / bes.energy_mwh

        # parameters (per unit), known at tick k
        self.w = cp.Parameter(n, name="w")                  # w[k+1 … k+N]
        self.pg1 = cp.Parameter(name="pg1")                 # Pg[k+1]
        self.i1 = cp.Parameter(name="i1")                   # I[k+1]
        self.rega0 = cp.Parameter(name="rega0")             # RegA[k]
        self.e0 = cp.Parameter(name="e0")                   # e[k]
        self._gamma, self._alpha = agc.ace_gamma, bes.response_alpha
        # with the loop's response dynamics only: P̃_ace[k] and Pe[k]
        self.seen0 = cp.Parameter(name="seen0") if self._gamma != 1.0 else None
        self.pe0 = cp.Parameter(name="pe0") if self._alpha != 1.0 else None
        # direction pattern: upper bounds of the discharge and charge parts (1 or 0)
        self.discharge_cap = cp.Parameter(n, name="discharge_cap")
        self.charge_cap = cp.Parameter(n, name="charge_cap")
        # clip pattern: bounds that pin RegA[k+1 … k+N−1] at ±C_a where it saturates, the
        # range of the RegA update's residual (0 where RegA is free, any where it is
        # pinned), and what the ramp clip takes off the generator's update
        self.rega_lower = cp.Parameter(n - 1, name="rega_lower")
        self.rega_upper = cp.Parameter(n - 1, name="rega_upper")
        self.cut_lower = cp.Parameter(n - 1, name="cut_lower")
        self.cut_upper = cp.Parameter(n - 1, name="cut_upper")
        self.pg_clip = cp.Parameter(n - 1, name="pg_clip")      # for Pg[k+2 … k+N]

        # decisions and predicted states (per unit)
        self.p_d = cp.Variable(n, name="p_d")                # discharge part of Pe[k+1 …]
        self.p_c = cp.Variable(n, name="p_c")                # charge part of Pe[k+1 …]
        self.e = cp.Variable(n, name="e")                    # e[k+1 … k+N]
        self.ace = cp.Variable(n, name="ace")                # P_ace[k+1 … k+N]
        self.pg = cp.Variable(n, name="pg")                  # Pg[k+1 … k+N]
        self.rega = cp.Variable(n - 1, name="rega")          # RegA[k+1 … k+N−1]
        self.integral = cp.Variable(n - 1, name="integral")  # I[k+1 … k+N−1]

        pe = self.p_d - self.p_c
        dynamics = []
        # the ACE the AGC sees at ticks k+1 … k+N−1: P_ace itself, or its filter
        seen = self.ace[:n - 1]
        if self.seen0 is not None:
            seen = cp.Variable(n - 1, name="seen")
            g = self._gamma
            dynamics += [seen[0] == self.seen0 + g * (self.ace[0] - self.seen0),
                         seen[1:] == seen[:-1] + g * (self.ace[1:n - 1] - seen[:-1])]
        # RegD − Pe[k+1+t] of the integrator: 0 without a lag (the BES delivers RegD)
        windup = 0.0
        if self.pe0 is not None:
            a = self._alpha
            regd = (pe - (1.0 - a) * cp.hstack([self.pe0, pe[:-1]])) / a
            dynamics += [regd >= -1.0, regd <= 1.0]
            windup = regd - pe
        self._seen = seen
        rega_prev = cp.hstack([self.rega0, self.rega[:-1]])
        # what the RegA clip takes off its linear update: the linear update minus RegA
        rega_cut = rega_prev + agc.rega_beta * (
            -agc.kp * seen - agc.ki * self.integral - rega_prev) - self.rega
        step = agc.integral_step
        integral0 = self.i1 if self.pe0 is None else self.i1 + step * windup[0]
        integral_update = seen[:n - 2] + self.rega[:-1] - self.pg[1:n - 1]
        if self.pe0 is not None:
            integral_update = integral_update + windup[1:n - 1]
        constraints = dynamics + [
            # BES: charge/discharge split with efficiencies, power and SoC bounds
            self.e == cp.hstack([self.e0, self.e[:-1]])
            - kappa * (bes.inv_eta_d * self.p_d - bes.eta_c * self.p_c),
            self.p_d >= 0, self.p_d <= self.discharge_cap,
            self.p_c >= 0, self.p_c <= self.charge_cap,
            self.e >= bes.soc_min_mwh / bes.energy_mwh - 0.5,
            self.e <= bes.soc_max_mwh / bes.energy_mwh - 0.5,
            # corrected ACE with the delivered Pe[k+1+t]
            self.ace == self.w + self.pg + pe,
            # generator: linear lag less its clip (ramp, capacity); deadband left out
            self.pg[0] == self.pg1,
            self.pg[1:] == self.pg[:-1] + gen.lag_alpha * (self.rega - self.pg[:-1])
            - self.pg_clip,
            # anti-windup integrator; RegD − Pe[k+1] is 0 without a BES response lag
            self.integral[0] == integral0,
            self.integral[1:] == self.integral[:-1] + step * integral_update,
            # shared RegA path: low-pass of P_agc = −K_p·P̃_ace − K_i·I, less its clip: the
            # cut is 0 where RegA is free; where it saturates RegA is pinned, the cut free
            rega_cut >= self.cut_lower, rega_cut <= self.cut_upper,
            self.rega >= self.rega_lower, self.rega <= self.rega_upper,
        ]
        soc_weight_pu = self.soc_weight * (bes.energy_mwh / bes.power_mw) ** 2
        objective = (cp.sum_squares(self.ace) + soc_weight_pu * cp.sum_squares(self.e)) * (
            cost_scale / n)
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dpp():  # pragma: no cover - a construction error
            raise RuntimeError("MPC model is not DPP")
        self.decisions = (self.p_d, self.p_c)
        self.values: dict[int, np.ndarray] = {
            p.id: np.zeros(p.shape) for p in self.problem.parameters()}
        self.set_inputs(np.zeros(n), 0.0, 0.0, 0.0, 0.5 * bes.energy_mwh)
        self.set_directions(None)
        self.set_clips(np.zeros(n - 1), np.zeros(n - 1))
        self.sync()

    def _set(self, param: cp.Parameter, value) -> None:
        self.values[param.id][...] = value

    def sync(self) -> None:
        """Copy :attr:`values` into the cvxpy parameters (before ``problem.solve``)."""
        for p in self.problem.parameters():
            p.value = self.values[p.id].copy()

    def set_inputs(self, w_mw: np.ndarray, pg1_mw: float, integral1: float, rega0_mw: float,
                   soc0_mwh: float, seen0_mw: float = 0.0, pe0_mw: float = 0.0) -> None:
        """Set what the loop makes known at tick k (physical units).

        Args:
            w_mw: Uncorrected ACE w[k+1 … k+N] (MW).
            pg1_mw: Generator output Pg[k+1] (MW).
            integral1: Integrator I[k+1] (MW·min) with RegD[k] − Pe[k+1] = 0 (the model
                adds that term where a BES response lag makes it nonzero).
            rega0_mw: RegA[k] (MW).
            soc0_mwh: SoC S[k] (MWh).
            seen0_mw: P̃_ace[k], the ACE filter's output (MW); used only with a filter.
            pe0_mw: Pe[k] (MW), where the BES's response lag starts; used only with a lag.

        The direction and clip patterns are left as they are.
        """
        base = self.power_base_mw
        self._set(self.w, np.asarray(w_mw, dtype=float) / base)
        self._set(self.pg1, pg1_mw / base)
        self._set(self.i1, integral1 / base)
        self._set(self.rega0, rega0_mw / base)
        self._set(self.e0, soc0_mwh / self.energy_base_mwh - 0.5)
        if self.seen0 is not None:
            self._set(self.seen0, seen0_mw / base)
        if self.pe0 is not None:
            self._set(self.pe0, pe0_mw / base)

    def set_directions(self, discharging: np.ndarray | None) -> None:
        """Fix the direction of each stage, or free both (None: the convex relaxation).

        Args:
            discharging: Per stage, True for discharge only, False for charge only.
        """
        if discharging is None:
            self._set(self.discharge_cap, 1.0)
            self._set(self.charge_cap, 1.0)
        else:
            d = np.asarray(discharging, dtype=bool)
            self._set(self.discharge_cap, d)
            self._set(self.charge_cap, ~d)

    def set_clips(self, rega_clip_mw: np.ndarray, pg_clip_mw: np.ndarray) -> None:
        """Set the clip pattern from what the clips take off the linear updates (MW).

        Args:
            rega_clip_mw: For RegA[k+1 … k+N−1]: > 0 where RegA saturates at +C_a, < 0 at
                −C_a, 0 where it is free. A saturated stage pins RegA at the bound and
                leaves its update's cut free; a free stage has no cut and no bound.
            pg_clip_mw: What the ramp and capacity clips take off the linear generator
                updates of Pg[k+2 … k+N] (subtracted as is).
        """
        clip = np.asarray(rega_clip_mw, dtype=float)
        cap = self._rega_cap
        high, low, free = clip > 0, clip < 0, clip == 0
        self._set(self.rega_lower, np.where(high, cap, np.where(low, -cap, -UNBOUNDED)))
        self._set(self.rega_upper, np.where(high, cap, np.where(low, -cap, UNBOUNDED)))
        self._set(self.cut_lower, np.where(free, 0.0, -UNBOUNDED))
        self._set(self.cut_upper, np.where(free, 0.0, UNBOUNDED))
        self._set(self.pg_clip, np.asarray(pg_clip_mw, dtype=float) / self.power_base_mw)

    def prediction(self, values) -> Prediction:
        """Convert per-unit variable values to a :class:`Prediction`.

        Args:
            values: Callable that returns the value of a model variable.
        """
        base, energy = self.power_base_mw, self.energy_base_mwh
        p_d, p_c = values(self.p_d) * base, values(self.p_c) * base
        regd = p_d - p_c
        if self.pe0 is not None:  # the commands behind the delivered power
            a = self._alpha
            pe0 = self.values[self.pe0.id] * base
            regd = (regd - (1.0 - a) * np.concatenate([np.atleast_1d(pe0), regd[:-1]])) / a
        return Prediction(
            regd=regd, discharge=p_d, charge=p_c, p_ace=values(self.ace) * base,
            soc=(values(self.e) + 0.5) * energy, pg=values(self.pg) * base,
            rega=values(self.rega) * base, integral=values(self.integral) * base)

    def cost(self, prediction: Prediction) -> float:
        """J = Σ_{t=1..N} (P_ace² + w_e·e²) of a predicted trajectory (MW²)."""
        e = prediction.soc - 0.5 * self.energy_base_mwh
        return float(np.sum(prediction.p_ace ** 2) + self.soc_weight * np.sum(e ** 2))
