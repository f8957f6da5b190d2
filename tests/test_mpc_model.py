"""The MPC's convex model against the nonlinear plant, and its compiled OSQP form."""

import dataclasses

import cvxpy as cp
import numpy as np
import pytest
from conftest import DYNAMICS, synthetic_w, with_dynamics

from agcctl.config import Config
from agcctl.controllers import Observation, PjmController
from agcctl.errors import AgcctlError
from agcctl.model.agc import integrator_step, measure
from agcctl.model.loop import Plant, PlantState
from agcctl.model.plant import generator_step
from agcctl.mpc.model import MpcModel
from agcctl.mpc.oracle import PlanPlayback
from agcctl.mpc.qp import CompiledQp, OsqpSettings
from agcctl.mpc.rollout import ClipPattern
from agcctl.sim.simulate import simulate_reference

N = 40


def no_deadband(cfg: Config) -> Config:
    return dataclasses.replace(cfg, generator=dataclasses.replace(cfg.generator,
                                                                  deadband_fraction=0.0))


def known_at_tick0(cfg, plant, state, w, rega_filter):
    """Observation, RegA[0], Pg[1] and I[1] (model's) at tick 0, from the plant's functions."""
    seen = measure(w[0] + state.pg + state.pe, state.ace_seen, plant.agc)
    obs = Observation(seen, state.integral, state.soc, state.pg, state.pe)
    shared = PjmController.from_config(cfg, plant.agc)
    shared.reset({"rega": rega_filter})
    rega, _ = shared.step(obs)
    pg1, _ = generator_step(state.pg, state.setpoint, rega, plant.gen)
    i1 = integrator_step(state.integral, obs.p_ace, rega, 0.0, pg1, 0.0, plant.agc)
    return obs, rega, pg1, i1


def model_prediction(cfg, w, regd, state, rega_filter=0.0, clips=True, delivered=None):
    """Fix the plan in the model and solve its equalities for the predicted states.

    ``delivered`` is the BES's Pe[1 … N] for the plan (the model's decisions); None: RegD.
    """
    plant = Plant.from_config(cfg)
    model = MpcModel(plant, N, 60.0)
    qp = CompiledQp(model.problem, OsqpSettings())
    obs, rega0, pg1, i1 = known_at_tick0(cfg, plant, state, w, rega_filter)
    model.set_inputs(w[1:N + 1], pg1, i1, rega0, state.soc, obs.p_ace, state.pe)
    pe = regd if delivered is None else delivered
    model.set_directions(pe >= 0)
    if clips:
        model.set_clips(*ClipPattern(plant)(regd, w[1:N + 1], pg1, state.soc, i1, rega0,
                                            obs.p_ace, state.pe))
    x = np.zeros(qp.n)
    base = plant.bes.power_mw
    for var, part in ((model.p_d, np.maximum(pe, 0)), (model.p_c, np.maximum(-pe, 0))):
        col, _ = qp._columns[var.id]
        x[col:col + N] = part / base
    x = qp.complete(list(model.decisions), x, model.values)
    return model.prediction(lambda v: qp.value(v, x)), plant


def simulated(cfg, w, regd, state, rega_filter=0.0):
    playback = PlanPlayback(cfg, regd)
    playback.reset({"rega": rega_filter})
    return simulate_reference(playback, w[:N], Plant.from_config(cfg), state)


def compare(pred, sim):
    # the model predicts ticks 1 … N; the simulator records the start of each tick
    np.testing.assert_allclose(pred.p_ace[:-1], sim["p_ace"][1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(pred.soc[:-1], sim["soc"][1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(pred.pg[:-1], sim["pg"][1:], rtol=0, atol=1e-9)
    assert pred.soc[-1] == pytest.approx(sim.final.soc, abs=1e-9)
    assert pred.pg[-1] == pytest.approx(sim.final.pg, abs=1e-9)
    np.testing.assert_allclose(pred.rega, sim["rega"][1:N], rtol=0, atol=1e-9)
    np.testing.assert_allclose(pred.integral, sim["integral"][1:N], rtol=0, atol=1e-9)


def delivered_by(sim):
    """Pe[1 … N] the simulated BES delivered."""
    return np.append(sim["pe"][1:], sim.final.pe)


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
def test_model_equals_plant_where_no_nonlinearity_is_active(dynamics):
    cfg = no_deadband(with_dynamics(Config(), *DYNAMICS[dynamics]))
    w = 60.0 * np.sin(np.arange(N + 2) / 7.0)
    regd = 40.0 * np.cos(np.arange(N) / 5.0)
    state = dataclasses.replace(PlantState.from_config(cfg), pe=15.0, ace_seen=-30.0)
    sim = simulated(cfg, w, regd, state)
    pred, plant = model_prediction(cfg, w, regd, state, clips=False,
                                   delivered=delivered_by(sim))
    assert np.max(np.abs(sim["rega"])) < plant.gen.capacity_mw
    assert np.max(np.abs(np.diff(sim["pg"]))) < plant.gen.ramp_mw_per_tick
    compare(pred, sim)
    np.testing.assert_allclose(pred.regd, regd, rtol=0, atol=1e-9)  # the commands behind Pe


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
def test_model_with_clip_pattern_equals_plant_when_clips_bind(dynamics):
    cfg = no_deadband(with_dynamics(Config(), *DYNAMICS[dynamics]))
    # wound-up integrator and a large ACE: RegA saturates at −C_a and Pg ramps down
    w = np.full(N + 2, 900.0)
    regd = np.full(N, -150.0)
    state = dataclasses.replace(PlantState.from_config(cfg), integral=1200.0, pg=350.0,
                                setpoint=350.0)
    sim = simulated(cfg, w, regd, state, rega_filter=-398.0)
    plant = Plant.from_config(cfg)
    assert np.sum(np.abs(sim["rega"]) >= plant.gen.capacity_mw) > N // 2
    assert np.sum(np.abs(np.diff(sim["pg"])) >= plant.gen.ramp_mw_per_tick - 1e-9) > N // 2
    pe = delivered_by(sim)
    pred, _ = model_prediction(cfg, w, regd, state, rega_filter=-398.0, delivered=pe)
    compare(pred, sim)
    unclipped, _ = model_prediction(cfg, w, regd, state, rega_filter=-398.0, clips=False,
                                    delivered=pe)
    assert np.max(np.abs(unclipped.pg - pred.pg)) > 1.0


def test_deadband_is_left_out_of_the_model(cfg):
    w = 60.0 * np.sin(np.arange(N + 2) / 7.0)
    regd = np.zeros(N)
    state = PlantState.from_config(cfg)
    pred, _ = model_prediction(cfg, w, regd, state)
    with pytest.raises(AssertionError):
        compare(pred, simulated(cfg, w, regd, state))


def test_problem_is_dpp_and_parameters_enter_only_vectors(cfg):
    model = MpcModel(Plant.from_config(cfg), N, 60.0)
    assert model.problem.is_dpp()
    qp = CompiledQp(model.problem, OsqpSettings())  # raises if a matrix depends on θ
    # merged rows: one two-sided row per bounded variable entry
    assert qp.bound_rows(model.p_d).size == N and qp.bound_rows(model.e).size == N


def test_compiled_qp_rejects_parameters_in_matrices():
    x = cp.Variable(3)
    a = cp.Parameter(nonneg=True, value=2.0)
    problem = cp.Problem(cp.Minimize(cp.sum_squares(x)), [a * x >= 1])
    with pytest.raises(ValueError, match="matrix"):
        CompiledQp(problem, OsqpSettings())


def solved_model(cfg, soc_fraction=0.5, w_scale=150.0, directions=None):
    plant = Plant.from_config(cfg)
    model = MpcModel(plant, N, 60.0)
    w = synthetic_w(N + 1, seed=3, scale=w_scale)
    model.set_inputs(w[1:], 10.0, 50.0, -20.0, soc_fraction * plant.bes.energy_mwh)
    model.set_directions(directions)
    return model


def test_compiled_solve_matches_clarabel(cfg):
    model = solved_model(cfg, directions=np.arange(N) % 3 > 0)
    qp = CompiledQp(model.problem, OsqpSettings(polishing=True))
    info = qp.solve(values=model.values)
    assert info.solved
    model.sync()
    model.problem.solve(solver=cp.CLARABEL)
    assert info.objective == pytest.approx(model.problem.value, rel=1e-6)
    np.testing.assert_allclose(qp.value(model.p_d), model.p_d.value, atol=1e-5)


def test_compiled_data_are_the_problem(cfg):
    """P, A and the bounds hold the cvxpy problem: its optimum is feasible and has its value."""
    model = solved_model(cfg, directions=np.arange(N) % 3 > 0)
    qp = CompiledQp(model.problem, OsqpSettings())
    model.sync()
    model.problem.solve(solver=cp.CLARABEL)
    columns = np.arange(qp.n, dtype=float)   # qp.value of this "solution": the columns
    x = np.zeros(qp.n)
    for v in model.problem.variables():
        x[qp.value(v, columns).astype(int)] = v.value
    lower, upper = qp.bounds(model.values)
    ax = qp.A @ x
    assert np.all(ax >= lower - 1e-7) and np.all(ax <= upper + 1e-7)
    assert np.sum(np.isclose(ax, lower, atol=1e-7) | np.isclose(ax, upper, atol=1e-7)) > N
    assert 0.5 * x @ (qp.P @ x) == pytest.approx(model.problem.value, rel=1e-9)
    # stages: each variable's entries run 0, 1, … along its time axis
    stages = qp.column_stages()
    for v in model.problem.variables():
        np.testing.assert_array_equal(
            stages[qp.value(v, columns).astype(int)], np.arange(v.size))


def test_fixed_directions_never_charge_and_discharge_together(cfg):
    directions = np.arange(N) % 2 == 0
    model = solved_model(cfg, soc_fraction=0.9, directions=directions)
    qp = CompiledQp(model.problem, OsqpSettings(polishing=True))
    assert qp.solve(values=model.values).solved
    pred = model.prediction(qp.value)
    assert np.all(pred.charge[directions] <= 1e-9) and np.all(pred.discharge[~directions]
                                                              <= 1e-9)


def test_relaxation_is_loose_at_high_soc(cfg):
    """Above E/2 the relaxation dissipates energy by charging and discharging at once."""
    model = solved_model(cfg, soc_fraction=0.9, w_scale=20.0)
    qp = CompiledQp(model.problem, OsqpSettings(polishing=True))
    assert qp.solve(values=model.values).solved
    pred = model.prediction(qp.value)
    assert np.max(np.minimum(pred.discharge, pred.charge)) > 10.0


def test_shift_warm_start_moves_the_solution_one_stage(cfg):
    model = solved_model(cfg)
    qp = CompiledQp(model.problem, OsqpSettings(polishing=True))
    qp.solve(values=model.values)
    e = qp.value(model.e).copy()
    qp.shift_warm_start()
    qp.solver.update_settings(max_iter=1, check_termination=0, polishing=False)
    # after one iteration from the shifted start, stage t is near the old stage t+1
    qp.solve(values=model.values)
    assert np.max(np.abs(qp.value(model.e)[:-2] - e[1:-1])) < 0.05


def test_model_rejects_negative_soc_weight_and_short_horizon(cfg):
    plant = Plant.from_config(cfg)
    with pytest.raises(AgcctlError, match="w_e"):
        MpcModel(plant, N, -1.0)
    with pytest.raises(AgcctlError, match="horizon"):
        MpcModel(plant, 1, 60.0)
