"""Small-signal analysis of the sampled closed loop of any registered law (docs/analysis.md).

The plant is the loop's own tick with its limits removed (:func:`agcctl.model.linear.
tick_matrices`: no generator deadband, ramp or capacity limit, no RegA clip, no SoC bounds,
the BES's two efficiencies replaced by the mean slope (1/η_d + η_c)/2 of its SoC update),
which is affine. The law is not touched: its compiled function is differentiated at the
operating point by central differences (:data:`STEP`), so its own clips, deadbands and
switches are what they are there, and :func:`linearity` says in one line where the law is
not linear for the perturbation sizes :data:`PROBES`. The two are joined the way the tick
joins them: the law reads the plant outputs :data:`agcctl.model.statespace.LAW_INPUTS` of
tick k, and the BES and the integrator receive its RegD.

The operating point: every deviation 0 (no ACE, Pg = Pe = I = RegA = 0), the SoC at the
given fraction of E, the law's states at 0 (its reset state).

State: the plant's live states (``pg, pe, soc, integral, ace_seen, rega``; ``ace_seen``
only with an ACE filter) and the law's states; input w; output P_ace (the ACE itself, before
the measurement filter every controller sees). The RegD loop broken at the BES input has
input u (the RegD the BES and the integrator receive) and output the law's RegD; it closes
with u = RegD, so its loop transfer in the negative-feedback convention of python-control is
L(z) = −RegD/u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import LAW_SLOTS, apply_law
from agcctl.errors import AgcctlError
from agcctl.model.linear import LINEAR_STATE, PLANT_OUTPUTS, live_states, tick_matrices
from agcctl.model.loop import Plant
from agcctl.model.statespace import LAW_INPUTS

__all__ = ["LinearLoop", "MARGINAL_TOLERANCE", "PROBES", "STEP", "STEP_TICKS", "fast_radius",
           "frequency_response", "law_jacobian", "linearity", "linearize", "loop_report",
           "margins", "stability", "step_response"]

STEP_TICKS = 1800
"""Ticks of the w-step response the report summarizes (one hour at 2 s)."""

STEP = 1e-3
"""Step of the central differences, relative: h = STEP·max(1, |v|) for a law input v."""

PROBES = (0.1, 1.0, 10.0)
"""Perturbation sizes, in each law input's own unit (MW, MW·min, MWh, the states' units), at
which the law's one-sided slopes must equal its central-difference slope to be linear."""

LINEARITY_RTOL = 1e-6
"""Relative difference of two slopes (of max(1, |slope|)) beyond which they differ."""

MARGINAL_TOLERANCE = 1e-9
"""A pole with ||z| − 1| within this is marginal, neither stable nor unstable."""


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
        soc_fraction: Operating SoC (fraction of E).
        nonlinear: One line saying where the law is not linear at the operating point
            (:func:`linearity`), or None.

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
    nonlinear: str | None = None

    def closed(self):
        """The closed loop from w to P_ace as a ``control.StateSpace`` (discrete, Δ)."""
        import control
        return control.ss(self.a, self.b, self.c, self.d, self.dt_s, inputs=["w"],
                          outputs=["p_ace"], states=list(self.state_names))

    def loop_transfer(self):
        """L(z) = −RegD/u of the RegD loop broken at the BES input (``control.StateSpace``).

        For its margins with python-control, evaluate it by frequency response
        (``control.frd``) first: ``stability_margins`` of the state space itself goes through
        a transfer function, which is wrong for these loops (docs/analysis.md).
        """
        import control
        return control.ss(self.a_open, self.b_open, -self.c_open, -self.d_open, self.dt_s,
                          inputs=["u"], outputs=["minus_regd"], states=list(self.state_names))


def _law_map(controller: AgcController):
    """V = [law inputs, law states] ↦ [RegD, law states after the tick], and its names."""
    states = type(controller).state_names
    params, table = controller.params, controller.table
    pad = [0.0] * (LAW_SLOTS - len(states))

    def law(v: np.ndarray) -> np.ndarray:
        regd, s0, s1 = apply_law(params, *(float(x) for x in v), *pad, table)
        return np.array([regd, s0, s1][:1 + len(states)])

    return law, ("p_ace", "integral", "soc", "rega", "p_agc", *states), ("regd", *states)


def _operating_point(controller: AgcController, soc_mwh: float) -> np.ndarray:
    v = np.zeros(len(LAW_INPUTS) + len(type(controller).state_names))
    v[LAW_INPUTS.index("soc")] = soc_mwh
    return v


def law_jacobian(controller: AgcController, soc_mwh: float) -> np.ndarray:
    """The law's Jacobian at the operating point, by central differences of step :data:`STEP`.

    Args:
        controller: A registered law's controller (its parameters and table as they are).
        soc_mwh: Operating SoC (MWh); the other inputs and the law's states are 0.

    Returns:
        Array (1 + states, 5 + states): rows RegD and the law's states after the tick,
        columns its inputs (:data:`~agcctl.model.statespace.LAW_INPUTS`) and states.

    """
    law, _, _ = _law_map(controller)
    v0 = _operating_point(controller, soc_mwh)
    steps = STEP * np.maximum(1.0, np.abs(v0))
    return np.column_stack([(law(v0 + h * e) - law(v0 - h * e)) / (2.0 * h)
                            for h, e in zip(steps, np.eye(v0.size))])


def linearity(controller: AgcController, soc_mwh: float, jacobian: np.ndarray) -> str | None:
    """Whether the law is linear at the operating point for perturbations up to :data:`PROBES`.

    For each input of the law, the one-sided slopes (f(v ± a) − f(v))/±a at the step h and
    at each probe size a must equal the central-difference slope (within
    :data:`LINEARITY_RTOL`): a deadband gives slope 0 for small steps and another for large
    ones, a clip the other way round, a switch or kink different slopes on the two sides.

    Args:
        controller: The law's controller.
        soc_mwh: Operating SoC (MWh).
        jacobian: Its :func:`law_jacobian` there.

    Returns:
        None if linear; else one line naming the first input, output and perturbation where
        a slope differs, and every input where one does.

    """
    law, inputs, outputs = _law_map(controller)
    v0 = _operating_point(controller, soc_mwh)
    f0 = law(v0)
    first, affected = "", []
    for j, name in enumerate(inputs):
        h = STEP * max(1.0, abs(v0[j]))
        tolerance = LINEARITY_RTOL * np.maximum(1.0, np.abs(jacobian[:, j]))
        for step in (sign * size for size in (h, *PROBES) for sign in (1.0, -1.0)):
            e = np.zeros(v0.size)
            e[j] = step
            with np.errstate(all="ignore"):
                slope = (law(v0 + e) - f0) / step
            off = np.flatnonzero(~(np.abs(slope - jacobian[:, j]) <= tolerance))
            if off.size:
                i = off[0]
                first = first or (f"d{outputs[i]}/d{name} is {jacobian[i, j]:.6g} by central "
                                  f"differences (±{h:.3g}) but {slope[i]:.6g} for a step of "
                                  f"{step:+.3g}")
                affected.append(name)
                break
    if not affected:
        return None
    return (f"{controller.name} is not linear at this operating point (a deadband, clip, "
            f"kink or switch within ±{max(PROBES):g} of it): {first}; inputs affected: "
            f"{', '.join(affected)}; the linear model holds only for smaller signals")


def linearize(controller: AgcController, plant: Plant, soc_fraction: float = 0.5
              ) -> LinearLoop:
    """Linearize the sampled loop of ``controller`` on ``plant`` (see the module doc).

    Args:
        controller: A registered law's controller (its gains and table are used).
        plant: Plant parameters.
        soc_fraction: Operating SoC as a fraction of E.

    Returns:
        The linear closed loop and its broken RegD loop; ``nonlinear`` says where the law
        is not linear at the operating point.

    Raises:
        AgcctlError: If the controller has no linear form (it is not a registered law) or
            the gains make the linear model not finite.

    """
    if not isinstance(controller, AgcController):
        raise AgcctlError(f"analyze: {getattr(controller, 'name', controller)!r} has no "
                          "linear form (only the registered RegD laws are analyzed)")
    soc0 = soc_fraction * plant.bes.energy_mwh
    a, b, c, d = tick_matrices(plant, soc0)
    keep = live_states(plant)
    a, b, c, d = a[np.ix_(keep, keep)], b[keep], c[:, keep], d
    rows = [PLANT_OUTPUTS.index(name) for name in LAW_INPUTS]
    c_law, d_law = c[rows], d[rows, 0]  # what the law reads (RegD[k] reaches none of it)
    with np.errstate(all="ignore"):
        jac = law_jacobian(controller, soc0)
    m = len(LAW_INPUTS)
    ns = jac.shape[0] - 1
    jy, js = jac[:1, :m], jac[:1, m:]  # RegD
    sy, ss = jac[1:, :m], jac[1:, m:]  # the law's states
    b_w, b_u = b[:, :1], b[:, 1:]
    p_ace = PLANT_OUTPUTS.index("p_ace")
    with np.errstate(all="ignore"):
        a_cl = np.block([[a + b_u @ jy @ c_law, b_u @ js], [sy @ c_law, ss]])
        b_cl = np.vstack([b_w + b_u @ jy @ d_law[:, None], sy @ d_law[:, None]])
        a_open = np.block([[a, np.zeros((a.shape[0], ns))], [sy @ c_law, ss]])
        b_open = np.vstack([b_u, np.zeros((ns, 1))])
        c_open = np.hstack([jy @ c_law, js])
    c_cl = np.hstack([c[p_ace:p_ace + 1], np.zeros((1, ns))])
    names = tuple(LINEAR_STATE[i] for i in keep) + type(controller).state_names
    bad = [n for n, v in (("a", a_cl), ("b", b_cl), ("a_open", a_open), ("c_open", c_open))
           if not np.all(np.isfinite(v))]
    if bad:
        raise AgcctlError(f"analyze: {controller.name}: the linear model is not finite "
                          f"({', '.join(bad)}); check the controller's gains in the config")
    return LinearLoop(controller.name, names, a_cl, b_cl, c_cl, d[p_ace:p_ace + 1, :1],
                      a_open, b_open, c_open, np.zeros((1, 1)), plant.dt_s, soc_fraction,
                      linearity(controller, soc0, jac))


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


def stability(poles: np.ndarray, tolerance: float = MARGINAL_TOLERANCE) -> str:
    """Whether poles are stable, marginal or unstable, with a tolerance on |z| = 1.

    Args:
        poles: The poles z.
        tolerance: How far from |z| = 1 a pole is still marginal.

    Returns:
        ``"unstable"`` if a pole has |z| > 1 + tolerance, else ``"marginal"`` if one has
        ||z| − 1| ≤ tolerance, else ``"stable"``.

    """
    radius = np.abs(np.asarray(poles, dtype=complex))
    if np.any(radius > 1.0 + tolerance):
        return "unstable"
    return "marginal" if np.any(np.abs(radius - 1.0) <= tolerance) else "stable"


def frequency_response(loop: LinearLoop, omega: np.ndarray) -> np.ndarray:
    """L(e^{jωΔ}) of the broken RegD loop at the angular frequencies ``omega`` (rad/s).

    Infinite at a pole of L on the unit circle (an integrator's z = 1 at ω = 0).
    """
    z = np.exp(1j * np.asarray(omega, dtype=float) * loop.dt_s)
    eye = np.eye(loop.a_open.shape[0])
    with np.errstate(all="ignore"):
        try:
            x = np.linalg.solve(z[:, None, None] * eye - loop.a_open,
                                np.broadcast_to(loop.b_open, (z.size, *loop.b_open.shape)))
        except np.linalg.LinAlgError:  # z at a pole: answer point by point
            return np.array([_at_z(loop, zi) for zi in z], dtype=complex)
        return -(x[:, :, 0] @ loop.c_open[0] + loop.d_open[0, 0])


def _at_z(loop: LinearLoop, z: complex) -> complex:
    """L(z) at one point, infinite at a pole."""
    try:
        x = np.linalg.solve(z * np.eye(loop.a_open.shape[0]) - loop.a_open, loop.b_open[:, 0])
    except np.linalg.LinAlgError:
        return complex(math.inf, 0.0)
    return complex(-(loop.c_open[0] @ x + loop.d_open[0, 0]))


def _at(loop: LinearLoop, omega: float) -> complex:
    return complex(frequency_response(loop, np.array([omega]))[0])


def margins(loop: LinearLoop, points: int = 20_000) -> dict:
    """Gain, phase and stability margins of L(z), from its response up to π/Δ.

    The response is evaluated on ``points`` frequencies (geometric, 1e-7·π/Δ to the
    Nyquist frequency π/Δ itself, where L of a real system is real) and every crossing is
    refined by a root search on the exact response. The gain margin is 1/|L| at the phase
    crossover (L real and negative) where |L| is closest to 1 (python-control's choice),
    in dB; the phase margin is 180° − |∠L| at the gain crossover (|L| = 1) where it is
    smallest: how far L turns before it reaches −1 (the magnitude of python-control's
    phase margin); the stability margin is the least |1 + L|. None where there is no such
    crossing.
    """
    nyquist = math.pi / loop.dt_s
    omega = np.geomspace(nyquist * 1e-7, nyquist, points)
    omega[-1] = nyquist
    resp = frequency_response(loop, omega)
    resp[-1] = resp[-1].real  # exactly real at z = −1
    gain = np.abs(resp)
    out = {"gain_margin_db": None, "phase_crossover_rad_s": None,
           "phase_margin_deg": None, "gain_crossover_rad_s": None,
           "stability_margin": None, "stability_margin_rad_s": None}
    if not np.all(np.isfinite(resp)):
        return out
    im = resp.imag
    candidates = []
    for i in np.flatnonzero((np.sign(im[:-1]) != np.sign(im[1:]))
                            & ((resp.real[:-1] < 0) | (resp.real[1:] < 0))):
        w = omega[i + 1] if im[i + 1] == 0.0 else brentq(lambda x: _at(loop, x).imag,
                                                           omega[i], omega[i + 1], xtol=1e-14)
        value = _at(loop, w) if w < nyquist else resp[-1]
        if value.real < 0:
            candidates.append((w, abs(value.real)))
    if resp[-1].real < 0 and not any(w == nyquist for w, _ in candidates):
        candidates.append((nyquist, gain[-1]))
    if candidates:
        w_pc, g_pc = min(candidates, key=lambda c: abs(math.log(c[1])))
        out["gain_margin_db"] = float(-20 * np.log10(g_pc))
        out["phase_crossover_rad_s"] = float(w_pc)
    above = gain >= 1.0
    pm = []
    for i in np.flatnonzero(above[:-1] != above[1:]):
        w = brentq(lambda x: abs(_at(loop, x)) - 1.0, omega[i], omega[i + 1], xtol=1e-14)
        pm.append((180.0 - abs(math.degrees(np.angle(_at(loop, w)))), w))
    if pm:
        out["phase_margin_deg"], out["gain_crossover_rad_s"] = (float(v) for v in min(pm))
    distance = np.abs(1.0 + resp)
    i = int(np.argmin(distance))
    lo, hi = omega[max(i - 1, 0)], omega[min(i + 1, omega.size - 1)]
    best = minimize_scalar(lambda x: abs(1.0 + _at(loop, x)), bounds=(lo, hi),
                           method="bounded", options={"xatol": 1e-12})
    w_sm, sm = (best.x, best.fun) if best.fun < distance[i] else (omega[i], distance[i])
    out["stability_margin"], out["stability_margin_rad_s"] = float(sm), float(w_sm)
    return out


def step_response(loop: LinearLoop, ticks: int = STEP_TICKS) -> np.ndarray:
    """P_ace for a unit step of w from rest, ``ticks`` long (inf or nan once it overflows)."""
    x = np.zeros(loop.a.shape[0])
    y = np.empty(ticks)
    with np.errstate(all="ignore"):
        for k in range(ticks):
            y[k] = loop.c[0] @ x + loop.d[0, 0]
            x = loop.a @ x + loop.b[:, 0]
    return y


def loop_report(loop: LinearLoop, step_ticks: int = STEP_TICKS) -> dict:
    """Poles, stability, margins and the w-step response of a linear loop.

    Args:
        loop: The linear loop.
        step_ticks: Length of the step response summarized.

    Returns:
        ``poles`` ([re, im] each), ``stability`` (:func:`stability`), ``marginal_poles``
        (how many lie within :data:`MARGINAL_TOLERANCE` of |z| = 1), ``spectral_radius``,
        ``fast_radius`` (:func:`fast_radius`), ``damping`` (ζ per pole, from z = exp(sΔ);
        None for a pole at 0), the :func:`margins` of L(z), ``nonlinear`` (the linearity
        warning or None) and the P_ace response to a unit step of w: ``step_peak``
        (largest |P_ace|), ``step_final`` and ``step_settling_ticks`` (last tick outside
        2 % of the peak); the three are NaN (``step_settles`` False, ``step_note`` why)
        for an unstable loop, and the settling time also where the response has not stayed
        within 2 % over the last quarter of the ticks.

    """
    poles = np.linalg.eigvals(loop.a)
    poles = poles[np.lexsort((np.imag(poles), np.real(poles)))]
    radius = np.abs(poles)
    with np.errstate(all="ignore"):
        s = np.log(poles.astype(complex)) / loop.dt_s
        zeta = -np.real(s) / np.abs(s)
    verdict = stability(poles)
    y = step_response(loop, step_ticks)
    nan = float("nan")
    peak, final, settling, note = nan, nan, nan, None
    if verdict == "unstable" or not np.all(np.isfinite(y)):
        note = "the loop is unstable: the step response grows without bound"
    else:
        peak, final = float(np.max(np.abs(y))), float(y[-1])
        outside = np.flatnonzero(np.abs(y - y[-1]) > 0.02 * peak)
        ticks = int(outside[-1] + 1) if outside.size else 0
        if ticks <= 0.75 * step_ticks:
            settling = ticks
        else:
            note = (f"not within 2 % of its last value over the last quarter of the "
                    f"{step_ticks} ticks")
    return {
        "controller": loop.controller,
        "state": list(loop.state_names),
        "poles": [[float(np.real(p)), float(np.imag(p))] for p in poles],
        "stability": verdict,
        "marginal_poles": int(np.sum(np.abs(radius - 1.0) <= MARGINAL_TOLERANCE)),
        "marginal_tolerance": MARGINAL_TOLERANCE,
        "spectral_radius": float(np.max(radius)),
        "fast_radius": fast_radius(poles),
        "damping": [_finite_or_none(z) for z in zeta],
        **margins(loop),
        "nonlinear": loop.nonlinear,
        "step_peak": peak,
        "step_final": final,
        "step_settling_ticks": settling,
        "step_settles": note is None,
        **({"step_note": note} if note else {}),
    }


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None
