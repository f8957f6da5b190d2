"""Valid JSON for every document agcctl writes: no NaN, no Infinity.

Python's :func:`json.dumps` writes ``NaN`` and ``Infinity`` by default, which no JSON parser
has to accept. :func:`json_text` writes a number that is not finite as ``null`` and says why
under the top-level key :data:`NULL_VALUES`; it serializes with ``allow_nan=False``, so a
document it returns is always valid JSON (RFC 8259). :func:`finite_json_text` is for a
document in which such a number can only be an error (a file that must be read back
exactly): it refuses it with one line naming the file and the field. Every JSON file of the
project is written through them or with ``allow_nan=False`` (``tests/test_hostile_json.py``
checks the source).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from agcctl.errors import AgcctlError

__all__ = ["NULL_VALUES", "finite_document", "finite_json_text", "json_text"]

NULL_VALUES = "null_values"
"""Top-level key of a document that had numbers that are not finite: ``{path: reason}``."""


def finite_document(document: Any, reasons: Mapping[str, str] | None = None
                    ) -> tuple[Any, dict[str, str]]:
    """A copy of ``document`` with every number that is not finite replaced by None.

    Args:
        document: Nested dicts, lists and tuples of JSON values (numpy scalars allowed).
        reasons: Why a value can be undefined, by its key (the last part of its path), e.g.
            ``{"pjm_score": "the run is shorter than one scoring window"}``.

    Returns:
        ``(copy, nulls)``: ``nulls`` maps the dotted path of each replaced value
        (``metrics.pjm_score``, ``points[3].score``) to its reason, or to ``"not a finite
        number (nan)"`` where ``reasons`` has none.
    """
    reasons = reasons or {}
    nulls: dict[str, str] = {}

    def clean(value: Any, path: str, key: str) -> Any:
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float) and not np.isfinite(value):
            nulls[path] = reasons.get(key, f"not a finite number ({value})")
            return None
        if isinstance(value, Mapping):
            return {k: clean(v, f"{path}.{k}" if path else str(k), str(k))
                    for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v, f"{path}[{i}]", key) for i, v in enumerate(value)]
        return value

    return clean(document, "", ""), nulls


def json_text(document: Any, reasons: Mapping[str, str] | None = None,
              indent: int | None = 2) -> str:
    """JSON text of ``document`` (with a final newline), numbers that are not finite as null.

    Args:
        document: The document; where it is a mapping and had such numbers, the text gains
            the key :data:`NULL_VALUES` with the path and reason of each.
        reasons: See :func:`finite_document`.
        indent: Indentation of :func:`json.dumps`.

    Returns:
        Valid JSON text.
    """
    clean, nulls = finite_document(document, reasons)
    if nulls and isinstance(clean, dict):
        clean[NULL_VALUES] = nulls
    return json.dumps(clean, indent=indent, allow_nan=False) + "\n"


def finite_json_text(document: Any, name: str, indent: int | None = 2) -> str:
    """JSON text of ``document`` (with a final newline), which must hold only finite numbers.

    Args:
        document: The document (see :func:`finite_document`).
        name: The file it goes to, for the message.
        indent: Indentation of :func:`json.dumps`.

    Returns:
        Valid JSON text.

    Raises:
        AgcctlError: ``NAME: field 'PATH' is not a finite number (nan); not written`` for
            the first such number.
    """
    clean, nulls = finite_document(document)
    if nulls:
        path, reason = next(iter(nulls.items()))
        raise AgcctlError(f"{name}: field {path!r} is {reason}; not written")
    return json.dumps(clean, indent=indent, allow_nan=False) + "\n"
