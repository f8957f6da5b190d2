"""Small-signal analysis of the sampled closed loop (docs/analysis.md).

The loop's own tick (:mod:`agcctl.model.loop` with the controller's compiled law between its
halves) is run with every limit removed: no generator deadband, ramp or capacity limit, no
RegA or RegD clip, no SoC bounds, PJM's neutrality always on, the lookup law's f_SoC held at
its value at the operating SoC, and the BES's two efficiencies replaced by the mean slope
(1/η_d + η_c)/2 of its SoC update. What is left is affine in the state and the input, so the
columns of the state-space matrices are the tick's differences for unit steps of each state
and input: the linear model is the simulator's equations, not a second derivation of them.

State (after the redundant deadband setpoint is dropped): ``pg, pe, soc, integral,
ace_seen, rega`` and the law's states; input w; output P_ace (the ACE itself, before the
measurement filter every controller sees). The RegD loop broken at the BES input has input u
(the RegD the BES and the integrator receive) and output the law's RegD; it closes with
u = RegD, so its loop transfer in the negative-feedback convention of python-control is
L(z) = −RegD/u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agcctl.controllers.base import AgcController
from agcctl.controllers.lookup import LookupController, soc_bin
from agcctl.controllers.registry import apply_law
from agcctl.errors import AgcctlError
from agcctl.model.linear import LINEAR_STATE, differences, linear_plant, live_states
from agcctl.model.loop import Plant, command, respond

__all__ = ["LinearLoop", "STEP_TICKS", "fast_radius", "frequency_response", "linearize",
           "loop_report", "margins"]

STEP_TICKS = 1800
"""Ticks of the w-step response the report summarizes (one hour at 2 s)."""


@dataclass(frozen=True)
class LinearLoop:
    """The sampled closed loop, linear, and its RegD loop broken at the BES input.

    Attributes:
        controller: The controller's name.
        state_names: Names of the state vector x.
        a: x[k+1] = A x[k] + B w[k] (closed loop).
        b: See ``a``.
        c: P_ace[k] = C x[k] + D w[k].
        d: See ``c``.
        a_open: x[k+1] = A_o x[k] + B_o u[k] with the BES and the integrator driven by u.
        b_open: See ``a_open``.
        c_open: RegD[k] of the law = C_o x[k] + D_o u[k] (w = 0).
        d_open: See ``c_open``.
        dt_s: Tick length Δ (s).
        soc_fraction: Operating SoC (fraction of E) the lookup law's f_SoC is taken at.

    """

    controller: str
    state_names: tuple[str, ...]
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    a_open: np.ndarray
    b_open: np.ndarray
    c_open: np.ndarray
    d_open: np.ndarray
    dt_s: float
    soc_fraction: float

    def closed(self):
        """The closed loop from w to P_ace as a ``control.StateSpace`` (discrete, Δ)."""
        import control
        return control.ss(self.a, self.b, self.c, self.d, self.dt_s)

    def loop_transfer(self):
        """L(z) = −RegD/u of the RegD loop broken at the BES input (``control.StateSpace``)."""
        import control
        return control.ss(self.a_open, self.b_open, -self.c_open, -self.d_open, self.dt_s)


def _linear_law(controller: AgcController, soc_mwh: float) -> tuple[tuple, np.ndarray]:
    """The law's parameters without its clips, and its table held at the operating SoC."""
    params = controller.params
    fields = {name: math.inf for name in ("regd_cap_mw", "rega_saturation_mw")
              if name in params._fields}
    table = controller.table
    if isinstance(controller, LookupController):
        table = np.full_like(table, table[soc_bin(soc_mwh, params)])
    return params._replace(**fields), table


def linearize(controller: AgcController, plant: Plant, soc_fraction: float = 0.5
              ) -> LinearLoop:
    """Linearize the sampled loop of ``controller`` on ``plant`` (see the module doc).

    Args:
        controller: A registered law's controller (its gains and table are used).
        plant: Plant parameters.
        soc_fraction: Operating SoC as a fraction of E (where f_SoC is read).

    Returns:
        The linear closed loop and its broken RegD loop.

    Raises:
        AgcctlError: If the controller has no linear form (it is not a registered law) or
            the gains make the linear model not finite.

    """
    if not isinstance(controller, AgcController):
        raise AgcctlError(f"analyze: {getattr(controller, 'name', controller)!r} has no "
                          "linear form (only the registered RegD laws are analyzed)")
    lin = linear_plant(plant)
    soc0 = soc_fraction * plant.bes.energy_mwh
    params, table = _linear_law(controller, soc0)
    names = LINEAR_STATE + type(controller).state_names
    n = len(names)
    x0 = np.zeros(n)
    x0[LINEAR_STATE.index("soc")] = soc0

    def tick(xwu: np.ndarray, open_loop: bool) -> np.ndarray:
        """[x[k+1], P_ace[k], the law's RegD[k]] from [x[k], w[k], u[k]].

        Closed loop: the BES gets the law's RegD (u unused); open loop: it gets u.
        """
        m = len(LINEAR_STATE)
        pg, pe, soc, integral, seen, rega = xwu[:m]
        s = [*xwu[m:n], 0.0, 0.0]
        w, u = xwu[n:]
        p_ace, seen, p_agc, rega = command(w, pg, pe, integral, rega, seen, lin)
        regd, s0, s1 = apply_law(params, seen, integral, soc, rega, p_agc, s[0], s[1], table)
        sent = u if open_loop else regd
        pg, _, pe, soc, integral = respond(pg, rega, pe, soc, integral, seen, rega, sent, lin)
        return np.array([pg, pe, soc, integral, seen, rega, s0, s1][:n] + [p_ace, regd])

    point = np.concatenate([x0, [0.0, 0.0]])
    closed = differences(lambda v: tick(v, False), point)
    broken = differences(lambda v: tick(v, True), point)
    # rows and columns of the live states, then w (or u), then P_ace (or RegD)
    x = [*live_states(plant), *range(len(LINEAR_STATE), n)]
    closed, broken = closed[np.ix_([*x, n], [*x, n])], broken[np.ix_([*x, n + 1], [*x, n + 1])]
    m = len(x)
    loop = LinearLoop(controller.name, tuple(names[i] for i in x), closed[:m, :m],
                      closed[:m, m:], closed[m:, :m], closed[m:, m:], broken[:m, :m],
                      broken[:m, m:], broken[m:, :m], broken[m:, m:], plant.dt_s,
                      soc_fraction)
    bad = [m for m in ("a", "b", "a_open", "b_open", "c_open")
           if not np.all(np.isfinite(getattr(loop, m)))]
    if bad:
        raise AgcctlError(f"analyze: {controller.name}: the linear model is not finite "
                          f"({', '.join(bad)}); check the controller's gains in the config")
    return loop


def fast_radius(poles: np.ndarray) -> float:
    """Largest |z| of the tick-rate poles: those with |arg z| > π/2 (a period under 4 ticks).

    These are the modes a sampled loop adds (the BES answering a tick late puts one near
    z = −K^D_p for the proposed law); the slow modes of the RegA path and the integrator lie
    near z = 1 for every controller, so the spectral radius alone does not show them.
    0.0 if there are none.
    """
    poles = np.asarray(poles, dtype=complex)
    fast = np.abs(poles[np.abs(np.angle(poles)) > 0.5 * math.pi])
    return float(fast.max()) if fast.size else 0.0


def frequency_response(loop: LinearLoop, omega: np.ndarray) -> np.ndarray:
    """L(e^{jωΔ}) of the broken RegD loop at the angular frequencies ``omega`` (rad/s)."""
    z = np.exp(1j * omega * loop.dt_s)
    eye = np.eye(loop.a_open.shape[0])
    out = np.empty(z.shape, dtype=complex)
    for i, zi in enumerate(z):
        x = np.linalg.solve(zi * eye - loop.a_open, loop.b_open[:, 0])
        out[i] = -(loop.c_open[0] @ x + loop.d_open[0, 0])
    return out


def margins(loop: LinearLoop, points: int = 20_000) -> dict:
    """Gain and phase margins of L(z), from its response up to the Nyquist frequency π/Δ.

    The gain margin is 1/|L| at the phase crossover (L real and negative; the Nyquist
    frequency itself counts, where L of a real system is real) where |L| is largest; the
    phase margin is 180° − |∠L| at the gain crossover (|L| = 1) where it is smallest: how
    far L turns before it reaches −1. None where there is no such crossing.
    """
    nyquist = math.pi / loop.dt_s
    omega = np.concatenate([np.geomspace(nyquist * 1e-7, nyquist, points - 1), [nyquist]])
    resp = frequency_response(loop, omega)
    resp[-1] = resp[-1].real  # exactly real at z = −1
    gain = np.abs(resp)
    phase = np.angle(resp)
    out = {"gain_margin_db": None, "phase_crossover_rad_s": None,
           "phase_margin_deg": None, "gain_crossover_rad_s": None}
    im = resp.imag
    crossings = np.flatnonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (resp.real[1:] < 0))
    candidates = [(omega[i + 1], gain[i + 1]) for i in crossings]
    if resp[-1].real < 0:
        candidates.append((omega[-1], gain[-1]))
    if candidates:
        w_pc, g_pc = max(candidates, key=lambda c: c[1])
        out["gain_margin_db"] = float(-20 * np.log10(g_pc))
        out["phase_crossover_rad_s"] = float(w_pc)
    above = gain >= 1.0
    gc = np.flatnonzero(above[:-1] != above[1:])
    if gc.size:
        pm = [(180.0 - abs(float(np.degrees(phase[i + 1]))), float(omega[i + 1])) for i in gc]
        out["phase_margin_deg"], out["gain_crossover_rad_s"] = min(pm)
    return out


def loop_report(loop: LinearLoop, step_ticks: int = STEP_TICKS) -> dict:
    """Poles, stability margins and the w-step response of a linear loop.

    Args:
        loop: The linear loop.
        step_ticks: Length of the step response summarized.

    Returns:
        ``poles`` ([re, im] each), ``spectral_radius``, ``fast_radius``
        (:func:`fast_radius`), ``damping`` (ζ per pole, from
        z = exp(sΔ); None for a pole at 0), the :func:`margins` of L(z), and the P_ace
        response to a unit step of w: ``step_peak`` (largest |P_ace|), ``step_final`` and
        ``step_settling_ticks`` (last tick outside 2 % of the peak).

    """
    import control

    closed = loop.closed()
    poles = np.linalg.eigvals(loop.a)
    poles = poles[np.lexsort((np.imag(poles), np.real(poles)))]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.log(poles.astype(complex)) / loop.dt_s
        zeta = -np.real(s) / np.abs(s)
    response = control.step_response(closed, T=np.arange(step_ticks) * loop.dt_s)
    y = np.asarray(response.outputs, dtype=float).ravel()
    peak = float(np.max(np.abs(y)))
    outside = np.flatnonzero(np.abs(y - y[-1]) > 0.02 * peak)
    return {
        "controller": loop.controller,
        "state": list(loop.state_names),
        "poles": [[float(np.real(p)), float(np.imag(p))] for p in poles],
        "spectral_radius": float(np.max(np.abs(poles))),
        "fast_radius": fast_radius(poles),
        "damping": [_finite_or_none(z) for z in zeta],
        **margins(loop),
        "step_peak": peak,
        "step_final": float(y[-1]),
        "step_settling_ticks": int(outside[-1] + 1) if outside.size else 0,
    }


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None
