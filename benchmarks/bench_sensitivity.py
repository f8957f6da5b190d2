"""How far the performance table moves under last-bit changes, and under a real model change.

Runs the quick-profile table (six sizes, the regression's settings, no cache) on the default
data and on variants of it, and prints per group of numbers (test metrics, f_SoC, w_e) the
largest relative change against the unperturbed run:

- ``ulp-<seed>``: every ACE sample moved by one ulp up or down (random signs, seeded): what
  another CPU's or library's last bits can do at most to the input;
- ``cpu``: the same table computed in a subprocess on the other CPU path (numpy without
  AVX-512 kernels, numba for a generic x86-64, OpenBLAS's Haswell kernels), with a cache
  folder of its own;
- ``deadband+1%``: ``generator.deadband_fraction`` raised by 1 %: a real change of a model
  default that the regression must catch.

The regression tolerance (``agcctl.perftable.regress.DEFAULT_RTOL``, docs/regression.md) is
chosen from these figures. The last line is for tracking:

    sensitivity: ulp_max=… cpu_max=… deadband_median=… rtol=… caught=…
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from agcctl.config import SIZE_NAMES, config_from_dict, config_to_dict, load_config
from agcctl.data.ace import SplitData
from agcctl.perftable.profiles import PROFILES
from agcctl.perftable.regress import DEFAULT_RTOL, baseline_document, compare
from agcctl.perftable.report import run_document, to_json
from agcctl.perftable.run import run_table

OTHER_CPU = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
             "NUMBA_CPU_NAME": "generic", "OPENBLAS_CORETYPE": "Haswell"}
"""Environment of the emulated other CPU path."""


def table_document(configs: list, data: SplitData) -> dict[str, Any]:
    """The regression's document of a quick-profile table run (no cache)."""
    run = run_table(configs, data, PROFILES["quick"], cache_dir=None)
    return json.loads(to_json(baseline_document(run_document(run))))


def leaf_changes(a: Any, b: Any, where: str = "") -> dict[str, float]:
    """Relative change of every number of two documents of the same shape, by path."""
    if isinstance(a, dict):
        out: dict[str, float] = {}
        for key in a:
            out.update(leaf_changes(a[key], b[key], f"{where}.{key}" if where else key))
        return out
    if isinstance(a, list):
        if a and isinstance(a[0], dict) and "size" in a[0]:
            other = {row["size"]: row for row in b}
            out = {}
            for row in a:
                out.update(leaf_changes(row, other[row["size"]], f"{where}[{row['size']}]"))
            return out
        out = {}
        for i, (x, y) in enumerate(zip(a, b)):
            out.update(leaf_changes(x, y, f"{where}[{i}]"))
        return out
    if isinstance(a, (int, float)) and not isinstance(a, bool):
        x, y = float(a), float(b)
        if x == y or (np.isnan(x) and np.isnan(y)):
            return {where: 0.0}
        return {where: abs(x - y) / max(abs(x), abs(y), 1e-12)}
    return {}


def group_of(path: str) -> str:
    """Group of a number's path: ``metrics.<column>``, ``f_soc``, ``soc_weight``, …."""
    parts = path.split("].", 1)[-1].split(".")
    if parts[0] == "metrics":
        return f"metrics.{parts[1]}"
    return parts[0].split("[")[0]


def summarize(changes: dict[str, float]) -> dict[str, tuple[float, str]]:
    """Largest change per group, with the path where it is."""
    out: dict[str, tuple[float, str]] = {}
    for path, change in changes.items():
        group = group_of(path)
        if group not in out or change > out[group][0]:
            out[group] = (change, path)
    return out


def perturbed(data: SplitData, seed: int) -> SplitData:
    """Both splits with every sample moved one ulp in a random direction."""
    rng = np.random.default_rng(seed)

    def move(values: np.ndarray) -> np.ndarray:
        up = rng.random(values.size) < 0.5
        return np.where(up, np.nextafter(values, np.inf), np.nextafter(values, -np.inf))

    return SplitData(*(type(s)(move(s.values), s.start, s.source, s.split, s.breaks)
                       for s in (data.train, data.test)))


def with_deadband(cfg, factor: float):
    """The config with ``generator.deadband_fraction`` multiplied by ``factor``."""
    sections = config_to_dict(cfg)
    sections["generator"]["deadband_fraction"] *= factor
    return config_from_dict(sections, source=f"{cfg.name} (deadband x{factor})", name=cfg.name)


def other_cpu_document(out: Path) -> dict[str, Any]:
    """The quick table computed in a subprocess on the emulated other CPU path."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, **OTHER_CPU, "AGCCTL_CACHE": cache}
        subprocess.run([sys.executable, "-m", "agcctl.cli", "regress", "--profile", "quick",
                        "--no-progress", "--update-baseline", "--baseline", str(out)],
                       env=env, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text(encoding="utf-8"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="one-ulp perturbations to run")
    parser.add_argument("--rtol", type=float, default=DEFAULT_RTOL,
                        help="tolerance to check the deadband change against")
    args = parser.parse_args()

    configs = [load_config(name) for name in SIZE_NAMES]
    data = PROFILES["quick"].split()
    started = time.perf_counter()
    base = table_document(configs, data)
    print(f"base run: {time.perf_counter() - started:.0f} s")
    variants: dict[str, dict[str, Any]] = {}
    for seed in range(args.seeds):
        variants[f"ulp-{seed}"] = table_document(configs, perturbed(data, seed))
    with tempfile.TemporaryDirectory() as tmp:
        variants["cpu"] = other_cpu_document(Path(tmp) / "cpu.json")
    variants["deadband+1%"] = table_document([with_deadband(c, 1.01) for c in configs], data)

    groups = sorted({group_of(p) for p in leaf_changes(base, base)})
    print(f"{'variant':<12}" + "".join(f"{g:>16}" for g in groups))
    summaries = {}
    for name, document in variants.items():
        summaries[name] = summarize(leaf_changes(base, document))
        print(f"{name:<12}" + "".join(f"{summaries[name].get(g, (0.0, ''))[0]:>16.2e}"
                                      for g in groups))
    for name, summary in summaries.items():
        worst = max(summary.values())
        print(f"  {name}: largest change {worst[0]:.2e} at {worst[1]}")
    ulp_max = max(max(summaries[n].values())[0] for n in variants if n.startswith("ulp"))
    cpu_max = max(summaries["cpu"].values())[0]
    deadband = [c for p, c in leaf_changes(base, variants["deadband+1%"]).items()
                if group_of(p).startswith("metrics.")]
    print(f"deadband+1%: median test-metric change {np.median(deadband):.2e}")
    for rtol in sorted({1e-6, 1e-9, 1e-12, args.rtol}, reverse=True):
        drifts = compare(base, variants["deadband+1%"], rtol)
        print(f"  rtol {rtol:g}: {rtol / max(ulp_max, 1e-300):.1e} x ulp spread; deadband+1% "
              f"gives {len(drifts)} drift line(s), {sum(c > rtol for c in deadband)} of "
              f"{len(deadband)} test metrics beyond it")
    caught = bool(compare(base, variants["deadband+1%"], args.rtol))
    print(f"sensitivity: ulp_max={ulp_max:.3e} cpu_max={cpu_max:.3e} "
          f"deadband_median={np.median(deadband):.3e} rtol={args.rtol:g} caught={caught}")

if __name__ == "__main__":
    main()
