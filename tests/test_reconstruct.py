"""Round trip: simulate the PJM loop on a known w, reconstruct w from its RegA and RegD."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from conftest import DYNAMICS, with_dynamics

from agcctl.config import AgcConfig, Config, PjmConfig
from agcctl.controllers import build_controller
from agcctl.data.reconstruct import reconstruct, reconstruct_frame, remove_responses
from agcctl.data.synthetic import SyntheticAceParams, generate_ace
from agcctl.errors import ConfigError, DataError
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate

PRE_2017 = Config(pjm=PjmConfig(conditional=False, neutrality_horizon_s=900.0))


def closed_loop(cfg: Config, w: np.ndarray):
    return simulate(build_controller(cfg, "pjm"), w, Plant.from_config(cfg),
                    PlantState.from_config(cfg))


def per_unit(x: np.ndarray, cap: float, digits: int | None) -> np.ndarray:
    """Normalize as PJM publishes, optionally rounded to ``digits`` significant digits."""
    pu = x / cap
    return pu if digits is None else np.array([float(f"{v:.{digits}g}") for v in pu])


@pytest.fixture(scope="module")
def w_day() -> np.ndarray:
    return generate_ace(SyntheticAceParams(), 1, seed=3)


@pytest.mark.parametrize("cfg", [Config(), PRE_2017,
                                 with_dynamics(Config(), *DYNAMICS["filter+lag"])],
                         ids=["conditional", "pre-2017", "conditional-filter+lag"])
@pytest.mark.parametrize(("digits", "tolerance_mw"), [(None, 1e-8), (10, 1e-3)])
def test_round_trip_recovers_w(w_day, cfg, digits, tolerance_mw):
    sim = closed_loop(cfg, w_day)
    c_a, c_d = cfg.generator.capacity_mw, cfg.bes.power_mw
    rega = per_unit(sim["rega"], c_a, digits) * c_a
    regd = per_unit(sim["regd"], c_d, digits) * c_d
    assert np.mean(np.abs(rega) >= c_a) > 0.005  # the record does saturate RegA
    rec = reconstruct(rega, regd, cfg)
    assert rec.w.size == w_day.size - 1
    error = np.abs(rec.w - w_day[:-1])
    exact = rec.recovered[:-1] & rec.recovered[1:]  # w[k] needs I[k] and I[k+1] ...
    if Plant.from_config(cfg).agc.ace_gamma != 1.0:
        exact[1:] &= rec.recovered[:-2]  # ... and, through the ACE filter's inverse, I[k−1]
    assert exact.mean() > 0.98
    # inverting the ACE filter divides what the integrator shows by γ: so does its rounding
    assert error[:-1][exact].max() < tolerance_mw / Plant.from_config(cfg).agc.ace_gamma
    np.testing.assert_allclose(rec.pg, sim["pg"][:-1], atol=1e-9)
    np.testing.assert_allclose(rec.soc, sim["soc"][:-1], atol=1e-3 if digits else 1e-9)
    # where RegA and RegD are both clipped, I is interpolated: P_ace keeps its integral,
    # so the mean ACE² stays close even though single ticks there are off
    true_ace2 = np.mean(sim["p_ace"][:-1] ** 2)
    assert np.mean(rec.p_ace ** 2) == pytest.approx(true_ace2, rel=0.05)


def test_unrecoverable_ticks_are_flagged_not_hidden(w_day):
    sim = closed_loop(Config(), 3.0 * w_day)  # drive both signals into their clips
    rec = reconstruct(sim["rega"], sim["regd"], Config())
    both = (np.abs(sim["rega"]) >= 400.0) & (np.abs(sim["regd"]) >= 200.0)
    assert both.any()
    assert not rec.recovered[both[:-1]].any()


def test_remove_responses_of_the_true_integral_is_exact(w_day):
    sim = closed_loop(Config(), w_day)
    integral = np.r_[sim["integral"], sim.final.integral]
    rec = remove_responses(integral, sim["rega"], sim["regd"], Config())
    np.testing.assert_allclose(rec.w, w_day, atol=1e-8)
    np.testing.assert_allclose(rec.p_ace, sim["p_ace"], atol=1e-8)


def test_frame_reconstruction_per_segment(w_day):
    cfg = Config()
    sim = closed_loop(cfg, w_day[:2000])
    t = pd.date_range("2016-03-01", periods=2000, freq="2s")
    frame = pd.DataFrame({"rega": sim["rega"] / 400.0, "regd": sim["regd"] / 200.0}, index=t)
    out = reconstruct_frame(frame, cfg)
    np.testing.assert_allclose(out["ace_mw"].to_numpy(), w_day[:1999], atol=1e-8)
    two = pd.concat([frame, frame.set_axis(t + pd.Timedelta(days=1))])
    assert len(reconstruct_frame(two, cfg)) == 2 * 1999
    with pytest.raises(DataError, match="no regd column"):
        reconstruct_frame(frame[["rega"]], cfg, source="x.parquet")


def test_needs_kp_zero_and_positive_ki():
    with pytest.raises(ConfigError, match="agc.kp"):
        reconstruct(np.zeros(5), np.zeros(5), dataclasses.replace(Config(), agc=AgcConfig(kp=1.0)))
    with pytest.raises(ConfigError, match="agc.ki_per_min"):
        reconstruct(np.zeros(5), np.zeros(5),
                    dataclasses.replace(Config(), agc=AgcConfig(ki_per_min=0.0)))


def test_bad_series():
    with pytest.raises(DataError, match="equal lengths"):
        reconstruct(np.zeros(5), np.zeros(4), Config())
    with pytest.raises(DataError, match="non-finite value at tick 2"):
        reconstruct(np.array([0.0, 0.0, np.nan]), np.zeros(3), Config())
