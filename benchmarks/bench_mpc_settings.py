"""Compare OSQP settings for the MPC's re-solves over several windows of the test split.

Each window (a size and a start tick of the first test days) is replayed for ``--ticks``
ticks with the config's settings and with each ``--setting`` variant (OSQP's own names,
``key=value`` pairs joined by commas, e.g. ``scaling=3`` or ``eps_abs=1e-4,eps_rel=1e-4``;
any OSQP setting, also those the config does not expose). For each it reports the OSQP
iterations per solve (mean and p99; they are deterministic, so runs one after another
compare), the replay's J relative to the config's, solve failures, and the largest
relative objective gap to Clarabel over ``--samples`` horizons sampled from the replay.
Times are printed but not compared (the runs are sequential). One tracking line per
variant::

    mpc_settings: variant=… iterations_ratio=… worst_window_ratio=… max_rel_gap=… max_rel_dj=…

``iterations_ratio`` is the variant's mean iterations over all windows over the config's.
"""

from __future__ import annotations

import argparse
import dataclasses
from types import SimpleNamespace
from typing import Any

import cvxpy as cp
import numpy as np
import osqp
import scipy.sparse as sp
from bench_mpc import Recorder, replay  # this script's folder is on the path

from agcctl.config import load_config
from agcctl.data.ace import load_ace
from agcctl.mpc import HindsightForecast, MpcController
from agcctl.mpc.controller import osqp_settings
from agcctl.mpc.qp import CompiledQp

WINDOWS = (("size-200mw-15min", 0), ("size-200mw-15min", 15_000), ("size-200mw-15min", 30_000),
           ("size-400mw-15min", 0), ("size-400mw-15min", 15_000), ("size-200mw-60min", 0))
"""(config, first tick in the test split) of each window."""


def parse_variant(text: str) -> dict[str, Any]:
    """``"a=1,b=2e-4"`` as OSQP settings (int where the value is a whole number literal)."""
    out: dict[str, Any] = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--setting {text!r}: expected key=value[,key=value…]")
        try:
            out[key.strip()] = int(value)
        except ValueError:
            try:
                out[key.strip()] = float(value)
            except ValueError:
                raise ValueError(f"--setting {text!r}: {value!r} is not a number") from None
    try:  # OSQP refuses unknown settings and bad values at setup: try them on a tiny QP
        one = sp.csc_matrix(np.eye(1))
        osqp.OSQP().setup(one, np.zeros(1), one, np.zeros(1), np.ones(1), verbose=False, **out)
    except (ValueError, osqp.OSQPException) as exc:
        raise ValueError(f"--setting {text!r}: OSQP refused it ({exc!r})") from None
    return out


def window(config: str, offset: int, ticks: int, samples: int,
           extra: dict[str, Any]) -> dict[str, Any]:
    """One window with the config's OSQP settings updated by ``extra``."""
    cfg = load_config(config)
    w = load_ace(None, "test").values[offset:offset + ticks + cfg.mpc.horizon_ticks + 1]
    controller = MpcController(cfg, HindsightForecast(w))
    settings = {**dataclasses.asdict(osqp_settings(cfg)), **extra}
    qp = CompiledQp(controller.model.problem, SimpleNamespace(**settings))
    controller.qp = qp
    controller.reset()
    recorder = Recorder(controller, max(1, ticks // samples))
    run, wall = replay(cfg, controller, w[:ticks])
    gaps = []
    for values, info in recorder.samples[:samples]:
        for p in controller.model.problem.parameters():
            p.value = values[p.id]
        controller.model.problem.solve(solver=cp.CLARABEL)
        reference = controller.model.problem.value
        gaps.append(abs(info.objective - reference) / abs(reference))
    iterations = np.asarray(run.stats.iterations[1:], dtype=float)
    return {"iterations": iterations, "J": run.objective, "wall": wall,
            "failures": run.stats.counts["solve_failures"], "gap": max(gaps, default=np.nan)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE[,…]",
                        help="an OSQP settings variant (repeat for more)")
    parser.add_argument("--ticks", type=int, default=1_500, help="ticks per window (1,500)")
    parser.add_argument("--samples", type=int, default=20,
                        help="horizons per window checked against Clarabel (20)")
    args = parser.parse_args()
    for name in ("ticks", "samples"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} {getattr(args, name)}: expected a whole number >= 1")
    try:
        variants = {"config": {}} | {text: parse_variant(text) for text in args.setting}
    except ValueError as exc:
        parser.error(str(exc))

    results: dict[str, list[dict[str, Any]]] = {name: [] for name in variants}
    for config, offset in WINDOWS:
        print(f"\n{config}, test ticks {offset:,} … {offset + args.ticks:,}")
        for name, extra in variants.items():
            r = window(config, offset, args.ticks, args.samples, extra)
            results[name].append(r)
            base = results["config"][-1]
            print(f"  {name:32s} iterations {r['iterations'].mean():6.2f} / p99 "
                  f"{np.percentile(r['iterations'], 99):5.0f}  J {r['J']:12.2f} "
                  f"({(r['J'] - base['J']) / base['J']:+.1e})  gap {r['gap']:.1e}  "
                  f"failures {r['failures']}  {r['wall']:.1f} s")
    print()
    base_it = [r["iterations"].mean() for r in results["config"]]
    for name, rows in results.items():
        ratios = [r["iterations"].mean() / b for r, b in zip(rows, base_it, strict=True)]
        total = sum(r["iterations"].mean() for r in rows) / sum(base_it)
        dj = max(abs(r["J"] - b["J"]) / b["J"] for r, b in zip(rows, results["config"],
                                                                strict=True))
        print(f"mpc_settings: variant={name.replace(' ', '')} iterations_ratio={total:.3f} "
              f"worst_window_ratio={max(ratios):.3f} "
              f"max_rel_gap={max(r['gap'] for r in rows):.3e} max_rel_dj={dj:.2e}")


if __name__ == "__main__":
    main()
