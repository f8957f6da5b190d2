"""The study of docs/analysis.md: whose stability margins of the RegD loop are right.

For each loop it prints the gain and phase margins of L(z) = −RegD/u (the RegD loop broken
at the BES input, ``agcctl.analysis``) three ways: agcctl's (:func:`agcctl.analysis.margins`),
python-control's ``stability_margins`` on the loop's frequency response (``control.frd``,
``method='frd'``), and python-control's default path on the ``control.StateSpace`` itself,
for three orderings of the same states (a permutation changes the realization, not the
system). Each claim is then checked against the loop itself:

- ``|L| at w_gc``: the exact |L(e^{jωΔ})| (a solve with zI − A) at the claimed gain
  crossover, which must be 1;
- ``rho at GM``: the spectral radius of the loop closed with u = 10^(GM/20)·RegD, which
  must be 1 (a pole reaches the unit circle; PJM's unobservable SoC pole is at 1 anyway,
  so its row says ``marginal``/``unstable`` at 0.999 and 1.001 of that gain instead).

Usage::

    .venv/bin/python benchmarks/study_margins.py [--config SIZE]
"""

from __future__ import annotations

import argparse
import warnings

import control
import numpy as np

from agcctl.analysis import LinearLoop, frequency_response, linearize, margins, stability
from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import with_lookup_gains
from agcctl.model.loop import Plant

LOOPS = (("pjm", None), ("lqr", None), ("lookup", 0.5))
"""The laws, and the lookup law's K^D_p (the paper's 1 has 0.1 dB of margin, 0.5 a few dB),
with the constant f_SoC of ``lookup.constant_gain``."""


def check(loop: LinearLoop, gm_db: float, w_gc: float) -> tuple[str, str]:
    """``(|L| at w_gc, what closing the loop with gain 10^(GM/20) gives)``."""
    gain = abs(complex(frequency_response(loop, np.array([w_gc]))[0])) if np.isfinite(
        w_gc) else float("nan")
    if not np.isfinite(gm_db):
        return f"{gain:.4f}", "—"
    k = 10 ** (gm_db / 20)

    def closed(factor: float) -> np.ndarray:
        return np.linalg.eigvals(loop.a_open + factor * k * loop.b_open @ loop.c_open)

    rho = np.max(np.abs(closed(1.0)))
    return f"{gain:.4f}", (f"{rho:.6f} ({stability(closed(0.999))} at 0.999, "
                           f"{stability(closed(1.001))} at 1.001)")


def main() -> None:
    """Print the margins table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="size-200mw-15min")
    args = parser.parse_args()
    print(f"python-control {control.__version__}, {args.config}\n")
    print("| law | method | GM (dB) | w_pc (rad/s) | PM (deg) | w_gc (rad/s) | warnings "
          "| exact \\|L\\| at w_gc | rho with the loop gain x 10^(GM/20) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, kp in LOOPS:
        cfg = load_config(args.config)
        label = name
        if kp is not None:
            cfg = with_lookup_gains(cfg, kp, cfg.lookup.ki_per_min)
            label = f"{name}, K^D_p = {kp:g}"
        loop = linearize(build_controller(cfg, name), Plant.from_config(cfg))
        transfer = loop.loop_transfer()
        ours = margins(loop)
        rows = [("agcctl", ours["gain_margin_db"], ours["phase_crossover_rad_s"],
                 ours["phase_margin_deg"], ours["gain_crossover_rad_s"], "")]
        nyquist = np.pi / loop.dt_s
        omega = np.append(np.geomspace(1e-7 * nyquist, nyquist, 5000), 1.001 * nyquist)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(transfer, omega),
                                                           method="frd")
        rows.append(("frd", 20 * np.log10(gm), wpc, abs(pm), wgc, ""))
        n = transfer.nstates
        for order, perm in (("states as named", list(range(n))),
                            ("states reversed", list(reversed(range(n)))),
                            ("soc first", [2, *(i for i in range(n) if i != 2)])):
            p = np.eye(n)[perm]
            permuted = control.ss(p @ transfer.A @ p.T, p @ transfer.B, transfer.C @ p.T,
                                  transfer.D, transfer.dt)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                gm, pm, _, wpc, wgc, _ = control.stability_margins(permuted)
            said = sorted({w.category.__name__ for w in caught})
            rows.append((f"default, {order}", 20 * np.log10(gm), wpc, abs(pm), wgc,
                         ", ".join(said)))
        for method, gm_db, wpc, pm, wgc, said in rows:
            gm_db, wgc = (float("nan") if v is None else v for v in (gm_db, wgc))
            gain, rho = check(loop, gm_db, wgc)
            print(f"| {label} | {method} | {gm_db:.3f} | {wpc:.4g} | {pm:.2f} | {wgc:.4g} "
                  f"| {said} | {gain} | {rho} |")


if __name__ == "__main__":
    main()
