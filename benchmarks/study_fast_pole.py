"""The tick-rate pole in the nonlinear loop: what the linear radius means once RegD clips.

For each size and each gain set of the proposed controller (the paper's K^D_p = 1,
K^D_I = 0.8/min with the trained f_SoC that ships, and the gains designed for the 2-s loop
with theirs), it prints one Markdown row:

- ρ_fast and the gain margin of the linear loop (``agcctl.analysis``, f_SoC at half SoC, as
  ``agcctl analyze`` prints them);
- on the default test split (15 days): ACE² and e² (the table's numbers), the share of
  ticks at which the law's RegD is at the BES power limit, and the RMS of RegD's tick-rate
  component ``(RegD[k] − 2 RegD[k−1] + RegD[k−2]) / 4`` (the amplitude of a mode that
  alternates every tick; a slow signal has next to none);
- the free response: w = 0 but for a 10-MW pulse at tick 0, for one hour from the
  configured initial state. The tick-rate amplitude in the last 100 ticks of the hour, the
  largest |RegD| and the ACE² of that hour show whether the mode dies out or grows until
  the RegD clip holds it.

Usage::

    .venv/bin/python benchmarks/study_fast_pole.py [--sizes LIST]

Seconds on 2 cores (the compiled loop; the first run compiles it).
"""

from __future__ import annotations

import argparse

import numpy as np

from agcctl.analysis import linearize, loop_report
from agcctl.cli.options import command_line_controller
from agcctl.config import SIZE_NAMES, load_config
from agcctl.data.ace import load_ace
from agcctl.metrics import ace2_mean, e2_mean
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate

PULSE_MW = 10.0
HOUR_TICKS = 1800
GAIN_SETS = ("paper", "designed")


def tick_rate(regd: np.ndarray) -> np.ndarray:
    """RegD's tick-rate component: the second difference over 4 (A for A·(−1)^k)."""
    return (regd[2:] - 2.0 * regd[1:-1] + regd[:-2]) / 4.0


def row(size: str, gains: str, w_test: np.ndarray) -> str:
    """One Markdown row of the study for a size and a gain set."""
    cfg = load_config(size)
    choice = command_line_controller(cfg, "lookup", None, gains)
    plant = Plant.from_config(choice.cfg)
    report = loop_report(linearize(choice.build(), plant, 0.5))
    test = simulate(choice.build(), w_test, plant, PlantState.from_config(choice.cfg))
    regd = test["regd"]
    at_cap = float(np.mean(np.abs(regd) >= plant.bes.power_mw * (1.0 - 1e-9)))
    pulse = np.zeros(HOUR_TICKS)
    pulse[0] = PULSE_MW
    free = simulate(choice.build(), pulse, plant, PlantState.from_config(choice.cfg))
    tail = float(np.max(np.abs(tick_rate(free["regd"])[-100:])))
    gm = report["gain_margin_db"]
    e2 = e2_mean(test["soc"], plant.bes.energy_mwh)
    return (f"| {cfg.bes.power_mw:g} MW/{cfg.bes.duration_min:g} min | {gains} | "
            f"{report['fast_radius']:.3f} | {'—' if gm is None else f'{gm:+.3f}'} | "
            f"{ace2_mean(test['p_ace']) / 1e3:.1f} | {e2:.0f} | "
            f"{100 * at_cap:.1f} % | {np.sqrt(np.mean(tick_rate(regd) ** 2)):.1f} | "
            f"{tail:.2f} | {np.max(np.abs(free['regd'])):.1f} | "
            f"{ace2_mean(free['p_ace']) / 1e3:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(SIZE_NAMES),
                        help="comma-separated size names (default: the six sizes)")
    args = parser.parse_args()
    w_test = load_ace(None, "test").values
    print("| BES | gains | ρ_fast | gain margin dB | ACE² | e² | RegD at ±P | tick-rate RMS "
          "(MW) | free: tick-rate amplitude after 1 h (MW) | free: max \\|RegD\\| (MW) "
          "| free: ACE² |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for size in args.sizes.split(","):
        for gains in GAIN_SETS:
            print(row(size, gains, w_test), flush=True)


if __name__ == "__main__":
    main()
