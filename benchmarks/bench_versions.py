"""Compare this tree's speed with another revision's, side by side in one run.

Checks out ``--base`` (default ``HEAD``) into a temporary git worktree and runs
``benchmarks/bench_sim.py`` and ``benchmarks/bench_training.py --quick`` of both trees in
alternation (base first in odd rounds, this tree first in even ones), each in a fresh process
with its own compile cache (warmed by one untimed run), so that both see the same load.
Prints every round, then the medians and the ratios; the last line is for tracking:

    versions: fast_tps_ratio=… user_tps_ratio=… windows_per_s_ratio=… rounds=…

(ratios of the medians). A ratio above 1 means this tree is faster. The best round of each
is printed too: on a shared machine it is the figure least disturbed by other load.
``user_tps`` is the compiled loop running the lookup law registered from outside the
package (``bench_sim.py``'s ``user_lookup``); a base from before laws could be registered
has no such figure, and its built-in lookup law (the same arithmetic) stands in for it.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = {
    "sim": ["benchmarks/bench_sim.py", "--repeats", "5", "--reference-ticks", "2000"],
    "training": ["benchmarks/bench_training.py", "--quick", "--workers", "1",
                 "--baseline-windows", "20"],
}
"""The benchmark runs, each in a fresh process per tree and round."""

FIGURES = {
    "fast_tps": ("sim", r"^sim: .*\bfast_tps=(\d+)", None),
    "user_tps": ("sim", r"^sim: .*\buser_tps=(\d+)", "fast_tps"),
    "windows_per_s": ("training", r"^training: .*\bwindows_per_s=(\d+)", None),
}
"""Figure: (the run printing it, its pattern, the figure standing in where a tree has none)."""


def measure(tree: Path, cache: Path, run: str) -> dict[str, float]:
    """The figures of one run of one tree, from a fresh process."""
    args = RUNS[run]
    env = {**os.environ, "PYTHONPATH": str(tree), "AGCCTL_CACHE": str(cache)}
    done = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                          text=True, check=True)
    found = {}
    for figure, (of, pattern, _) in FIGURES.items():
        match = re.search(pattern, done.stdout, re.M) if of == run else None
        if match is not None:
            found[figure] = float(match[1])
    for figure, (of, _, stand_in) in FIGURES.items():
        if of == run and figure not in found:
            if stand_in not in found:
                raise SystemExit(f"{figure}: no figure in the output of {args[0]}:\n"
                                 f"{done.stdout}")
            found[figure] = found[stand_in]
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="HEAD", help="revision to compare with")
    parser.add_argument("--rounds", type=int, default=5, help="timed rounds per tree")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="agcctl-bench-") as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), args.base], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            trees = {"base": base, "this": ROOT}
            caches = {name: Path(tmp) / f"cache-{name}" for name in trees}
            results = {(t, f): [] for t in trees for f in FIGURES}
            for name, tree in trees.items():  # compile and cache, untimed
                for run in RUNS:
                    measure(tree, caches[name], run)
            for r in range(args.rounds):
                order = list(trees.items()) if r % 2 == 0 else list(trees.items())[::-1]
                for run in RUNS:
                    for name, tree in order:
                        for figure, value in measure(tree, caches[name], run).items():
                            results[name, figure].append(value)
                            print(f"round {r + 1} {name:4s} {figure:14s} {value:14,.0f}",
                                  flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                           check=False, capture_output=True)
    ratios = {}
    for figure in FIGURES:
        b = statistics.median(results["base", figure])
        t = statistics.median(results["this", figure])
        best_b, best_t = max(results["base", figure]), max(results["this", figure])
        ratios[figure] = t / b
        print(f"{figure:14s} median base {b:14,.0f}   this {t:14,.0f}   ratio {t / b:.3f}   "
              f"best base {best_b:14,.0f}   this {best_t:14,.0f}   ratio {best_t / best_b:.3f}")
    print("versions: " + " ".join(f"{figure}_ratio={ratio:.3f}"
                                  for figure, ratio in ratios.items())
          + f" rounds={args.rounds}")


if __name__ == "__main__":
    main()
