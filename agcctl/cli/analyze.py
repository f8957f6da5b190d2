"""The ``agcctl analyze`` command: poles, margins and step response of the sampled loop."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from agcctl.analysis import LinearLoop, frequency_response, linearize, loop_report
from agcctl.atomic import atomic_path, check_outputs, output_set
from agcctl.cli.options import add_config, add_controller, command_line_controller
from agcctl.config import FRACTION_RANGE, load_config, option_type
from agcctl.errors import require_stdout
from agcctl.json_text import json_text
from agcctl.model.loop import Plant

__all__ = ["FIGURES", "add_commands", "cmd_analyze", "plot_loop"]

FIGURES = ("poles.png", "bode.png", "nyquist.png")
"""The files ``--plot DIR`` writes."""


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the ``analyze`` command."""
    an = sub.add_parser(
        "analyze", help="poles, margins and step response of the sampled closed loop",
        description="Linearize the 2-s closed loop of one controller (the plant's limits "
        "removed; the law differentiated at the operating point, with one line where it is "
        "not linear there) and print its poles, whether it is stable, marginal or unstable, "
        "its damping, the gain, phase and stability margins of the RegD loop broken at the "
        "BES input, and the P_ace response to a step of w. See docs/analysis.md.")
    add_config(an)
    add_controller(an)
    an.add_argument("--soc", type=option_type("--soc", FRACTION_RANGE), default=0.5,
                    help="operating SoC as a fraction of E (default 0.5)")
    an.add_argument("--json", action="store_true", help="print one JSON object instead")
    an.add_argument("--plot", metavar="DIR", type=Path, default=None,
                    help="write the pole map and the loop's Bode and Nyquist plots here")
    an.set_defaults(func=cmd_analyze)


def cmd_analyze(args: argparse.Namespace) -> int:
    """Run ``agcctl analyze``."""
    require_stdout("analyze")
    cfg = load_config(args.config)
    if args.plot is not None:
        check_outputs(*(args.plot / name for name in FIGURES), inputs=(args.fsoc,))
    choice = command_line_controller(cfg, args.controller, args.fsoc, args.gains)
    fsoc = choice.said
    loop = linearize(choice.build(), Plant.from_config(cfg), args.soc)
    report = {"config": cfg.name, "soc_fraction": args.soc, **({"fsoc": fsoc} if fsoc else {}),
              **loop_report(loop)}
    if args.plot is not None:
        with output_set(args.plot) as stage:
            plot_loop(loop, report, stage)
    if args.json:
        note = report.get("step_note", "")
        sys.stdout.write(json_text(report, {"damping": "a pole at z = 0 has no damping",
                                            **dict.fromkeys(STEP_KEYS, note)}))
    else:
        _print(report)
        if args.plot is not None:
            print(f"wrote {', '.join(str(args.plot / n) for n in FIGURES)}")
    if report["nonlinear"]:  # said last and on stderr, so that it is not lost
        print(f"agcctl: warning: {report['nonlinear']}", file=sys.stderr)
    return 0


STEP_KEYS = ("step_peak", "step_final", "step_settling_ticks")
"""The step-response figures, NaN (JSON null) where the response does not settle."""


def _show(value: float | None, unit: str) -> str:
    return "none (no crossing)" if value is None else f"{value:.3f} {unit}".rstrip()


def _print(report: dict) -> None:
    print(f"{report['config']} · {report['controller']} · linear sampled loop at Δ, "
          f"SoC {report['soc_fraction']:g} E")
    if "fsoc" in report:
        print(f"  {report['fsoc']}")
    print(f"  state: {', '.join(report['state'])}")
    print("  poles (z):")
    for (re, im), zeta in zip(report["poles"], report["damping"]):
        damping = "—" if zeta is None else f"{zeta:.4f}"
        print(f"    {re:+.6f} {im:+.6f}j   |z| {np.hypot(re, im):.6f}   ζ {damping}")
    verdict = report["stability"]
    if report["marginal_poles"]:
        verdict += (f" ({report['marginal_poles']} marginal pole(s), ||z| − 1| ≤ "
                    f"{report['marginal_tolerance']:g})")
    print(f"  {verdict}: spectral radius {report['spectral_radius']:.6f}, tick-rate poles "
          f"within {report['fast_radius']:.6f}")
    print(f"  RegD loop at the BES input: gain margin {_show(report['gain_margin_db'], 'dB')}"
          f", phase margin {_show(report['phase_margin_deg'], 'deg')}, least |1 + L| "
          f"{_show(report['stability_margin'], '')}")
    if report["step_settles"]:
        print(f"  P_ace after a 1 MW step of w: peak {report['step_peak']:.4f} MW, after "
              f"{report['step_settling_ticks']} ticks within 2 % of the peak of "
              f"{report['step_final']:+.4f} MW")
    else:
        print(f"  P_ace after a 1 MW step of w: does not settle ({report['step_note']})")


def plot_loop(loop: LinearLoop, report: dict, folder: Path) -> None:
    """Write the pole map, and the Bode and Nyquist plots of L(z), into ``folder``.

    Args:
        loop: The linear loop.
        report: Its :func:`~agcctl.analysis.loop_report`.
        folder: Where :data:`FIGURES` go.

    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    title = f"{report['config']} · {loop.controller}"
    poles = np.array(report["poles"])
    fig, ax = plt.subplots(figsize=(5, 5))
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), color="0.6", lw=1)
    ax.plot(poles[:, 0], poles[:, 1], "x", ms=9, mew=2)
    ax.set(xlabel="Re z", ylabel="Im z", aspect="equal",
           title=f"{title}: poles, ρ = {report['spectral_radius']:.4f}")
    ax.grid(alpha=0.3)
    _save(fig, folder / "poles.png")
    nyquist = np.pi / loop.dt_s
    omega = np.geomspace(nyquist * 1e-6, nyquist, 2000)
    resp = frequency_response(loop, omega)
    fig, (mag, ph) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    mag.semilogx(omega, 20 * np.log10(np.abs(resp)))
    mag.axhline(0, color="0.6", lw=1)
    mag.set(ylabel="|L| (dB)", title=f"{title}: L(z) = −RegD/u, broken at the BES input")
    ph.semilogx(omega, np.degrees(np.unwrap(np.angle(resp))))
    ph.axhline(-180, color="0.6", lw=1)
    ph.set(xlabel="ω (rad/s)", ylabel="∠L (deg)")
    for a in (mag, ph):
        a.grid(alpha=0.3, which="both")
    _save(fig, folder / "bode.png")
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(resp.real, resp.imag, label="ω > 0")
    ax.plot(resp.real, -resp.imag, ls="--", label="ω < 0")
    ax.plot([-1], [0], "r+", ms=12, mew=2)
    ax.set(xlabel="Re L", ylabel="Im L", title=f"{title}: Nyquist")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, folder / "nyquist.png")


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
