"""Causal forecasts of the ACE and the deployable MPC that uses them."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import synthetic_w

from agcctl.config import Config
from agcctl.errors import AgcctlError, DataError
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc import HindsightForecast, MpcController
from agcctl.mpc.forecast import ArForecast, Forecast, PersistenceForecast
from agcctl.sim.simulate import simulate_reference

N = 30
TICKS = 120


def mpc_cfg() -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, horizon_ticks=N))


def run_mpc(forecast, w):
    cfg = mpc_cfg()
    controller = MpcController(cfg, forecast)
    return simulate_reference(controller, w, Plant.from_config(cfg),
                              PlantState.from_config(cfg)), controller


@pytest.mark.parametrize("forecast", [HindsightForecast(np.zeros(5)), PersistenceForecast(),
                                      ArForecast([0.5], 0.0)])
def test_every_forecast_follows_the_protocol(forecast):
    assert isinstance(forecast, Forecast)


def test_persistence_holds_the_last_measurement():
    f = PersistenceForecast()
    f.observe(3, 12.5)
    np.testing.assert_array_equal(f.window(3, 4), [12.5] * 4)
    with pytest.raises(AgcctlError, match="expected tick 4"):
        f.observe(6, 1.0)
    with pytest.raises(AgcctlError, match="needs the measurement of tick 5"):
        f.window(5, 4)
    f.reset()
    f.observe(10, 2.0)  # a new run may start anywhere
    assert f.window(10, 1)[0] == 2.0


def test_the_ar_fit_recovers_a_known_model_and_iterates_it():
    rng = np.random.default_rng(1)
    a = [0.6, 0.25, -0.1]
    x = np.zeros(20_000)
    for k in range(3, x.size):
        x[k] = a[0] * x[k - 1] + a[1] * x[k - 2] + a[2] * x[k - 3] + rng.normal()
    model = ArForecast.fit(x + 40.0, order=3)
    np.testing.assert_allclose(model.coefficients, a, atol=0.02)
    assert model.mean == pytest.approx(40.0, abs=0.2)
    for k, value in enumerate([1.0, -2.0, 3.0]):
        model.observe(k, 40.0 + value)
    # the j-step prediction is the model applied to its own predictions
    history = [40.0 + v - model.mean for v in (3.0, -2.0, 1.0)]  # newest first
    expected = []
    for _ in range(5):
        nxt = float(np.dot(model.coefficients, history))
        expected.append(model.mean + nxt)
        history = [nxt, *history[:-1]]
    np.testing.assert_allclose(model.window(2, 5), expected, rtol=1e-12)


def test_an_ar_fit_on_too_little_data_is_refused():
    with pytest.raises(DataError, match="needs at least 80 ticks"):
        ArForecast.fit(np.zeros(50), order=8)


@pytest.mark.parametrize("make", [PersistenceForecast,
                                  lambda: ArForecast.fit(synthetic_w(5_000, seed=3), 4)])
def test_a_causal_mpc_reads_nothing_of_the_future(make):
    w = synthetic_w(TICKS, seed=7)
    cut = 60
    other = w.copy()
    other[cut + 1:] = -other[cut + 1:] + 50.0  # a different future after tick ``cut``
    first, _ = run_mpc(make(), w)
    second, _ = run_mpc(make(), other)
    np.testing.assert_array_equal(first["regd"][:cut + 1], second["regd"][:cut + 1])
    assert not np.array_equal(first["regd"], second["regd"])


def test_the_hindsight_mpc_does_see_the_future():
    w = synthetic_w(TICKS + N + 1, seed=7)
    other = w.copy()
    other[61:] += 80.0
    first, _ = run_mpc(HindsightForecast(w), w[:TICKS])
    second, _ = run_mpc(HindsightForecast(other), other[:TICKS])
    assert not np.array_equal(first["regd"][:61], second["regd"][:61])


def test_the_hindsight_forecast_still_refuses_a_loop_it_is_not_aligned_with():
    w = synthetic_w(TICKS + N + 1, seed=7)
    with pytest.raises(AgcctlError, match="does not match the forecast at tick 0"):
        run_mpc(HindsightForecast(w + 1.0), w[:TICKS])


# ------------------------------------------------------------------- agcctl mpc --forecast
def small_config(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(f"[bes]\npower_mw = 200.0\nduration_min = 15.0\n[mpc]\nhorizon_ticks = {N}\n")
    return cfg


def test_agcctl_mpc_runs_on_a_causal_forecast_and_says_so(tmp_path, capsys):
    from agcctl.cli import main

    out = tmp_path / "out"
    days = 60 * 2.0 / 86400
    assert main(["mpc", "--config", str(small_config(tmp_path)), "--days", str(days),
                 "--forecast", "ar", "--compare", "pjm", "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["forecast"] == "ar" and summary["ticks"] == 60
    assert "mpc on ar (N = 30" in capsys.readouterr().out


def test_the_ar_forecast_is_refused_where_it_would_be_fitted_on_the_days_it_forecasts(
        tmp_path, capsys):
    from agcctl.cli import main

    assert main(["mpc", "--config", str(small_config(tmp_path)), "--split", "train",
                 "--days", "0.001", "--forecast", "ar", "--no-progress",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--forecast ar: fitted on the training split" in err[0]
    assert not (tmp_path / "out").exists()
