"""The linear sampled loop of ``agcctl analyze``: it is the simulator's loop for small signals."""

import json
import os
import subprocess
import sys
from typing import NamedTuple

import law_support
import numba
import numpy as np
import pytest
from conftest import DYNAMICS, with_dynamics
from hostile_support import assert_one_line, run_cli

from agcctl.analysis import frequency_response, linearize, loop_report, margins, stability
from agcctl.config import config_from_dict, load_config
from agcctl.controllers import build_controller
from agcctl.controllers.base import AgcController
from agcctl.model.loop import Plant, PlantState
from agcctl.model.plant import clip
from agcctl.sim.simulate import simulate_fast

GM_TOLERANCE_DB = 1e-3
"""Gain margins of agcctl and of python-control's 'frd' method agree to this (docs)."""

PM_TOLERANCE_DEG = 1e-2
"""Phase margins agree to this (docs/analysis.md)."""

FAR_LIMITS = {
    "bes": {"power_mw": 1e4, "duration_min": 6.0, "charge_efficiency": 1.0,
            "discharge_efficiency": 1.0},
    "generator": {"capacity_mw": 1e5, "deadband_fraction": 0.0},
}
"""A plant whose limits a ±20 MW signal never reaches, and whose SoC update is linear."""


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
@pytest.mark.parametrize("name", ["pjm", "lqr", "lookup"])
def test_the_linear_model_gives_the_simulators_p_ace_for_small_signals(name, dynamics):
    cfg = with_dynamics(config_from_dict(FAR_LIMITS), *DYNAMICS[dynamics])
    plant = Plant.from_config(cfg)
    loop = linearize(build_controller(cfg, name), plant, soc_fraction=0.5)
    w = 20.0 * np.sin(np.arange(3000) / 17.0) + np.random.default_rng(0).normal(0, 5, 3000)
    sim = simulate_fast(build_controller(cfg, name), w, plant, PlantState.from_config(cfg))
    x = np.zeros(loop.a.shape[0])  # deviation from the operating point (an equilibrium)
    p_ace = np.empty(w.size)
    for k in range(w.size):
        p_ace[k] = loop.c[0] @ x + loop.d[0, 0] * w[k]
        x = loop.a @ x + loop.b[:, 0] * w[k]
    assert np.max(np.abs(sim["p_ace"])) > 5.0  # the loop did move
    np.testing.assert_allclose(p_ace, sim["p_ace"], rtol=0, atol=1e-9)


def test_the_paper_gains_put_a_pole_near_minus_one_and_a_smaller_gain_moves_it():
    cfg = load_config("size-400mw-15min")
    paper = loop_report(linearize(build_controller(cfg, "lookup"), Plant.from_config(cfg)))
    assert min(re for re, _ in paper["poles"]) < -0.95
    assert paper["gain_margin_db"] < 1.0
    half = config_from_dict({"bes": {"power_mw": 400.0, "duration_min": 15.0},
                             "lookup": {"kp": 0.5}})
    tuned = loop_report(linearize(build_controller(half, "lookup"), Plant.from_config(half)))
    assert -0.7 < min(re for re, _ in tuned["poles"]) and tuned["gain_margin_db"] > 3.0


def test_analyze_json_plot_and_bad_input_on_the_command_line(tmp_path):
    done = run_cli("analyze", "--controller", "lqr", "--json", "--plot", "fig", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert {"poles", "spectral_radius", "gain_margin_db", "phase_margin_deg"} <= set(report)
    assert report["spectral_radius"] < 1.0 and len(report["poles"]) == 6  # + RegD[k−1]
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == ["bode.png", "nyquist.png",
                                                                    "poles.png"]
    for args, message in ((("--controller", "mpc"), "unknown controller 'mpc'; expected one of"),
                          (("--soc", "1.5"), "--soc 1.5: expected"),
                          (("--controller", "nope"), "unknown controller 'nope'")):
        done = run_cli("analyze", *args, cwd=tmp_path)
        assert done.returncode == 2
        assert_one_line(done.stderr, message)


class DeadbandParams(NamedTuple):
    gain: float
    band_mw: float
    regd_cap_mw: float


@numba.njit
def deadband_law(p_ace, integral, soc, rega, p_agc, s0, s1, p, table):
    seen = 0.0 if abs(p_ace) < p.band_mw else p_ace
    return clip(-p.gain * seen, p.regd_cap_mw), s0, s1


class DeadbandController(AgcController):
    """A law nothing in agcctl knows: proportional RegD with a deadband on P_ace."""

    name = "test_deadband"
    law = deadband_law
    params_type = DeadbandParams

    @classmethod
    def from_config(cls, cfg, agc, table=None):
        return cls(agc, DeadbandParams(0.5, 5.0, cfg.bes.power_mw))


@pytest.fixture(scope="module", autouse=True)
def registered():
    yield from law_support.registered(DeadbandController)


def _law(band_mw, cap_mw):
    cfg = load_config("size-200mw-15min")
    return DeadbandController(Plant.from_config(cfg).agc, DeadbandParams(0.5, band_mw, cap_mw))


def test_a_deadband_or_a_clip_at_the_operating_point_is_said_in_one_line():
    plant = Plant.from_config(load_config("size-200mw-15min"))
    deadband = linearize(_law(5.0, 200.0), plant)
    assert deadband.nonlinear is not None and "\n" not in deadband.nonlinear
    assert "dregd/dp_ace is 0 by central differences" in deadband.nonlinear
    assert "for a step of +10" in deadband.nonlinear and "p_ace" in deadband.nonlinear
    clipped = linearize(_law(0.0, 0.5), plant)  # RegD clipped at ±0.5 MW
    assert "dregd/dp_ace is -0.5 by central differences" in clipped.nonlinear
    assert "for a step of +1" in clipped.nonlinear
    kink = linearize(_law(0.0, 0.0), plant)  # clipped at 0: the slope is 0 everywhere
    assert kink.nonlinear is None
    assert linearize(_law(0.0, 200.0), plant).nonlinear is None
    for name in ("pjm", "lqr"):
        cfg = load_config("size-200mw-15min")
        assert linearize(build_controller(cfg, name), plant).nonlinear is None


def test_a_kink_of_the_law_at_the_operating_point_is_nonlinear_and_averaged():
    cfg = load_config("size-200mw-15min")
    table = np.full(cfg.lookup.bins, 8.0)
    table[cfg.lookup.bins // 2:] = 10.0  # f_SoC jumps at E/2: RegD has a kink in S there
    loop = linearize(build_controller(cfg, "lookup", table), Plant.from_config(cfg))
    assert "dregd/dsoc is 9 by central differences" in loop.nonlinear
    assert "but 10 for a step of +" in loop.nonlinear


def test_marginal_poles_are_marginal_within_the_stated_tolerance():
    assert stability([0.5, 1.0 + 9e-16]) == "marginal"
    assert stability([0.5, -1.0 + 1e-10]) == "marginal"
    assert stability([0.5, 1.0 + 1e-6]) == "unstable"
    assert stability([0.5, 1.0 - 1e-6]) == "stable"
    cfg = load_config("size-200mw-15min")
    report = loop_report(linearize(build_controller(cfg, "pjm"), Plant.from_config(cfg)))
    # the SoC integrator PJM's law never sees, within rounding of |z| = 1
    assert report["stability"] == "marginal" and report["marginal_poles"] == 1
    assert report["step_settles"] and report["step_settling_ticks"] > 0


@pytest.mark.parametrize("name,kp", [("pjm", None), ("lqr", None), ("lookup", None),
                                     ("lookup", 0.5), ("lookup", 1.5)])
def test_margins_agree_with_python_controls_frequency_response_method(name, kp):
    import control

    cfg = load_config("size-200mw-15min")
    if kp is not None:
        cfg = config_from_dict({"bes": {"power_mw": 200.0, "duration_min": 15.0},
                                "lookup": {"kp": kp}})
    loop = linearize(build_controller(cfg, name), Plant.from_config(cfg))
    ours = margins(loop)
    nyquist = np.pi / loop.dt_s
    # past the Nyquist frequency by a little: L's imaginary part changes sign there, so the
    # phase crossover at z = −1 is a crossing python-control finds
    omega = np.append(np.geomspace(1e-7 * nyquist, nyquist, 5000), 1.001 * nyquist)
    transfer = loop.loop_transfer()
    np.testing.assert_allclose(frequency_response(loop, omega[:-1]),
                               transfer(np.exp(1j * omega[:-1] * loop.dt_s)), rtol=1e-7,
                               atol=1e-12)
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(control.frd(transfer, omega),
                                                          method="frd")
    theirs = {"gain_margin_db": (20 * np.log10(gm), GM_TOLERANCE_DB, 0),
              "phase_crossover_rad_s": (wpc, 0, 1e-4),
              "phase_margin_deg": (abs(pm), PM_TOLERANCE_DEG, 0),
              "gain_crossover_rad_s": (wgc, 0, 1e-4),
              "stability_margin": (sm, 1e-4, 0)}
    for key, (value, abs_tol, rel_tol) in theirs.items():
        if ours[key] is None:  # no crossing: python-control says inf (nan for its frequency)
            assert not np.isfinite(value), (key, value)
        else:
            assert ours[key] == pytest.approx(value, abs=abs_tol, rel=rel_tol), key
    assert ours["gain_margin_db"] is not None  # every one of these loops has one


@pytest.mark.parametrize("name", ["pjm", "lqr"])
def test_the_gain_margin_is_the_loop_gain_that_puts_a_pole_on_the_unit_circle(name):
    cfg = load_config("size-200mw-15min")
    loop = linearize(build_controller(cfg, name), Plant.from_config(cfg))
    ours = margins(loop)

    def closed(gain):  # the loop closed with u = gain·RegD
        return stability(np.linalg.eigvals(loop.a_open + gain * loop.b_open @ loop.c_open))

    np.testing.assert_allclose(loop.a_open + loop.b_open @ loop.c_open, loop.a, atol=1e-12)
    k = 10 ** (ours["gain_margin_db"] / 20)
    assert closed(1.0) != "unstable" and closed(0.999 * k) != "unstable"
    assert closed(1.001 * k) == "unstable"
    at = complex(frequency_response(loop, np.array([ours["gain_crossover_rad_s"]]))[0])
    assert abs(at) == pytest.approx(1.0, abs=1e-9)
    assert 180 - abs(np.degrees(np.angle(at))) == pytest.approx(ours["phase_margin_deg"])


def test_an_unstable_loop_is_reported_without_warnings_or_a_settling_time(tmp_path):
    (tmp_path / "fast.toml").write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n"
                                        "[lookup]\nkp = 1.5\n")  # a pole near −1.5
    done = run_cli("analyze", "--config", "fast.toml", "--json", cwd=tmp_path)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    report = json.loads(done.stdout)
    assert report["stability"] == "unstable" and report["spectral_radius"] > 1.4
    assert report["step_settles"] is False and report["step_settling_ticks"] is None
    assert "grows without bound" in report["null_values"]["step_settling_ticks"]
    done = run_cli("analyze", "--config", "fast.toml", cwd=tmp_path)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert "unstable: spectral radius" in done.stdout
    assert "does not settle (the loop is unstable" in done.stdout
    assert "settling 0" not in done.stdout and "after 0 ticks" not in done.stdout


@pytest.mark.parametrize("args", [("analyze", "--controller", "lqr", "--json"),
                                  ("analyze",), ("config-keys",)])
def test_a_closed_stdout_is_one_line_and_exit_2(tmp_path, args):
    done = subprocess.run([sys.executable, "-m", "agcctl", *args], stderr=subprocess.PIPE,
                          text=True, timeout=600, cwd=tmp_path,
                          preexec_fn=lambda: os.close(1))  # stdout closed
    assert done.returncode == 2
    assert_one_line(done.stderr, f"{args[0]}: standard output is closed")
