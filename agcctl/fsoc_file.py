"""The versioned f_SoC table file: the table plus where it came from.

A trained table is an ``.npz`` file with

- ``f_soc``: the N gains (MW/MWh), what :func:`agcctl.controllers.lookup.load_table` reads;
- ``counts``: training windows per SoC bin; ``raw_mean``: the plain per-bin mean of K_e
  (NaN for an empty bin) before the thin-bin rule;
- ``metadata``: a JSON document with the format version, the config sections the table is
  valid for, w_e, T and the rest of the training settings, the training data's fingerprint
  and the code version.

:func:`check_compatible` refuses a table trained for another plant or lookup law.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agcctl.atomic import atomic_path
from agcctl.config import Config, config_to_dict
from agcctl.errors import ConfigError

FORMAT = "agcctl-fsoc-table"
FORMAT_VERSION = 1

COMPATIBILITY_SECTIONS = ("simulation", "generator", "bes", "agc")
"""Config sections a table must match in full (the plant the gains were optimized on)."""

COMPATIBILITY_LOOKUP_KEYS = ("kp", "ki_per_min", "bins")
"""Keys of the lookup section a table must match (the law the gains belong to)."""


@dataclass(frozen=True)
class TableFile:
    """Content of a table file.

    Attributes:
        f_soc: Gain per SoC bin (MW/MWh).
        counts: Training windows per bin (None for a plain table without provenance).
        raw_mean: Per-bin mean of K_e before the thin-bin rule (None likewise).
        metadata: Provenance (empty for a plain table).

    """

    f_soc: np.ndarray
    counts: np.ndarray | None
    raw_mean: np.ndarray | None
    metadata: dict[str, Any]


def compatibility_key(cfg: Config) -> dict[str, Any]:
    """The config values a table is valid for, as ``{"section.key": value}``."""
    sections = config_to_dict(cfg)
    key = {f"{name}.{k}": v for name in COMPATIBILITY_SECTIONS for k, v in sections[name].items()}
    key.update({f"lookup.{k}": sections["lookup"][k] for k in COMPATIBILITY_LOOKUP_KEYS})
    return key


def fingerprint(*parts: Any) -> str:
    """A short SHA-256 of JSON-serializable parts and arrays (deterministic)."""
    digest = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            digest.update(str(part.dtype).encode() + str(part.shape).encode())
            digest.update(np.ascontiguousarray(part).tobytes())
        else:
            digest.update(json.dumps(part, sort_keys=True, default=str).encode())
    return digest.hexdigest()[:20]


def make_table_file(f_soc: np.ndarray, counts: np.ndarray, raw_mean: np.ndarray,
                    provenance: dict[str, Any]) -> TableFile:
    """A table with its provenance; ``format`` and ``format_version`` are added."""
    metadata = {"format": FORMAT, "format_version": FORMAT_VERSION, **provenance}
    return TableFile(np.asarray(f_soc, dtype=float), np.asarray(counts, dtype=np.int64),
                     np.asarray(raw_mean, dtype=float), metadata)


def save_table(path: str | Path, table: TableFile) -> None:
    """Write a table file atomically.

    Args:
        path: Destination ``.npz`` file.
        table: Table with provenance (see :func:`make_table_file`).

    """
    with atomic_path(path) as tmp, tmp.open("wb") as handle:
        np.savez(handle, f_soc=table.f_soc, counts=table.counts, raw_mean=table.raw_mean,
                 metadata=np.array(json.dumps(table.metadata, sort_keys=True)))


def read_table_file(path: str | Path) -> TableFile:
    """Read a table file; a plain ``.npz`` with only ``f_soc`` has no provenance.

    Raises:
        ConfigError: If the file is missing, not a readable ``.npz``, lacks ``f_soc``, or
            has metadata of another format or a newer version.

    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            f_soc = np.asarray(data["f_soc"], dtype=float)
            extra = {k: np.asarray(data[k]) for k in ("counts", "raw_mean", "metadata")
                     if k in data.files}
    except KeyError:
        raise ConfigError(f"{path}: not an f_SoC table (no array f_soc)") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"{path}: cannot read f_SoC table (missing or corrupted file: "
                          f"{type(exc).__name__}: {exc})") from None
    metadata: dict[str, Any] = {}
    if "metadata" in extra:
        try:
            metadata = json.loads(str(extra["metadata"]))
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path}: corrupted table metadata: {exc}") from None
        if metadata.get("format") != FORMAT:
            raise ConfigError(f"{path}: metadata format {metadata.get('format')!r}, "
                              f"expected {FORMAT!r}")
        if metadata.get("format_version", 0) > FORMAT_VERSION:
            raise ConfigError(f"{path}: table format version {metadata['format_version']} is "
                              f"newer than this agcctl reads ({FORMAT_VERSION})")
    return TableFile(f_soc, extra.get("counts"), extra.get("raw_mean"), metadata)


def check_compatible(table: TableFile, cfg: Config, source: str | Path) -> None:
    """Refuse a table trained for another plant or lookup law than ``cfg``'s.

    A plain table (no metadata) is accepted as is.

    Raises:
        ConfigError: Naming the first config key that differs.

    """
    if not table.metadata:
        return
    trained = table.metadata.get("compatibility")
    if not isinstance(trained, dict):
        raise ConfigError(f"{source}: table metadata has no compatibility record")
    current = compatibility_key(cfg)
    for key in sorted(set(current) | set(trained)):
        if trained.get(key) != current.get(key):
            raise ConfigError(
                f"{source}: table was trained for {key} = {trained.get(key)!r} but the config "
                f"{cfg.name!r} has {current.get(key)!r}; train a table for this config "
                "(agcctl train)")
