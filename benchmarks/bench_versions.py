"""Compare this tree's speed with another revision's, side by side in one run.

Checks out ``--base`` (default ``HEAD``) into a temporary git worktree and runs
``benchmarks/bench_sim.py`` and ``benchmarks/bench_training.py --quick`` of both trees in
alternation (base first in odd rounds, this tree first in even ones), each in a fresh process
with its own compile cache (warmed by one untimed run), so that both see the same load.
Prints every round, then the medians and the ratios; the last line is for tracking:

    versions: fast_tps_ratio=… windows_per_s_ratio=… rounds=…

(ratios of the medians). A ratio above 1 means this tree is faster. The best round of each
is printed too: on a shared machine it is the figure least disturbed by other load.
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
FIGURES = {
    "fast_tps": (["benchmarks/bench_sim.py", "--repeats", "5", "--reference-ticks", "2000"],
                 r"^sim: fast_tps=(\d+)"),
    "windows_per_s": (["benchmarks/bench_training.py", "--quick", "--workers", "1",
                       "--baseline-windows", "20"], r"^training: windows_per_s=(\d+)"),
}


def measure(tree: Path, cache: Path, figure: str) -> float:
    """One figure of one tree, from a fresh process."""
    args, pattern = FIGURES[figure]
    env = {**os.environ, "PYTHONPATH": str(tree), "AGCCTL_CACHE": str(cache)}
    done = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                          text=True, check=True)
    match = re.search(pattern, done.stdout, re.M)
    if match is None:
        raise SystemExit(f"{figure}: no figure in the output of {args[0]}:\n{done.stdout}")
    return float(match[1])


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
                for figure in FIGURES:
                    measure(tree, caches[name], figure)
            for r in range(args.rounds):
                order = list(trees.items()) if r % 2 == 0 else list(trees.items())[::-1]
                for figure in FIGURES:
                    for name, tree in order:
                        value = measure(tree, caches[name], figure)
                        results[name, figure].append(value)
                        print(f"round {r + 1} {name:4s} {figure:14s} {value:14,.0f}", flush=True)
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
    print(f"versions: fast_tps_ratio={ratios['fast_tps']:.3f} "
          f"windows_per_s_ratio={ratios['windows_per_s']:.3f} rounds={args.rounds}")


if __name__ == "__main__":
    main()
