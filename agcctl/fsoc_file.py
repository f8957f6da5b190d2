"""The versioned f_SoC table file: the table plus where it came from.

A trained table is an ``.npz`` file with

- ``f_soc``: the N gains (MW/MWh), what :func:`agcctl.controllers.lookup.load_table` reads;
- ``counts``: training windows per SoC bin; ``raw_mean``: the plain per-bin mean of K_e
  (NaN for an empty bin) before the thin-bin rule;
- ``metadata``: a JSON document with the format version, the config sections the table is
  valid for, w_e, T and the rest of the training settings, the training data's fingerprint
  and the code version.

Reading a file checks every array and every field of :data:`METADATA_FIELDS` (present, of
its type and range) and that the metadata holds finite numbers only; a hand-edited or
damaged file is refused with one line naming the file and the field. Writing checks the
same, so that a file this module writes always reads back. :func:`check_compatible` refuses
a table trained for another plant or lookup law.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agcctl.atomic import atomic_path
from agcctl.config import GAIN, SOC_WEIGHT, TICKS, Config, config_to_dict
from agcctl.errors import ConfigError

__all__ = ["COMPATIBILITY_LOOKUP_KEYS", "COMPATIBILITY_SECTIONS", "FORMAT", "FORMAT_VERSION",
           "METADATA_FIELDS", "TableFile", "check_compatible", "check_gains", "check_metadata",
           "check_table_path", "compatibility_key", "fingerprint", "make_table_file",
           "read_table_file", "save_table"]

FORMAT = "agcctl-fsoc-table"
FORMAT_VERSION = 1

COMPATIBILITY_SECTIONS = ("simulation", "generator", "bes", "agc")
"""Config sections a table must match in full (the plant the gains were optimized on)."""

COMPATIBILITY_LOOKUP_KEYS = ("kp", "ki_per_min", "bins")
"""Keys of the lookup section a table must match (the law the gains belong to)."""


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


METADATA_FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "format_version": (lambda v: _count(v) and 1 <= v, "an integer >= 1"),
    "config_name": (lambda v: isinstance(v, str), "a string"),
    "config": (lambda v: isinstance(v, dict), "a JSON object (the config sections)"),
    "compatibility": (lambda v: isinstance(v, dict), "a JSON object of config keys"),
    "training": (lambda v: isinstance(v, dict), "a JSON object (the training settings)"),
    "soc_weight": (SOC_WEIGHT.contains, SOC_WEIGHT.expected),
    "window_ticks": (TICKS.contains, TICKS.expected),
    "windows": (lambda v: _count(v) and v >= 1, "a positive integer"),
    "thin_bins": (_count, "an integer >= 0"),
    "data": (lambda v: isinstance(v, dict), "a JSON object (the training data)"),
    "code": (lambda v: isinstance(v, dict), "a JSON object (the code version)"),
}
"""Fields every table metadata holds besides ``format``, with their check and expectation."""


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


def check_table_path(path: str | Path) -> None:
    """Refuse a table file name that does not end in ``.npz``, before any work.

    :func:`agcctl.controllers.lookup.load_table` reads any other name as a CSV table.

    Args:
        path: Where a table file is to be written.

    Raises:
        ConfigError: ``PATH: unsupported output format for an f_SoC table (use .npz)``.

    """
    if Path(path).suffix != ".npz":
        raise ConfigError(f"{path}: unsupported output format for an f_SoC table (use .npz)")


def save_table(path: str | Path, table: TableFile) -> None:
    """Write a table file atomically.

    Args:
        path: Destination ``.npz`` file.
        table: Table with provenance (see :func:`make_table_file`).

    Raises:
        ConfigError: If ``path`` does not end in ``.npz`` (:func:`check_table_path`) or the
            table would not read back (:func:`read_table_file`'s checks).

    """
    check_table_path(path)
    _check_arrays(table.f_soc, table.counts, table.raw_mean, path)
    if table.metadata:
        check_metadata(table.metadata, path)
    text = json.dumps(table.metadata, sort_keys=True, allow_nan=False)
    with atomic_path(path) as tmp, tmp.open("wb") as handle:
        np.savez(handle, f_soc=table.f_soc, counts=table.counts, raw_mean=table.raw_mean,
                 metadata=np.array(text))


def read_table_file(path: str | Path) -> TableFile:
    """Read a table file; a plain ``.npz`` with only ``f_soc`` has no provenance.

    Raises:
        ConfigError: If the file is missing, not a readable ``.npz``, lacks ``f_soc``, has
            arrays of the wrong shape or values, or metadata of another format, a newer
            version, or with a field missing, of the wrong type or not finite.

    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            f_soc = np.asarray(data["f_soc"])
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
        check_metadata(metadata, path)
    _check_arrays(f_soc, extra.get("counts"), extra.get("raw_mean"), path)
    return TableFile(f_soc.astype(float, copy=False), extra.get("counts"), extra.get("raw_mean"),
                     metadata)


def _non_finite(value: Any, where: str = "") -> tuple[str, float] | None:
    """The first (dotted path, value) of a number in a JSON document that is not finite."""
    if isinstance(value, float) and not np.isfinite(value):
        return where, value
    items = (value.items() if isinstance(value, dict)
             else enumerate(value) if isinstance(value, list) else ())
    for key, item in items:
        found = _non_finite(item, f"{where}.{key}" if where else str(key))
        if found is not None:
            return found
    return None


def check_metadata(metadata: Any, path: str | Path) -> None:
    """Check a table's metadata: format, version, every field of :data:`METADATA_FIELDS`.

    Raises:
        ConfigError: ``PATH: metadata field F = V: expected WHAT`` (or missing), or the
            path of a number that is not finite.

    """
    if not isinstance(metadata, dict):
        raise ConfigError(f"{path}: table metadata is {type(metadata).__name__}, expected a "
                          "JSON object")
    if metadata.get("format") != FORMAT:
        raise ConfigError(f"{path}: metadata format {metadata.get('format')!r}, "
                          f"expected {FORMAT!r}")
    for name, (check, expected) in METADATA_FIELDS.items():
        if name not in metadata:
            raise ConfigError(f"{path}: metadata field {name} is missing (expected {expected}); "
                              "the file was edited or damaged: train the table again")
        if not check(metadata[name]):
            raise ConfigError(f"{path}: metadata field {name} = {metadata[name]!r}: expected "
                              f"{expected}")
    if metadata["format_version"] > FORMAT_VERSION:
        raise ConfigError(f"{path}: table format version {metadata['format_version']} is "
                          f"newer than this agcctl reads ({FORMAT_VERSION})")
    found = _non_finite(metadata)
    if found is not None:
        raise ConfigError(f"{path}: metadata field {found[0]} = {found[1]!r}: expected a "
                          "finite number")


def check_gains(f_soc: np.ndarray, path: str | Path, name: str = "array f_soc") -> None:
    """Check the gains of an f_SoC table: real numbers, each within :data:`~agcctl.config.GAIN`.

    That is the range of ``lookup.constant_gain``, the gain of every bin without a table.

    Args:
        f_soc: The gains as read, one per SoC bin (any dtype; bool and complex are refused).
        path: The table file, for the message.
        name: What holds the gains in the file, for the message.

    Raises:
        ConfigError: ``PATH: NAME: expected real numbers (gains in MW/MWh), got dtype D`` or
            ``PATH: NAME, bin K = V: expected a number >= 0 up to 1e6 MW/MWh, as
            lookup.constant_gain``.

    """
    f_soc = np.asarray(f_soc)
    if f_soc.dtype.kind not in "iuf":
        raise ConfigError(f"{path}: {name}: expected real numbers (gains in MW/MWh), got dtype "
                          f"{f_soc.dtype}")
    bad = ~(np.isfinite(f_soc) & (f_soc >= GAIN.low) & (f_soc <= GAIN.high))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ConfigError(f"{path}: {name}, bin {k} = {float(f_soc[k])!r}: expected "
                          f"{GAIN.expected} MW/MWh, as lookup.constant_gain")


def _check_arrays(f_soc: np.ndarray, counts: np.ndarray | None, raw_mean: np.ndarray | None,
                  path: str | Path) -> None:
    """Check the arrays of a table file: gains (:func:`check_gains`); counts and means to match.

    Raises:
        ConfigError: Naming the file, the array and the first bad entry.

    """
    f_soc = np.asarray(f_soc)
    if f_soc.ndim != 1 or f_soc.size == 0:
        raise ConfigError(f"{path}: array f_soc has shape {f_soc.shape}, expected one gain per "
                          "SoC bin")
    check_gains(f_soc, path)
    for name, array in (("counts", counts), ("raw_mean", raw_mean)):
        if array is not None and np.shape(array) != f_soc.shape:
            raise ConfigError(f"{path}: array {name} has shape {np.shape(array)}, expected "
                              f"{f_soc.shape} as f_soc")
    if counts is not None:
        counts = np.asarray(counts)
        if counts.dtype.kind not in "iu" or np.any(counts < 0):
            raise ConfigError(f"{path}: array counts: expected integers >= 0 (windows per bin)")
    if raw_mean is not None:
        raw_mean = np.asarray(raw_mean)
        if raw_mean.dtype.kind != "f" or np.any(np.isinf(raw_mean)):
            raise ConfigError(f"{path}: array raw_mean: expected finite numbers, NaN for an "
                              "empty bin")


def check_compatible(table: TableFile, cfg: Config, source: str | Path) -> None:
    """Refuse a table trained for another plant or lookup law than ``cfg``'s.

    A plain table (no metadata) is accepted as is. A key the table's record lacks was not
    a config key when the table was trained: the table holds for its default (a new key's
    default is the loop as it was before the key existed).

    Raises:
        ConfigError: Naming the first config key that differs.

    """
    if not table.metadata:
        return
    trained = table.metadata.get("compatibility")
    if not isinstance(trained, dict):
        raise ConfigError(f"{source}: table metadata has no compatibility record")
    current = compatibility_key(cfg)
    trained = {**compatibility_key(Config()), **trained}
    for key in sorted(set(current) | set(trained)):
        if trained.get(key) != current.get(key):
            raise ConfigError(
                f"{source}: table was trained for {key} = {trained.get(key)!r} but the config "
                f"{cfg.name!r} has {current.get(key)!r}; train a table for this config "
                "(agcctl train)")
