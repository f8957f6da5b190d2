"""Benchmark the compiled and the reference closed-loop simulators side by side.

Prints the ticks per second of both paths for each controller on a 15-day (648,000-tick)
synthetic run, their ratio, and the peak RSS of a process that holds one 15-day output.
Repeats each timing and reports medians. ``user_lookup`` is the lookup law registered from
this script, as a user registers a law of their own: it runs in the loop compiled per
process (``closed_loop_uncached``) rather than the cached one. The last line is for
tracking:

    sim: fast_tps=… user_tps=… reference_tps=… ratio=… peak_rss_mb=…

(``fast_tps``, ``reference_tps`` and ``ratio`` are those of the built-in lookup controller,
``user_tps`` the compiled figure of ``user_lookup``).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from typing import NamedTuple

import numpy as np

from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import LookupController, LookupParams
from agcctl.controllers.registry import register_law
from agcctl.data.synthetic import default_dataset
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate_fast, simulate_reference

DAYS = 15
TICKS = DAYS * 43_200

UserLookupParams = NamedTuple("UserLookupParams", list(LookupParams.__annotations__.items()))


@register_law
class UserLookup(LookupController):
    """The lookup law registered from outside the package (its own name and parameter type)."""

    name = "user_lookup"
    params_type = UserLookupParams

    @classmethod
    def from_config(cls, cfg, agc, table=None):
        built = LookupController.from_config(cfg, agc, table)
        return cls(agc, UserLookupParams(*built.params), built.table)


def median_seconds(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timings per figure (median)")
    parser.add_argument("--reference-ticks", type=int, default=43_200,
                        help="ticks of the reference run (it is slow; one day by default)")
    args = parser.parse_args()

    cfg = load_config("size-200mw-15min")
    plant = Plant.from_config(cfg)
    w = default_dataset(n_days=DAYS)["ace_mw"].to_numpy()
    assert w.size == TICKS
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    results = {}
    w_ref = w[: args.reference_ticks]
    for name in ("pjm", "lqr", "lookup", "user_lookup"):
        ctrl = build_controller(cfg, name)
        simulate_fast(ctrl, w[:100], plant, PlantState.from_config(cfg))  # compile / load
        fast_s = median_seconds(
            lambda name=name: simulate_fast(build_controller(cfg, name), w, plant,
                                            PlantState.from_config(cfg)), args.repeats)
        ref_s = median_seconds(
            lambda name=name: simulate_reference(build_controller(cfg, name), w_ref, plant,
                                                 PlantState.from_config(cfg)),
            max(1, args.repeats // 3))
        fast_tps, ref_tps = TICKS / fast_s, w_ref.size / ref_s
        results[name] = (fast_tps, ref_tps)
        print(f"{name:11s} fast {fast_tps / 1e6:8.2f} M ticks/s ({fast_s * 1e3:7.1f} ms for "
              f"{TICKS:,})   reference {ref_tps / 1e3:8.1f} k ticks/s   "
              f"ratio {fast_tps / ref_tps:7.0f}x")
    out = simulate_fast(build_controller(cfg, "lookup"), w, plant, PlantState.from_config(cfg))
    output_mb = out.data.nbytes / 2**20
    peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"15-day output {output_mb:.1f} MB ({out.data.dtype}, {out.data.shape}); "
          f"peak RSS {peak_rss_mb:.0f} MB (before runs {rss_before:.0f} MB)")
    fast_tps, ref_tps = results["lookup"]
    print(f"sim: fast_tps={fast_tps:.0f} user_tps={results['user_lookup'][0]:.0f} "
          f"reference_tps={ref_tps:.0f} "
          f"ratio={fast_tps / ref_tps:.0f} peak_rss_mb={peak_rss_mb:.0f}")


if __name__ == "__main__":
    np.seterr(all="raise")
    main()
