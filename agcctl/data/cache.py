"""On-disk cache of generated datasets (parquet, written atomically).

Files go under :func:`agcctl._jit_cache.cache_root` (``$AGCCTL_CACHE``, else
``~/.cache/agcctl``). A file's name is a hash of everything that determines its content,
so a stale entry is never read; deleting the folder is always safe.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from agcctl._jit_cache import cache_root
from agcctl.atomic import atomic_path

__all__ = ["cache_key", "cached_frame"]


def cache_key(*parts: Any, sources: tuple[Path, ...] = ()) -> str:
    """Hash (16 hex digits) of JSON-serializable ``parts`` and the bytes of ``sources``."""
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode())
    for source in sources:
        digest.update(Path(source).read_bytes())
    return digest.hexdigest()[:16]


def cached_frame(kind: str, key: str, build: Callable[[], pd.DataFrame]) -> pd.DataFrame:
    """Return the cached frame ``<cache>/<kind>/<key>.parquet``, building it on a miss.

    An unreadable entry (e.g. truncated by a full disk, or in a folder this user may not
    read) is rebuilt; a cache folder that cannot be written only costs the rebuild next
    time. Entries are written through :func:`agcctl.atomic.atomic_path`, so a killed run
    leaves no partial entry, and its temporary file is removed by the next write.
    """
    path = cache_root() / kind / f"{key}.parquet"
    try:
        if path.is_file():
            return pd.read_parquet(path)
    except Exception:  # noqa: BLE001 - any unreadable entry is rebuilt below
        pass
    frame = build()
    try:
        with atomic_path(path) as tmp:
            frame.to_parquet(tmp)
    except OSError:  # agcctl.errors.OutputError included
        pass
    return frame
