"""The one check of a numeric series handed to the library: one-dimensional and finite.

:func:`ace_series` adds the physical range of uncorrected ACE that the data readers apply
(:data:`ACE_LIMIT_MW`).
"""

from __future__ import annotations

import numpy as np

from agcctl.errors import DataError

__all__ = ["ACE_LIMIT_MW", "ace_series", "finite_series"]

ACE_LIMIT_MW = 1e6
"""Physical range of uncorrected ACE: |ace_mw| at most this (MW). A million MW is several
times the load of the largest interconnection, so any real ACE lies far inside it, and the
squares and sums the controllers and metrics take of it stay finite (docs/data-formats.md)."""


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
    array = _as_array(values, name, allow_empty)
    _refuse_non_finite(array, name)
    return array


def _as_array(values: object, name: str, allow_empty: bool) -> np.ndarray:
    """``values`` as a C-contiguous one-dimensional float64 array; its values unchecked."""
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name}: expected a series of numbers ({exc})") from None
    if array.ndim != 1:  # checked before ascontiguousarray, which makes a 0-d array 1-d
        raise DataError(f"{name}: expected a one-dimensional series, got shape {array.shape}")
    array = np.ascontiguousarray(array)
    if not allow_empty and array.size == 0:
        raise DataError(f"{name}: the series is empty")
    return array


def _refuse_non_finite(array: np.ndarray, name: str) -> None:
    """Raise the one-line error naming the first value of ``array`` that is not finite."""
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        k = int(bad[0])
        raise DataError(f"{name}: non-finite value at tick {k} ({float(array[k])!r}; "
                        f"{bad.size} in all)")


def ace_series(values: object, name: str, *, allow_empty: bool = True) -> np.ndarray:
    """:func:`finite_series` of uncorrected ACE (MW), each value within ±1e6 MW.

    The bound is :data:`ACE_LIMIT_MW`, the one the data readers apply too
    (docs/data-formats.md, "Range of ACE").

    Args:
        values: Anything ``numpy`` turns into an array.
        name: What the series is, for the message (e.g. ``a.npy: ACE``).
        allow_empty: Whether a series of length 0 is accepted.

    Returns:
        The series, as :func:`finite_series` returns it.

    Raises:
        DataError: Those of :func:`finite_series`, or ``NAME: value V at tick K outside
            ±1e6 MW, the physical range of uncorrected ACE``.

    """
    array = _as_array(values, name, allow_empty)
    if array.size == 0 or (-ACE_LIMIT_MW <= array.min() and array.max() <= ACE_LIMIT_MW):
        return array  # finite and in range (a NaN fails both comparisons): two passes, no masks
    _refuse_non_finite(array, name)
    out = np.flatnonzero(np.abs(array) > ACE_LIMIT_MW)
    if out.size:
        k = int(out[0])
        limit = f"{ACE_LIMIT_MW:g}".replace("e+0", "e")
        raise DataError(f"{name}: value {array[k]:g} at tick {k} outside ±{limit} MW, the "
                        "physical range of uncorrected ACE")
    return array
