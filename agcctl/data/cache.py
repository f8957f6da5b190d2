"""On-disk cache of generated datasets (parquet, written atomically, verified on read).

Files go under :func:`agcctl._jit_cache.cache_root` (``$AGCCTL_CACHE``, else
``~/.cache/agcctl``). A file's name is a hash of everything that determines its content,
and the file carries a stamp of that hash, the settings and a fingerprint of its content
(:mod:`agcctl.cache_entry`, in the parquet schema's metadata): an entry that does not hold
what its name says is rebuilt with one warning line. Deleting the folder is always safe.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from agcctl._jit_cache import cache_root
from agcctl.atomic import atomic_path
from agcctl.cache_entry import (
    STAMP_FIELD,
    StaleEntry,
    check_entry_path,
    check_stamp,
    content_fingerprint,
    make_stamp,
    warn_rebuilt,
)

__all__ = ["cache_key", "cached_frame", "frame_fingerprint"]


def cache_key(*parts: Any, sources: tuple[Path, ...] = ()) -> str:
    """Hash (16 hex digits) of JSON-serializable ``parts`` and the bytes of ``sources``."""
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode())
    for source in sources:
        digest.update(Path(source).read_bytes())
    return digest.hexdigest()[:16]


def frame_fingerprint(frame: pd.DataFrame) -> str:
    """Fingerprint of a frame's content: column names, index and every column's values.

    Numbers and times by their bits; any other column (text) by its values as strings.
    """
    def values(series: pd.Series | pd.Index) -> Any:
        array = np.asarray(series)
        return array if array.dtype.kind in "biufcmM" else [str(v) for v in array]

    return content_fingerprint([str(c) for c in frame.columns], str(frame.index.name),
                               values(frame.index), *(values(frame[c]) for c in frame.columns))


def _read(path: Path, kind: str, key: str, settings: Any) -> pd.DataFrame:
    """The frame of a cache entry, after checking its stamp against its content."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
        frame = table.to_pandas()
        stamp = json.loads((table.schema.metadata or {}).get(STAMP_FIELD.encode(), b"null"))
    except Exception as exc:  # noqa: BLE001 - any unreadable entry is rebuilt
        raise StaleEntry(f"unreadable ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:200]})") from None
    check_stamp(stamp, kind, key, settings, frame_fingerprint(frame))
    return frame


def _write(path: Path, frame: pd.DataFrame, stamp: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame)
    metadata = {**(table.schema.metadata or {}),
                STAMP_FIELD.encode(): json.dumps(stamp, allow_nan=False).encode()}
    with atomic_path(path) as tmp:
        pq.write_table(table.replace_schema_metadata(metadata), tmp)


def cached_frame(kind: str, key: str, build: Callable[[], pd.DataFrame],
                 settings: Any = None) -> pd.DataFrame:
    """Return the cached frame ``<cache>/<kind>/<key>.parquet``, building it on a miss.

    An entry that is unreadable (e.g. truncated by a full disk), has no stamp, or whose
    stamp names another kind, key or settings or does not match its content, is rebuilt
    and overwritten, with one warning line naming it. A folder where the entry belongs is
    refused before the work (one error line). A cache folder that cannot be written only
    costs the rebuild next time. Entries are written through
    :func:`agcctl.atomic.atomic_path`, so a killed run leaves no partial entry.

    Args:
        kind: Sub-folder of the cache (what the frames are).
        key: The file's name: a hash of everything that determines the frame.
        build: Makes the frame on a miss.
        settings: What the frame is made with (JSON-serializable), kept in the stamp.

    Returns:
        The frame.

    Raises:
        AgcctlError: If a folder (or another non-file) is where the entry belongs.

    """
    path = cache_root() / kind / f"{key}.parquet"
    check_entry_path(path)
    if path.is_file():
        try:
            return _read(path, kind, key, settings)
        except StaleEntry as exc:
            warn_rebuilt(path, exc)
    frame = build()
    try:
        _write(path, frame, make_stamp(kind, key, settings, frame_fingerprint(frame)))
    except OSError:  # agcctl.errors.OutputError included
        pass
    return frame
