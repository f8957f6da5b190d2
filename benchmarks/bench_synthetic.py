"""Time the generation of the default 45-day surrogate ACE (1,944,000 ticks).

Beside it, on the same arrays, the price of the CPU-independent transcendental functions:
``elementwise`` (one C-library call per element, the same bits on every x86-64 CPU) against
numpy's vectorised ``exp`` and ``cos`` (SIMD kernels chosen by the CPU). Medians of
``--repeats`` interleaved timings. The last line is for tracking:

    synthetic: seconds=… ticks_per_s=… elementwise_s=… numpy_s=…
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable

import numpy as np

from agcctl.data.synthetic import elementwise, generate_ace, load_synthetic_params

DAYS = 45


def seconds(fn: Callable[[], object]) -> float:
    """Wall seconds of one call of ``fn``."""
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timings per figure (median)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats {args.repeats}: expected a whole number >= 1")
    params = load_synthetic_params()
    ace = generate_ace(params, 1, seed=0)  # warm-up
    x = np.random.default_rng(0).standard_normal(ace.size * DAYS)
    runs: dict[str, list[float]] = {"generate": [], "elementwise": [], "numpy": []}
    for _ in range(args.repeats):
        runs["generate"].append(seconds(lambda: generate_ace(params, DAYS, seed=0)))
        runs["elementwise"].append(seconds(lambda: (elementwise(math.exp, x),
                                                    elementwise(math.cos, x))))
        runs["numpy"].append(seconds(lambda: (np.exp(x), np.cos(x))))
    med = {name: statistics.median(times) for name, times in runs.items()}
    ticks = x.size
    print(f"{DAYS} days ({ticks:,} ticks): median {med['generate']:.3f} s over "
          f"{args.repeats} runs (range {min(runs['generate']):.3f}–{max(runs['generate']):.3f})")
    print(f"exp and cos of {ticks:,} values: elementwise {med['elementwise']:.3f} s, "
          f"numpy {med['numpy']:.3f} s ({med['elementwise'] / med['numpy']:.1f}×)")
    print(f"synthetic: seconds={med['generate']:.4f} ticks_per_s={ticks / med['generate']:.0f} "
          f"elementwise_s={med['elementwise']:.4f} numpy_s={med['numpy']:.4f}")


if __name__ == "__main__":
    main()
