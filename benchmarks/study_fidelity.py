"""The study of docs/fidelity.md: the paper's result under response settings and gains.

For each setting (an ACE measurement filter T_f, a BES response lag T_b, or another K^D_p
of the proposed law) and each storage size, it trains f_SoC for that setting, runs PJM, LQR
(the paper's K) and the proposed controller on the test split, and linearizes the 2-s loop
of each controller (``agcctl.analysis``: ρ_fast, the largest |z| of the tick-rate poles, and
the spectral radius). It prints one Markdown table and, with ``--json``, writes every number.

Usage::

    .venv/bin/python benchmarks/study_fidelity.py [--sizes LIST] [--stride N] [--json FILE]

Training uses w_e = ``training.soc_weight`` (no tuning) and every ``--stride``-th window
start over the 30 training days; the test split is the paper's 15 days.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from agcctl.analysis import fast_radius, linearize
from agcctl.atomic import write_text_atomic
from agcctl.config import Config, load_config
from agcctl.controllers import build_controller
from agcctl.model.loop import Plant
from agcctl.perftable.profiles import Profile
from agcctl.perftable.run import run_table

SETTINGS: dict[str, dict[str, dict[str, float]]] = {
    "today (T_f = 0, T_b = 0)": {},
    "ACE filter T_f = 10 s": {"agc": {"ace_filter_time_constant_s": 10.0}},
    "ACE filter T_f = 30 s": {"agc": {"ace_filter_time_constant_s": 30.0}},
    "ACE filter T_f = 60 s": {"agc": {"ace_filter_time_constant_s": 60.0}},
    "BES lag T_b = 2 s": {"bes": {"response_time_constant_s": 2.0}},
    "BES lag T_b = 4 s": {"bes": {"response_time_constant_s": 4.0}},
    "T_f = 30 s, T_b = 4 s": {"agc": {"ace_filter_time_constant_s": 30.0},
                              "bes": {"response_time_constant_s": 4.0}},
    "today, K^D_p = 0.75": {"lookup": {"kp": 0.75}},
    "today, K^D_p = 0.5": {"lookup": {"kp": 0.5}},
}
"""Each setting: config sections and the values it changes."""

SIZES = ("size-200mw-15min", "size-300mw-15min", "size-400mw-15min")
COLUMNS = {"pjm": "pjm", "lqr": "lqr", "proposed": "lookup"}


def with_setting(cfg: Config, change: dict[str, dict[str, float]]) -> Config:
    """``cfg`` with the setting's values replaced, section by section."""
    sections = {name: dataclasses.replace(getattr(cfg, name), **values)
                for name, values in change.items()}
    return dataclasses.replace(cfg, **sections)


def radii(cfg: Config, controller: str, table: np.ndarray | None) -> dict[str, float]:
    """Spectral radius and tick-rate pole radius of the linear 2-s loop (f_SoC at SoC 0.5)."""
    loop = linearize(build_controller(cfg, controller, table), Plant.from_config(cfg))
    poles = np.linalg.eigvals(loop.a)
    return {"spectral": float(np.max(np.abs(poles))), "fast": fast_radius(poles)}


def main() -> None:
    """Run the study and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(SIZES))
    parser.add_argument("--stride", type=int, default=8, help="training window stride")
    parser.add_argument("--json", type=Path, help="write every number here")
    args = parser.parse_args()
    profile = Profile("study", 45.0, 30.0, args.stride, None, "fidelity study")
    data = profile.split()
    rows = []
    print("| setting | size | ρ_fast PJM | ρ_fast LQR | ρ_fast proposed | ACE² PJM | ACE² LQR "
          "| ACE² proposed "
          "| e² PJM | e² LQR | e² proposed | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for setting, change in SETTINGS.items():
        for size in args.sizes.split(","):
            started = time.perf_counter()
            cfg = with_setting(load_config(size), change)
            result = run_table([cfg], data, profile, tune=False).sizes[0]
            table = result.table.f_soc
            rho = {col: radii(cfg, ctl, table if ctl == "lookup" else None)
                   for col, ctl in COLUMNS.items()}
            metrics = {col: {"ace2_mean": result.metrics[col]["ace2_mean"],
                             "e2_mean": result.metrics[col]["e2_mean"]} for col in COLUMNS}
            seconds = time.perf_counter() - started
            rows.append({"setting": setting, "size": size, "radius": rho,
                         "metrics": metrics, "seconds": seconds})
            print(f"| {setting} | {size.removeprefix('size-')} | "
                  + " | ".join(f"{rho[c]['fast']:.3f}" for c in COLUMNS) + " | "
                  + " | ".join(f"{metrics[c]['ace2_mean'] / 1e3:.1f}k" for c in COLUMNS) + " | "
                  + " | ".join(f"{metrics[c]['e2_mean']:.0f}" for c in COLUMNS)
                  + f" | {seconds:.0f} |", flush=True)
    if args.json:
        write_text_atomic(args.json, json.dumps({"stride": args.stride, "rows": rows},
                                                indent=1) + "\n")


if __name__ == "__main__":
    main()
