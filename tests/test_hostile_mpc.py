"""Hostile input to the MPC's solver path: a refused update or a failed solve is a failure.

OSQP (>= 1.0) refuses a bound update with l > u by returning an exit flag and printing
``ERROR in osqp_update_data_vec: Problem data validation.``; its Python wrapper drops the
flag and keeps the previous bounds, so the next solve answered the previous problem with
status ``solved`` (a stale plan counted as solved). Each member of the class is checked
here: the update refused (by the check in :mod:`agcctl.mpc.qp` and by OSQP itself), the
warm start and the time limit refused, a nonzero exit flag of the solve, a status other
than solved (iteration limit, primal infeasible, non-convex) and a non-finite solution.
"""

import dataclasses
from types import SimpleNamespace

import numpy as np
import osqp
import pytest
from conftest import synthetic_w

import agcctl.mpc.qp as qp_module
from agcctl.config import Config
from agcctl.controllers import Observation, build_controller
from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc import HindsightForecast, MpcController
from agcctl.mpc.model import MpcModel
from agcctl.mpc.qp import (
    NON_FINITE_STATUS,
    SETTINGS_REJECTED_STATUS,
    SOLVE_ERROR_STATUS,
    START_REJECTED_STATUS,
    UPDATE_REJECTED_STATUS,
    CompiledQp,
    OsqpSettings,
    SolveInfo,
)
from agcctl.mpc.run import simulate_mpc
from agcctl.sim.simulate import simulate_reference

N = 30
ABSURD_MW = 1e33
"""Finite (the forecast takes it), but 5e30 per unit: past OSQP's infinity of 1e30."""


def mpc_cfg(**mpc) -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, mpc=dataclasses.replace(
        cfg.mpc, horizon_ticks=N, time_budget_s=60.0, **mpc))


@pytest.fixture(scope="module")
def w():
    return synthetic_w(120, seed=7)


def compiled(settings: OsqpSettings | None = None):
    cfg = Config()
    model = MpcModel(Plant.from_config(cfg), N, 60.0)
    return cfg, model, CompiledQp(model.problem, settings or OsqpSettings())


def set_window(cfg, model, w, soc=None, discharging=None):
    model.set_inputs(w[1:N + 1], 0.0, 0.0, 0.0,
                     0.5 * cfg.bes.energy_mwh if soc is None else soc)
    model.set_directions(discharging)


def solve_good(cfg, model, qp, w):
    set_window(cfg, model, w)
    info = qp.solve(values=model.values)
    assert info.solved and info.status == "solved" and info.detail == ""
    assert np.isfinite(info.objective)
    return qp.x.copy(), qp.y.copy(), info.objective


def assert_failed_and_kept(info, status, x, y, qp):
    assert not info.solved and info.status == status
    assert np.isnan(info.objective) and info.detail
    np.testing.assert_array_equal(qp.x, x)   # the last accepted solution, never the new one
    np.testing.assert_array_equal(qp.y, y)


# ---- the reproducer: an absurd forecast in closed loop ------------------------------------


def test_absurd_forecast_goes_to_the_fallback_not_to_solved(w, capfd):
    bad = w.copy()
    bad[45:] = ABSURD_MW       # a plan made at tick k reads w[k+1 … k+N]: from tick 15 on
    cfg = mpc_cfg()
    controller = MpcController(cfg, HindsightForecast(bad))
    result = simulate_reference(controller, bad[:40], Plant.from_config(cfg),
                                PlantState.from_config(cfg))
    c = controller.stats.counts
    assert c["replans"] == 40
    assert c["update_rejected"] == c["status:update rejected"] == c["solve_failures"] == 25
    assert c["status:solved"] + c["solve_failures"] == c["solves"]
    assert c["fallback_plan_moves"] == 25 and c["fallback_pjm_moves"] == 0
    # the moves after tick 14 are the rest of the plan made at tick 14
    np.testing.assert_array_equal(result["regd"][15:40], controller.plan.regd[1:26])
    events = controller.stats.events
    assert len(events) == 25 and events[0].startswith("tick 15: update rejected: ")
    assert "OSQP's infinity" in events[0]
    out, err = capfd.readouterr()
    assert "osqp_update_data_vec" not in out + err


def test_events_are_capped(w, monkeypatch):
    monkeypatch.setattr("agcctl.mpc.controller.MAX_EVENTS", 3)
    bad = w.copy()
    bad[45:] = ABSURD_MW        # read ahead only: the loop itself stops before tick 45
    run = simulate_mpc(mpc_cfg(), bad, 40)
    assert run.stats.counts["update_rejected"] == 25 and len(run.stats.events) == 3


# ---- the update refused --------------------------------------------------------------------


@pytest.mark.parametrize("value, words", [
    (np.nan, "NaN"), (np.inf, "lower bounds are beyond OSQP's infinity"),
    (-np.inf, "upper bounds are beyond OSQP's infinity"),
    (ABSURD_MW, "lower bounds are beyond OSQP's infinity 1e+30"),
    (-ABSURD_MW, "upper bounds are beyond OSQP's infinity 1e+30")])
def test_bad_bounds_never_reach_osqp_and_keep_the_solution(w, capfd, value, words):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    hostile = w.copy()
    hostile[N // 2] = value
    set_window(cfg, model, hostile)
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, UPDATE_REJECTED_STATUS, x, y, qp)
    assert words in info.detail and info.iterations == 0
    out, err = capfd.readouterr()
    assert "ERROR" not in out + err
    # good data again: solved (OSQP's tolerance apart from the first answer)
    assert solve_good(cfg, model, qp, w)[2] == pytest.approx(objective, rel=1e-3)


@pytest.mark.parametrize("parameter, value, words", [
    ("pg1", np.nan, "1 lower bounds are NaN"),
    ("discharge_cap", -1.0, f"{N} rows have l > u (first: row "),   # 0 ≤ p_d ≤ −1
    ("rega_lower", 2.0, "rows have l > u")])                          # 2 ≤ RegA ≤ 1
def test_bad_parameters_are_refused(w, parameter, value, words):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    model.values[getattr(model, parameter).id][...] = value
    if parameter == "rega_lower":
        model.values[model.rega_upper.id][...] = 1.0
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, UPDATE_REJECTED_STATUS, x, y, qp)
    assert words in info.detail


def test_update_osqp_itself_refuses_is_caught(w, monkeypatch, capfd):
    # without the check here, OSQP sees l > u: its exit flag must be read, not dropped
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    monkeypatch.setattr(qp_module, "_bounds_problem", lambda *args: "")
    hostile = w.copy()
    hostile[3] = ABSURD_MW
    set_window(cfg, model, hostile)
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, UPDATE_REJECTED_STATUS, x, y, qp)
    assert info.detail == "osqp_update_data_vec returned 1 (OSQP_DATA_VALIDATION_ERROR)"
    assert "osqp_update_data_vec" in "".join(capfd.readouterr())   # OSQP printed it
    solve_good(cfg, model, qp, w)


def test_update_through_the_public_wrapper_still_checks(w, monkeypatch):
    # an osqp whose wrapper has no inner solver object: the public calls, the check here
    cfg, model, qp = compiled()
    monkeypatch.setattr(qp, "_raw", None)
    x, y, objective = solve_good(cfg, model, qp, w)
    hostile = w.copy()
    hostile[3] = np.nan
    set_window(cfg, model, hostile)
    assert_failed_and_kept(qp.solve(values=model.values), UPDATE_REJECTED_STATUS, x, y, qp)

    def raising(**kwargs):
        raise osqp.OSQPException(1)

    monkeypatch.setattr(qp.solver, "update", raising)
    set_window(cfg, model, w)
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, UPDATE_REJECTED_STATUS, x, y, qp)
    assert "OSQP_DATA_VALIDATION_ERROR" in info.detail


def test_refused_time_limit_is_a_failure(w, monkeypatch):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)

    def raising(**kwargs):
        raise osqp.OSQPException(2)

    monkeypatch.setattr(qp.solver, "update_settings", raising)
    info = qp.solve(time_limit_s=0.5, values=model.values)
    assert_failed_and_kept(info, SETTINGS_REJECTED_STATUS, x, y, qp)
    assert "OSQP_SETTINGS_VALIDATION_ERROR" in info.detail


def test_refused_warm_start_fails_the_next_solve_only(w, monkeypatch):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    warm_start = qp.solver.warm_start
    monkeypatch.setattr(qp.solver, "warm_start", lambda **kwargs: 6)
    assert qp.warm_start(x, y) is False
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, START_REJECTED_STATUS, x, y, qp)
    assert "OSQP_WORKSPACE_NOT_INIT_ERROR" in info.detail
    monkeypatch.setattr(qp.solver, "warm_start", warm_start)
    assert qp.solve(values=model.values).solved


def test_non_finite_warm_start_is_not_passed_on(w):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    assert qp.warm_start(np.full(qp.n, np.nan), y) is False
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, START_REJECTED_STATUS, x, y, qp)
    assert qp.solve(values=model.values).solved


# ---- statuses other than solved ------------------------------------------------------------


def test_iteration_limit_is_a_failure(w):
    cfg, model, qp = compiled(OsqpSettings(max_iter=1))
    set_window(cfg, model, w)
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, "maximum iterations reached", np.zeros(qp.n),
                           np.zeros(qp.m), qp)
    assert "after 1 iterations" in info.detail


def test_primal_infeasible_is_a_failure(w):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    # SoC far above its maximum and only charging allowed: no plan keeps S ≤ S_max
    set_window(cfg, model, w, soc=10 * cfg.bes.energy_mwh, discharging=np.zeros(N, bool))
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, "primal infeasible", x, y, qp)
    assert solve_good(cfg, model, qp, w)[2] == pytest.approx(objective, rel=1e-3)


class FakeSolve:
    """Stands in for OSQP's solve: the real update, then a made-up outcome."""

    def __init__(self, raw, status, status_val, x=None, y=None, obj_val=1.0, flag=0):
        self.raw = raw
        self.flag = flag
        self.info = SimpleNamespace(status=status, status_val=status_val, iter=7,
                                    run_time=1e-4, obj_val=obj_val, status_polish=0)
        self.solution = SimpleNamespace(x=x, y=y)

    def update_data_vec(self, **kwargs):
        return self.raw.update_data_vec(**kwargs)

    def solve(self):
        return self.flag


def fake(qp, monkeypatch, status, status_val, **kwargs):
    outcome = dict(x=np.ones(qp.n), y=np.ones(qp.m))
    outcome.update(kwargs)
    monkeypatch.setattr(qp, "_raw", FakeSolve(qp._raw, status, status_val, **outcome))


def test_non_convex_status_is_a_failure(w, monkeypatch):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    fake(qp, monkeypatch, "problem non convex", osqp.SolverStatus.OSQP_NON_CVX,
         obj_val=np.nan)
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, "problem non convex", x, y, qp)


@pytest.mark.parametrize("part", ["x", "y", "obj_val"])
def test_non_finite_solution_is_a_failure(w, monkeypatch, part):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    bad = {"x": np.ones(qp.n), "y": np.ones(qp.m), "obj_val": 1.0}
    bad[part] = np.full_like(bad[part], np.nan) if part != "obj_val" else np.inf
    fake(qp, monkeypatch, "solved", osqp.SolverStatus.OSQP_SOLVED, **bad)
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, NON_FINITE_STATUS, x, y, qp)
    assert info.detail.startswith("OSQP status 'solved' but ")


def test_nonzero_exit_flag_of_the_solve_is_a_failure(w, monkeypatch):
    cfg, model, qp = compiled()
    x, y, objective = solve_good(cfg, model, qp, w)
    fake(qp, monkeypatch, "solved", osqp.SolverStatus.OSQP_SOLVED, flag=6)
    info = qp.solve(values=model.values)
    assert_failed_and_kept(info, SOLVE_ERROR_STATUS, x, y, qp)
    assert "OSQP_WORKSPACE_NOT_INIT_ERROR" in info.detail


# ---- the controller: every failure goes to the fallback and the counters -------------------


def test_iteration_limit_in_closed_loop_means_pjm_throughout(w):
    cfg = mpc_cfg(max_iter=1)
    run = simulate_mpc(cfg, w, 20)
    pjm = simulate_reference(build_controller(cfg, "pjm"), w[:20], Plant.from_config(cfg),
                             PlantState.from_config(cfg))
    np.testing.assert_array_equal(run.result.data, pjm.data)
    c = run.stats.counts
    # two solves a tick: the relaxation, then the first plan from zeros in its place
    assert c["status:maximum iterations reached"] == c["solve_failures"] == c["solves"] == 40
    assert c["fallback_pjm_moves"] == 20 and "status:solved" not in c


@pytest.mark.parametrize("status, counter", [
    (UPDATE_REJECTED_STATUS, "update_rejected"), (NON_FINITE_STATUS, "non_finite_solutions"),
    ("maximum iterations reached", None), ("primal infeasible", None),
    ("problem non convex", None), (START_REJECTED_STATUS, None),
    (SETTINGS_REJECTED_STATUS, None), (SOLVE_ERROR_STATUS, None)])
def test_every_failure_kind_goes_to_the_fallback(w, status, counter):
    cfg = mpc_cfg()
    controller = MpcController(cfg, HindsightForecast(w))
    good = 3
    solve = controller.qp.solve

    def failing(*args, **kwargs):
        if controller.stats.counts["replans"] > good:
            return SolveInfo(status, False, 0, 0.0, 0.0, np.nan, detail="made up")
        return solve(*args, **kwargs)

    controller.qp.solve = failing
    n = good + N + 5
    result = simulate_reference(controller, w[:n], Plant.from_config(cfg),
                                PlantState.from_config(cfg))
    np.testing.assert_allclose(result["regd"][good - 1:good - 1 + N], controller.plan.regd)
    c = controller.stats.counts
    assert c[f"status:{status}"] == c["solve_failures"] == n - good
    assert c["fallback_plan_moves"] == N - 1 and c["fallback_pjm_moves"] == n - good - (N - 1)
    if counter:
        assert c[counter] == n - good
    assert controller.stats.events[0] == f"tick {good}: {status}: made up"


@pytest.mark.parametrize("field", ["p_ace", "integral", "pg", "pe"])
def test_non_finite_observation_is_an_error(w, field):
    controller = MpcController(mpc_cfg(), HindsightForecast(w))
    obs = Observation(w[0], 0.0, 25.0, 0.0, 0.0)._replace(**{field: np.nan})
    with pytest.raises(AgcctlError, match=f"observation at tick 0 is not finite: {field} = nan"):
        controller.step(obs)
