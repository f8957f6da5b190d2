"""LQR design of the RegD state feedback with python-control (paper §II-D).

The design model is the paper's continuous-time model, in seconds::

    x = [P_ace, RegA, K_i·I, e]          (MW, MW, MW, MWh)
    A = [[-1/M, 1/M, 0, 0], [-K_p/T_a, -1/T_a, -1/T_a, 0], [K_I, 0, 0, 0], [0, 0, 0, 0]]
    B = [1/M, 0, 0, -1/3600]^T
    Q = diag(1, (C_d/C_a)^2, 0, (C_a/E)^2),  R = 1,  u = RegD = -K x

Two choices make the paper's K = [0.4309, -0.0339, 0.1210, 8] come out of ``control.lqr``
(see ``docs/lqr.md``): M = 0.5 s, T_a = 150 s and K_I = 0.4 1/s in A, and Q(4,4) = 1/E² with
E in per-unit hours of C_a (E = 0.125 for 200 MW/15 min), which is (C_a/E)² with E in MWh.
The last entry of B is −1/3600 MWh/(MW·s) because a positive RegD discharges (docs/model.md,
'Signals and sign convention'); the paper's +1 describes the energy drawn from the BES, so its
K(4) = +8 appears here as −8 on e = S − E/2.
"""

from __future__ import annotations

import warnings

import numpy as np

from agcctl.config import Config
from agcctl.errors import ConfigError

__all__ = ["DESIGN_KEYS", "STATE_NAMES", "controller_gain", "design_gain", "design_matrices"]

STATE_NAMES = ("p_ace", "rega", "ki_integral", "e")
"""Names of the LQR state vector's entries."""

DESIGN_KEYS = ("agc.kp", "lqr.inertia_s", "lqr.design_rega_time_constant_s",
               "lqr.design_ki_per_s", "lqr.q_rega", "lqr.q_soc", "bes.power_mw",
               "bes.duration_min", "generator.capacity_mw")
"""The config keys the design model and its weights are made of (named by its errors)."""


def design_matrices(cfg: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return the continuous-time design model and weights ``(A, B, Q, R)`` (time in s).

    Args:
        cfg: Configuration; uses ``agc.kp``, the ``lqr`` section and the storage size.

    Returns:
        A (4×4), B (4×1), Q (4×4), R (1×1) as float arrays.

    """
    lqr = cfg.lqr
    m, ta = lqr.inertia_s, lqr.design_rega_time_constant_s
    kp, ki = cfg.agc.kp, lqr.design_ki_per_s
    a = np.array(
        [
            [-1 / m, 1 / m, 0.0, 0.0],
            [-kp / ta, -1 / ta, -1 / ta, 0.0],
            [ki, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    b = np.array([[1 / m], [0.0], [0.0], [-1 / 3600.0]])
    ratio = cfg.bes.power_mw / cfg.generator.capacity_mw
    q_rega = ratio**2 if lqr.q_rega < 0 else lqr.q_rega
    q_soc = (cfg.generator.capacity_mw / cfg.bes.energy_mwh) ** 2 if lqr.q_soc < 0 \
        else lqr.q_soc
    return a, b, np.diag([1.0, q_rega, 0.0, q_soc]), np.eye(1)


def design_gain(cfg: Config, method: str = "lqr") -> np.ndarray:
    """Design the RegD state-feedback gain K (u = −K x).

    Args:
        cfg: Configuration (see :func:`design_matrices`).
        method: ``"lqr"`` for ``control.lqr`` on the continuous model, or ``"dlqr"`` for
            ``control.dlqr`` on its zero-order-hold discretization at the tick Δ (Q and R
            multiplied by Δ so the per-tick cost approximates the integral).

    Returns:
        K as a length-4 float array on x = [P_ace, RegA, K_i·I, e].

    Raises:
        ValueError: If ``method`` is unknown.
        ConfigError: If the design has no finite solution (a singular or overflowing
            Riccati equation, e.g. with ``lqr.design_ki_per_s = 0``), naming the keys the
            design is made of (:data:`DESIGN_KEYS`).

    """
    import control  # imported here: it is slow to import and only design needs it
    import scipy.signal

    if method not in ("lqr", "dlqr"):
        raise ValueError(f"unknown LQR design method {method!r}; expected 'lqr' or 'dlqr'")
    a, b, q, r = design_matrices(cfg)
    name = {"lqr": "control.lqr", "dlqr": "control.dlqr"}[method]
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # the result is checked below instead
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(q))):
                raise ArithmeticError("the design matrices are not finite")
            if method == "lqr":
                k, _, _ = control.lqr(a, b, q, r)
            else:
                dt = cfg.simulation.dt_s
                ad, bd, *_ = scipy.signal.cont2discrete((a, b, np.eye(4), np.zeros((4, 1))),
                                                         dt, method="zoh")
                k, _, _ = control.dlqr(ad, bd, q * dt, r * dt)
        k = np.asarray(k, dtype=float).ravel()
        if not np.all(np.isfinite(k)):
            raise ArithmeticError(f"the gain {k} is not finite")
    except (ValueError, ArithmeticError) as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ConfigError(
            f"{cfg.name}: the {name} design has no finite solution ({type(exc).__name__}: "
            f"{message}); its model and weights come from {', '.join(DESIGN_KEYS)}: change "
            "them, or use lqr.gain_source = \"preset\"") from None
    return k


def controller_gain(cfg: Config) -> np.ndarray:
    """Return the gain the LQR controller uses, by ``lqr.gain_source``."""
    if cfg.lqr.gain_source == "preset":
        return np.asarray(cfg.lqr.preset_gain, dtype=float)
    return design_gain(cfg, cfg.lqr.gain_source)
