"""The stamp every on-disk cache entry carries, and its check when the entry is read.

The caches (the datasets of :mod:`agcctl.data.cache`, the tuning results and tables of
:class:`agcctl.perftable.run.TableCache`) name a file by a hash of what it was made from, but
a file's name proves nothing about its content: a file copied or edited under that name
would be believed. So each entry holds a stamp:

- ``kind``: what the entry is (``data``, ``tuning``, ``table``, …);
- ``key``: the hash the file is named by;
- ``settings``: what it was made with (JSON);
- ``content``: a fingerprint of the content itself.

:func:`check_stamp` compares all four with what the reader expects and with the content it
read; a mismatch (or a stamp missing, a defect the reader finds) is :class:`StaleEntry`, and
the entry is rebuilt with one warning line naming the file (:func:`warn_rebuilt`). Where a
rebuild cannot help (a folder where the entry's file belongs), :func:`check_entry_path`
refuses before any work, with one error line naming it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from agcctl.errors import AgcctlError
from agcctl.fsoc_file import fingerprint

__all__ = ["STAMP_FIELD", "StaleEntry", "check_entry_path", "check_stamp", "content_fingerprint",
           "make_stamp", "warn_rebuilt"]

STAMP_FIELD = "agcctl_cache_entry"
"""Where an entry holds its stamp (a JSON key, a parquet schema metadata key)."""


class StaleEntry(Exception):
    """A cache entry that does not hold what its name says; the message says why."""


def _plain(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples become lists, keys strings)."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def content_fingerprint(*parts: Any) -> str:
    """Fingerprint of an entry's content: arrays by their bits, the rest as JSON reads it back.

    So an entry's fingerprint is the same before it is written and after it is read.
    """
    return fingerprint(*(p if isinstance(p, np.ndarray) else _plain(p) for p in parts))


def make_stamp(kind: str, key: str, settings: Any, content: str) -> dict[str, Any]:
    """The stamp of a new entry.

    Args:
        kind: What the entry is.
        key: The hash its file is named by.
        settings: What it was made with (JSON-serializable).
        content: Fingerprint of its content.

    Returns:
        A JSON-ready dictionary.

    """
    return {"kind": kind, "key": key, "settings": _plain(settings), "content": content}


def check_stamp(stamp: Any, kind: str, key: str, settings: Any, content: str) -> None:
    """Check an entry's stamp against what the reader expects and the content it read.

    Args:
        stamp: The stamp as read (None when the entry has none).
        kind: The kind the reader expects.
        key: The hash the file is named by.
        settings: The settings the reader asks for.
        content: Fingerprint of the content as read.

    Raises:
        StaleEntry: Saying which of the four does not match.

    """
    if not isinstance(stamp, dict):
        raise StaleEntry("it has no provenance stamp (written by an older agcctl or by "
                         "hand)")
    if stamp.get("kind") != kind:
        raise StaleEntry(f"it is a {stamp.get('kind')!r} entry, expected {kind!r}")
    if stamp.get("key") != key:
        raise StaleEntry(f"it was made for key {stamp.get('key')!r}, not for the key {key!r} "
                         "it is named by (copied or renamed)")
    if stamp.get("settings") != _plain(settings):
        raise StaleEntry("it was made with other settings than its key stands for")
    if stamp.get("content") != content:
        raise StaleEntry("its content is not what was written (edited or damaged)")


def check_entry_path(path: Path) -> None:
    """Refuse, before any work, an entry that a rebuild could not replace.

    Raises:
        AgcctlError: ``cache entry PATH is a folder …``, naming it.

    """
    if path.exists() and not path.is_file():
        raise AgcctlError(f"cache entry {path} is a folder (or another non-file), so it "
                          "cannot be read or rebuilt: remove it, or run without the cache")


def warn_rebuilt(path: Path, reason: StaleEntry) -> None:
    """Say, in one line on stderr, that the entry ``path`` is rebuilt and why."""
    print(f"agcctl: warning: cache entry {path}: {reason}; rebuilding it", file=sys.stderr,
          flush=True)
