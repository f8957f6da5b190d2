"""Uncorrected ACE for evaluation built from the real PJM RegD days (``docs/real-data.md``).

No real day has both RegA and RegD, so the paper's reconstruction cannot be run on the
real files alone. Instead each real RegD record gets a **modelled RegA**:

1. a surrogate ACE ``w_s`` of the same length (the calibrated generator, seeded by date)
   drives the PJM loop of the record's era, which gives RegA, the integrator I and the
   surrogate's own RegD;
2. the reconstruction's second stage (:func:`agcctl.data.reconstruct.remove_responses`)
   is run with that I and RegA but with the **real** RegD × C_d driving the BES.

The result is ``w = w_s + Pe_s − Pe_real`` (plus the anti-windup terms where the BES hits
its limits): the surrogate's slow wander and events, with the fast disturbance that the
surrogate's RegD answered replaced by the one PJM's real RegD answered.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from agcctl._jit_cache import source_fingerprint
from agcctl.config import Config, load_config
from agcctl.controllers import build_controller
from agcctl.data import pjm_files
from agcctl.data.cache import cache_key, cached_frame
from agcctl.data.eras import ERAS, era_of_day
from agcctl.data.reconstruct import LoopStart, remove_responses
from agcctl.data.synthetic import (
    SECONDS_PER_DAY,
    SyntheticAceParams,
    generate_ace,
    load_synthetic_params,
)
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate

__all__ = ["DEFAULT_REAL_SEED", "SPLIT_DAYS", "real_ace", "real_data_splits"]

DEFAULT_REAL_SEED = 2016
"""Base seed of the surrogate part; each record adds its first day's ordinal."""

SPLIT_DAYS: dict[str, tuple[str, tuple[str, ...]]] = {
    "train": (pjm_files.REGD_2016, ("2016-03-01", "2016-03-02", "2016-03-03", "2016-03-04",
                                    "2016-03-05")),
    "test_2016": (pjm_files.REGD_2016, ("2016-03-06", "2016-03-07")),
    "test_2020": (pjm_files.REGD_2020, ("2020-07-16", "2020-07-17", "2020-07-22")),
}
"""Real-data splits: the first 5 March-2016 days to train, the last 2 and July 2020 to test."""


def real_ace(regd: pd.Series, cfg: Config, params: SyntheticAceParams | None = None,
             seed: int = DEFAULT_REAL_SEED) -> pd.DataFrame:
    """Uncorrected ACE for each contiguous segment of a real normalized RegD series.

    Args:
        regd: Real RegD (p.u.) on a 2-s DatetimeIndex (several segments allowed).
        cfg: Loop configuration (capacities, units, AGC); the PJM law is set per era
            (:func:`agcctl.data.eras.era_of_day` of each segment's first day).
        params: Surrogate generator parameters (the slow part and events); default each
            segment's era's surrogate (``data/synthetic-<era>.toml``).
        seed: Base seed; a segment's surrogate uses ``seed + ordinal of its first day``.

    Returns:
        Frame with column ``ace_mw`` (MW) and ``bes_limited`` (True where the modelled BES
        could not deliver the real RegD), on the same index as ``regd``.

    """
    dt = cfg.simulation.dt_s
    step = np.timedelta64(int(round(dt * 1e9)), "ns")
    cuts = np.flatnonzero(np.diff(regd.index.to_numpy()) != step) + 1
    pieces = []
    for ticks in np.split(np.arange(len(regd)), cuts):
        seg = regd.iloc[ticks]
        first = seg.index[0]
        era = era_of_day(first)
        loop = era.loop_config(cfg)
        surrogate = params or load_synthetic_params(era.params_path)
        w_s = generate_ace(surrogate, len(seg) * dt / SECONDS_PER_DAY, seed + first.toordinal())
        state = PlantState.from_config(loop)
        sim = simulate(build_controller(loop, "pjm"), w_s, Plant.from_config(loop), state)
        regd_mw = seg.to_numpy() * loop.bes.power_mw
        rec = remove_responses(np.r_[sim["integral"], sim.final.integral], sim["rega"],
                               regd_mw, loop, LoopStart.at_rest(loop))
        limited = np.abs(rec.pe[1:] - np.clip(regd_mw[:-1], -loop.bes.power_mw,
                                              loop.bes.power_mw)) > 1e-9
        pieces.append(pd.DataFrame({"ace_mw": rec.w, "bes_limited": np.r_[limited, False]},
                                   index=seg.index))
    return pd.concat(pieces)


def real_data_splits(cfg: Config | None = None, params: SyntheticAceParams | None = None,
                     seed: int = DEFAULT_REAL_SEED, data_dir: str | Path | None = None,
                     cache: bool = True) -> dict[str, pd.DataFrame]:
    """The real-data evaluation splits: ``train``, ``test_2016`` and ``test_2020``.

    Built by :func:`real_ace` from the real RegD files (each file's contiguous record at
    once, then cut by day) and cached (:mod:`agcctl.data.cache`).

    Args:
        cfg: Loop configuration; default the default storage size.
        params: Surrogate parameters; default each record's era's (:func:`real_ace`).
        seed: Base seed of the surrogate part.
        data_dir: Folder of the real PJM files; default :func:`agcctl.data.pjm_files.pjm_dir`.
        cache: Use the on-disk cache.

    Returns:
        For each split a frame with column ``ace_mw`` (MW) on a 2-s DatetimeIndex; the
        2016 splits are contiguous; ``test_2020`` has two segments (07-16..17, 07-22).

    Raises:
        DataError: If a real file is missing or invalid.

    """
    cfg = cfg or load_config()
    surrogates = ([params] if params else
                  [load_synthetic_params(era.params_path) for era in ERAS.values()])
    files = {name: pjm_files.pjm_file(name, data_dir) for name, _ in SPLIT_DAYS.values()}

    def build(path: Path) -> pd.DataFrame:
        return real_ace(pjm_files.read_regd(path.name, path.parent), cfg, params, seed)

    frames = {}
    for name, path in files.items():
        settings = {"file": path.name, "config": dataclasses.asdict(cfg),
                    "surrogates": [dataclasses.asdict(p) for p in surrogates], "seed": seed,
                    "code": source_fingerprint()}
        key = cache_key(settings, sources=(path,))
        frames[name] = cached_frame("real", key, lambda p=path: build(p), settings)
    out = {}
    for split, (name, days) in SPLIT_DAYS.items():
        frame = frames[name]
        out[split] = frame.loc[frame.index.normalize().isin(pd.to_datetime(days)), ["ace_mw"]]
    return out
