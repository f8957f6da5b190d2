"""The one check of a numeric series handed to the library: one-dimensional and finite."""

from __future__ import annotations

import numpy as np

from agcctl.errors import DataError

__all__ = ["finite_series"]


def finite_series(values: object, name: str, *, allow_empty: bool = True) -> np.ndarray:
    """Return ``values`` as a C-contiguous float64 array after checking it.

    Args:
        values: Anything ``numpy`` turns into an array.
        name: What the series is, for the message (e.g. ``uncorrected ACE``).
        allow_empty: Whether a series of length 0 is accepted.

    Returns:
        The series (a view where ``values`` already is one, else a copy).

    Raises:
        DataError: ``NAME: expected a one-dimensional series, got shape …``, ``NAME: the
            series is empty`` or ``NAME: non-finite value at tick K (nan; N in all)``.

    """
    try:
        array = np.ascontiguousarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name}: expected a series of numbers ({exc})") from None
    if array.ndim != 1:
        raise DataError(f"{name}: expected a one-dimensional series, got shape {array.shape}")
    if not allow_empty and array.size == 0:
        raise DataError(f"{name}: the series is empty")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        k = int(bad[0])
        raise DataError(f"{name}: non-finite value at tick {k} ({float(array[k])!r}; "
                        f"{bad.size} in all)")
    return array
