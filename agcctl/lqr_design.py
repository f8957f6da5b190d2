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
from agcctl.model.plant import lag_factor
from agcctl.timebase import SECONDS_PER_HOUR

__all__ = ["DESIGN_KEYS", "DESIGN_METHODS", "GAIN_DIGITS", "STATE_NAMES", "controller_gain",
           "delayed", "design_gain", "design_matrices", "loop_gain", "refuse_responses"]

STATE_NAMES = ("p_ace", "rega", "ki_integral", "e")
"""Names of the LQR state vector's entries."""

DESIGN_METHODS = {"lqr": "control.lqr", "dlqr": "control.dlqr",
                  "sampled": "control.dlqr with the one-tick delay",
                  "loop": "control.dlqr on the 2-s loop"}
"""The designs of :func:`design_gain` and what each runs."""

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
    b = np.array([[1 / m], [0.0], [0.0], [-1 / SECONDS_PER_HOUR]])
    ratio = cfg.bes.power_mw / cfg.generator.capacity_mw
    q_rega = ratio**2 if lqr.q_rega < 0 else lqr.q_rega
    q_soc = (cfg.generator.capacity_mw / cfg.bes.energy_mwh) ** 2 if lqr.q_soc < 0 \
        else lqr.q_soc
    return a, b, np.diag([1.0, q_rega, 0.0, q_soc]), np.eye(1)


GAIN_DIGITS = 9
"""Significant digits of a designed gain. LAPACK's solution of the Riccati equation differs
in its last bits between OpenBLAS's CPU kernels (about 1e-13 relative between the AVX-512
and the AVX2 ones); rounded, the gain and every result run with it are the same on every
x86-64 CPU (docs/regression.md, 'Same numbers on every x86-64 CPU')."""


def design_gain(cfg: Config, method: str = "lqr") -> np.ndarray:
    """Design the RegD state-feedback gain K (u = −K x).

    Args:
        cfg: Configuration (see :func:`design_matrices`).
        method: ``"lqr"`` for ``control.lqr`` on the continuous model, ``"dlqr"`` for
            ``control.dlqr`` on its zero-order-hold discretization at the tick Δ (Q and R
            multiplied by Δ so the per-tick cost approximates the integral), or
            ``"sampled"``: the same discretization augmented with the one-tick delay of the
            BES (:func:`delayed`).

    Returns:
        K as a float array on x = [P_ace, RegA, K_i·I, e] (length 4), for ``"sampled"``
        and ``"loop"`` with a fifth entry on the RegD commanded at the last tick; each
        entry rounded to :data:`GAIN_DIGITS` significant digits.

    Raises:
        ValueError: If ``method`` is unknown.
        ConfigError: If the design has no finite solution (a singular or overflowing
            Riccati equation, e.g. with ``lqr.design_ki_per_s = 0``), naming the keys the
            design is made of (:data:`DESIGN_KEYS`), or if a 2-s design (``"sampled"``,
            ``"loop"``) is asked for a loop with an ACE filter or a BES response lag
            (:func:`refuse_responses`).

    """
    import control  # imported here: it is slow to import and only design needs it
    import scipy.signal

    if method not in DESIGN_METHODS:
        raise ValueError(f"unknown LQR design method {method!r}; expected one of "
                         + ", ".join(map(repr, DESIGN_METHODS)))
    if method in ("sampled", "loop"):
        refuse_responses(cfg, method)
    a, b, q, r = design_matrices(cfg)
    name = DESIGN_METHODS[method]
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # the result is checked below instead
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(q))):
                raise ArithmeticError("the design matrices are not finite")
            if method == "lqr":
                k, _, _ = control.lqr(a, b, q, r)
            elif method == "loop":
                k = loop_gain(cfg, q, r)
            else:
                dt = cfg.simulation.dt_s
                ad, bd, *_ = scipy.signal.cont2discrete((a, b, np.eye(4), np.zeros((4, 1))),
                                                         dt, method="zoh")
                if method == "sampled":
                    ad, bd, q = delayed(ad, bd, q)
                k, _, _ = control.dlqr(ad, bd, q * dt, r * dt)
        k = np.asarray(k, dtype=float).ravel()
        if not np.all(np.isfinite(k)):
            raise ArithmeticError(f"the gain {k} is not finite")
        k = np.array([float(f"{v:.{GAIN_DIGITS - 1}e}") for v in k])
    except ConfigError:
        raise
    except (ValueError, ArithmeticError) as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ConfigError(
            f"{cfg.name}: the {name} design has no finite solution ({type(exc).__name__}: "
            f"{message}); its model and weights come from {', '.join(DESIGN_KEYS)}: change "
            "them, or use lqr.gain_source = \"preset\"") from None
    return k


def refuse_responses(cfg: Config, method: str) -> None:
    """Refuse a 2-s design for a loop with an ACE filter or a BES response lag.

    The law feeds back [P̃_ace, RegA, K_i·I, e] and its own last RegD; with either dynamic the
    loop has a state none of them shows (the filter's, or the lagged power), so a full-state
    design cannot be mapped onto the law, and a design without the dynamic would be for
    another loop.

    A time constant so short that its lag closes the whole gap within one tick
    (:func:`~agcctl.model.plant.lag_factor` 1.0, e.g. 1e-300 s) is no dynamic: the loop
    is the one without it, bit for bit.

    Raises:
        ConfigError: Naming the key and its value (and not ``lqr.gain_source``: the
            ``agcctl lqr`` table asks for every design, whatever the config uses).

    """
    for key, value in (("agc.ace_filter_time_constant_s", cfg.agc.ace_filter_time_constant_s),
                       ("bes.response_time_constant_s", cfg.bes.response_time_constant_s)):
        if lag_factor(cfg.simulation.dt_s, value) != 1.0:
            raise ConfigError(f"{cfg.name}: {key} = {value!r}: the \"{method}\" design needs it "
                              "0 (the law's features do not determine a loop with that "
                              "response; use \"preset\", \"lqr\" or \"dlqr\")")


def delayed(ad: np.ndarray, bd: np.ndarray, q: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Augment a discrete design model with a one-tick actuator delay.

    In the simulated loop the BES delivers during tick k the RegD commanded at tick k − 1
    (docs/model.md, 'Tick order'). With the commanded RegD of the last tick as a fifth state,
    ``x⁺ = Ad x + Bd u_prev``, ``u_prev⁺ = u``; the delayed command itself is not weighted.

    Args:
        ad: Discrete A (n×n).
        bd: Discrete B (n×1).
        q: State weight (n×n).

    Returns:
        The augmented ``(A, B, Q)``: (n+1)×(n+1), (n+1)×1, (n+1)×(n+1).

    """
    n = ad.shape[0]
    a_aug = np.zeros((n + 1, n + 1))
    a_aug[:n, :n] = ad
    a_aug[:n, n:] = bd
    b_aug = np.zeros((n + 1, 1))
    b_aug[n, 0] = 1.0
    q_aug = np.zeros((n + 1, n + 1))
    q_aug[:n, :n] = q
    return a_aug, b_aug, q_aug


def loop_gain(cfg: Config, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``control.dlqr`` on the simulator's own 2-s loop, mapped onto the law's features.

    The plant is the loop's tick with its limits removed (:func:`agcctl.model.linear.
    plant_matrices`): x = [Pg, Pe, S, I, RegA[k−1]] driven by the BES command u. The paper's
    weights act on the law's features [P_ace, RegA, K_i·I, e] = F x, so the state weight is
    FᵀQF, R as given, both per tick (× Δ). The BES delivers the command of the last tick
    (Pe[k] = u[k−1] without limits), so [F; Pe] maps x one-to-one onto what the law sees,
    with its own last RegD standing for Pe: the full-state gain K_x becomes the law's five
    gains K_x [F; e_Pe]⁻¹.

    Args:
        cfg: Configuration (plant, tick, storage size).
        q: The paper's Q on [P_ace, RegA, K_i·I, e] (4×4).
        r: R (1×1).

    Returns:
        K (length 5) on [P_ace, RegA, K_i·I, e, RegD[k−1]].

    Raises:
        ArithmeticError: If the features do not determine the state (K_i = 0 or β = 1).

    """
    import control

    from agcctl.model.linear import LINEAR_STATE, live_states, plant_matrices
    from agcctl.model.loop import Plant

    plant = Plant.from_config(cfg)
    a, b, f = plant_matrices(plant, 0.5 * cfg.bes.energy_mwh)
    keep = live_states(plant)
    a, b, f = a[np.ix_(keep, keep)], b[keep], f[:, keep]
    dt = cfg.simulation.dt_s
    k_x, _, _ = control.dlqr(a, b, f.T @ q @ f * dt, r * dt)
    pe_row = np.eye(len(LINEAR_STATE))[LINEAR_STATE.index("pe")][keep]
    seen = np.vstack([f, pe_row])
    if abs(np.linalg.det(seen)) < 1e-12:
        raise ArithmeticError("the law's features do not determine the loop state")
    return np.asarray(k_x, dtype=float) @ np.linalg.inv(seen)


def controller_gain(cfg: Config) -> np.ndarray:
    """Return the gain the LQR controller uses, by ``lqr.gain_source``."""
    if cfg.lqr.gain_source == "preset":
        return np.asarray(cfg.lqr.preset_gain, dtype=float)
    return design_gain(cfg, cfg.lqr.gain_source)
