"""The shared RegA path and the anti-windup integrator (paper eq. 10)."""

import math

import pytest

from agcctl.config import AgcConfig, GeneratorConfig
from agcctl.model.agc import agc_params, integral_gain, integrator_step, pi_command, rega_step


def params(**kw):
    return agc_params(AgcConfig(**kw), GeneratorConfig(), 2.0)


def test_pi_command_sign_and_gain():
    p = params(kp=0.5)
    assert pi_command(100.0, 10.0, p) == pytest.approx(-0.5 * 100 - 0.4 * 10)


def test_integral_unit_does_not_change_the_law():
    # I in MW·s (τ_I = 1 s) with K_i scaled accordingly gives the same K_i·I.
    assert integral_gain(0.4, 1.0) * 60.0 == pytest.approx(integral_gain(0.4, 60.0) * 1.0)


def test_rega_low_pass_and_clip():
    p = params()
    beta = 1 - math.exp(-2 / 150)
    assert rega_step(10.0, 110.0, p) == pytest.approx(10.0 + beta * 100.0)
    assert rega_step(399.9, 1e6, p) == 400.0
    assert rega_step(-399.9, -1e6, p) == -400.0


def test_integrator_with_anti_windup():
    p = params()
    # I[k+1] = I + (Δ/τ_I)(P_ace + (RegA − Pg') + (RegD − Pe'))
    got = integrator_step(1.0, 30.0, 50.0, 20.0, 45.0, 5.0, p)
    assert got == pytest.approx(1.0 + (2 / 60) * (30.0 + 5.0 + 15.0))


def test_integrator_without_saturation_is_plain_integral():
    p = params()
    assert integrator_step(0.0, 30.0, 7.0, 3.0, 7.0, 3.0, p) == pytest.approx(1.0)
