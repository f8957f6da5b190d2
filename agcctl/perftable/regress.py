"""Comparison of a table run with a committed baseline (docs/regression.md).

The baseline holds, per size, the chosen w_e, the tuning grid's indices, every test metric
of every column, the f_SoC table, what the design for the 2-s loop chose (K^D_p, K^D_I, w_e
with its search, the table trained at those gains and the designed LQR gain), and the
fingerprints of the data they came from.
Numbers must agree within a relative tolerance, everything else exactly; the MPC column
(``agcctl regress --with-mpc``) within its own measured error bar (:func:`compare_mpc`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agcctl.data.eras import DEFAULT_ERA
from agcctl.errors import AgcctlError
from agcctl.resources import data_dir

__all__ = ["ATOL", "BASELINE_DIR", "BASELINE_KEYS", "DEFAULT_RTOL", "Drift", "OPTIONAL_ROW_KEYS",
           "MPC_EXACT", "MPC_SOLVER_COUNTERS", "ROW_KEYS", "SUMMARIZED_LIST", "baseline_document",
           "baseline_path", "check_baseline_mpc", "compare", "compare_mpc", "load_baseline",
           "without_mpc"]

DEFAULT_RTOL = 1e-9
"""Default relative tolerance on every number.

Chosen from ``benchmarks/bench_sensitivity.py`` (docs/regression.md, "Tolerance"): moving
every ACE sample by one ulp moves no number of the quick table by more than 5e-15 and the
other CPU path moves none at all, while a 1 % change of the generator deadband moves the
median test metric by 1.6e-6; 1e-9 is 2·10⁵ times the first and 10³ times below the last.
"""

ATOL = 1e-12
"""Absolute floor of the tolerance, for numbers at or near zero."""

BASELINE_DIR = data_dir() / "baseline"
"""The shipped ``data/baseline/`` (:mod:`agcctl.resources`)."""

ROW_KEYS = ("size", "label", "soc_weight", "window_ticks", "metrics", "f_soc", "thin_bins",
            "tuning")
"""Row entries the baseline keeps (the paper's values and derived percentages are not)."""

OPTIONAL_ROW_KEYS = ("designed", "designed_f_soc", "lqr_designed_gain", "columns")
"""Row entries the baseline keeps where the run has them, so that a baseline with them
drifts from a run without them: what the design for the 2-s loop chose (the (K^D_p, K^D_I,
w_e) search, the f_SoC table trained at its gains, the designed LQR gain;
:func:`agcctl.perftable.report.table_rows`), which ``agcctl regress`` always runs, and the
added columns' laws and configs (``agcctl table|regress --controller``)."""

BASELINE_KEYS = {"profile": (str, "a string, the profile"),
                 "data": (dict, "an object, the data of each split"),
                 "rows": (list, "a list, one row per size")}
"""Top-level keys of a baseline (:func:`baseline_document`), with their JSON type and meaning."""

MPC_EXACT = ("ticks", "replan_ticks", "valid", "error_ticks", "error_pieces")
"""Entries of the MPC column compared exactly (with the ``error_start_<i>`` of each piece)."""

MPC_SOLVER_COUNTERS = ("replans", "solves", "update_rejected", "time_limit")
"""Counters of the MPC column that say how the solver got there, not what it found: not
compared (with the ``status:<status>`` counts). Failures, fallbacks and validity are."""

SUMMARIZED_LIST = 10
"""Number lists longer than this are reported as one line (count, worst element)."""


def baseline_path(profile: str, era: str = DEFAULT_ERA) -> Path:
    """Default baseline file of a profile and era.

    ``data/baseline/table-<profile>.json`` for the default era (the ones that ship),
    ``table-<profile>-<era>.json`` for another.
    """
    return BASELINE_DIR / (f"table-{profile}.json" if era == DEFAULT_ERA
                           else f"table-{profile}-{era}.json")


def baseline_document(document: dict[str, Any]) -> dict[str, Any]:
    """The part of a run document (:func:`agcctl.perftable.report.run_document`) to compare."""
    return {
        "profile": document["profile"],
        "data": {split: {k: v for k, v in info.items()
                         if k in ("source", "ticks", "fingerprint", "start")}
                 for split, info in document["data"].items()},
        "rows": [{k: row[k] for k in ROW_KEYS + OPTIONAL_ROW_KEYS if k in row}
                 for row in document["rows"]],
    }


def _json_type(value: Any) -> str:
    """The JSON type of a parsed value, for messages."""
    names = {dict: "an object", list: "a list", str: "a string", bool: "true or false",
             type(None): "null"}
    return names.get(type(value), "a number")


def _refuse_constant(name: str) -> float:
    """``parse_constant`` of :func:`json.loads`: NaN and ±Infinity are not JSON."""
    raise ValueError(f"{name} is not valid JSON (a baseline holds finite numbers or null)")


def load_baseline(path: str | Path) -> dict[str, Any]:
    """Read a baseline file and check that it is one.

    A baseline is what :func:`baseline_document` gives: an object with the keys of
    :data:`BASELINE_KEYS`, each row an object with every key of :data:`ROW_KEYS` and a
    ``size`` (a string) of its own; valid JSON, so no ``NaN`` or ``Infinity``.

    Args:
        path: The baseline file.

    Returns:
        The baseline document.

    Raises:
        AgcctlError: If it is missing, not valid JSON or not a baseline; the message names
            the file and the field, and says how to make one when there is none.

    """
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"),
                              parse_constant=_refuse_constant)
    except FileNotFoundError:
        raise AgcctlError(f"{path}: no baseline file; create it with agcctl regress "
                          "--update-baseline") from None
    except (OSError, ValueError) as exc:  # json.JSONDecodeError, UnicodeDecodeError
        raise AgcctlError(f"{path}: cannot read baseline: {exc}") from None
    _check_baseline(document, path)
    return document


def _check_baseline(document: Any, path: Path) -> None:
    """Refuse a parsed document that is not a baseline (see :func:`load_baseline`)."""
    if not isinstance(document, dict):
        raise AgcctlError(f"{path}: baseline is {_json_type(document)}, expected an object "
                          f"with the keys {', '.join(BASELINE_KEYS)} (agcctl regress "
                          "--update-baseline writes one)")
    for key, (kind, expected) in BASELINE_KEYS.items():
        if key not in document:
            raise AgcctlError(f"{path}: baseline field {key} is missing (expected {expected})")
        if not isinstance(document[key], kind):
            raise AgcctlError(f"{path}: baseline field {key} is {_json_type(document[key])}, "
                              f"expected {expected}")
    sizes: dict[str, int] = {}
    for i, row in enumerate(document["rows"]):
        if not isinstance(row, dict):
            raise AgcctlError(f"{path}: baseline field rows[{i}] is {_json_type(row)}, "
                              "expected an object, the row of one size")
        missing = [key for key in ROW_KEYS if key not in row]
        if missing:
            raise AgcctlError(f"{path}: baseline field rows[{i}].{missing[0]} is missing "
                              f"(expected the keys {', '.join(ROW_KEYS)})")
        size = row["size"]
        if not isinstance(size, str):
            raise AgcctlError(f"{path}: baseline field rows[{i}].size is {_json_type(size)}, "
                              "expected a string, the config name")
        if size in sizes:
            raise AgcctlError(f"{path}: baseline field rows[{i}].size = {size!r}: the size of "
                              f"rows[{sizes[size]}] too, expected one row per size")
        sizes[size] = i


@dataclass(frozen=True)
class Drift:
    """One difference between baseline and current run."""

    where: str
    baseline: Any
    current: Any
    note: str = ""

    def __str__(self) -> str:
        return f"{self.where}: baseline {self.baseline!r} -> now {self.current!r}" + (
            f" ({self.note})" if self.note else "")


def _relative(a: float, b: float) -> float:
    return abs(a - b) / max(abs(a), abs(b), ATOL)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _same_number(a: float, b: float, rtol: float) -> bool:
    return a == b or abs(a - b) <= ATOL or _relative(a, b) <= rtol


def compare(baseline: Any, current: Any, rtol: float = DEFAULT_RTOL,
            where: str = "") -> list[Drift]:
    """All differences between two documents: numbers beyond ``rtol``, anything else unequal.

    Rows are matched by their ``size``; long number lists give one summary line.
    """
    if isinstance(baseline, dict) and isinstance(current, dict):
        drifts = []
        for key in list(baseline) + [k for k in current if k not in baseline]:
            here = f"{where}.{key}" if where else str(key)
            if key not in current:
                drifts.append(Drift(here, "present", "missing"))
            elif key not in baseline:
                drifts.append(Drift(here, "missing", "present"))
            elif key == "rows":
                drifts += _compare_rows(baseline[key], current[key], rtol, here)
            elif key == "mpc" and where.endswith(".metrics"):
                drifts += compare_mpc(baseline[key], current[key], rtol, here)
            else:
                drifts += compare(baseline[key], current[key], rtol, here)
        return drifts
    if isinstance(baseline, list) and isinstance(current, list):
        if len(baseline) != len(current):
            return [Drift(where, f"{len(baseline)} entries", f"{len(current)} entries")]
        if len(baseline) > SUMMARIZED_LIST and all(map(_is_number, baseline + current)):
            return _compare_number_list(baseline, current, rtol, where)
        drifts = []
        for i, (a, b) in enumerate(zip(baseline, current)):
            drifts += compare(a, b, rtol, f"{where}[{i}]")
        return drifts
    if _is_number(baseline) and _is_number(current):
        if _same_number(float(baseline), float(current), rtol):
            return []
        return [Drift(where, baseline, current,
                      f"relative change {_relative(float(baseline), float(current)):.2e}")]
    if baseline is None and current is None:
        return []
    both_nan = all(_is_number(v) and math.isnan(v) for v in (baseline, current))
    return [] if baseline == current or both_nan else [Drift(where, baseline, current)]


def _compare_rows(baseline: list, current: list, rtol: float, where: str) -> list[Drift]:
    old = {row["size"]: row for row in baseline}
    new = {row["size"]: row for row in current}
    drifts = [Drift(f"{where}[{s}]", "present", "missing") for s in old if s not in new]
    drifts += [Drift(f"{where}[{s}]", "missing", "present") for s in new if s not in old]
    for size in (s for s in old if s in new):
        drifts += compare(old[size], new[size], rtol, f"{where}[{size}]")
    return drifts


def _compare_number_list(baseline: list, current: list, rtol: float,
                         where: str) -> list[Drift]:
    bad = [i for i, (a, b) in enumerate(zip(baseline, current))
           if not _same_number(float(a), float(b), rtol)]
    if not bad:
        return []
    worst = max(bad, key=lambda i: _relative(float(baseline[i]), float(current[i])))
    return [Drift(f"{where}[{worst}]", baseline[worst], current[worst],
                  f"{len(bad)} of {len(baseline)} entries differ; worst relative change "
                  f"{_relative(float(baseline[worst]), float(current[worst])):.2e}")]


def compare_mpc(baseline: Any, current: Any, rtol: float, where: str) -> list[Drift]:
    """Differences of a row's MPC column, within the error bar the baseline states.

    The column's J is the reference only to within its error bar (the measured difference
    of its replan interval from the every-tick re-solve; a solver setting or version moves
    it as much, docs/regression.md): J, ACE², e² and each causal controller's J agree within
    that relative tolerance e (at least ``rtol``); a regret r = J_c/J_mpc − 1 within an
    absolute e·(1 + |r|), the error bar's own figures within an absolute e. The entries of
    :data:`MPC_EXACT` agree exactly; :data:`MPC_SOLVER_COUNTERS` are not compared; every
    other entry (failures, fallbacks, the fallback share) as in :func:`compare`.
    """
    if not (isinstance(baseline, dict) and isinstance(current, dict)):
        return compare(baseline, current, rtol, where)
    bar = baseline.get("error_bar", 0.0)
    bar = max(rtol, float(bar)) if _is_number(bar) else rtol
    drifts = []
    for key in list(baseline) + [k for k in current if k not in baseline]:
        here = f"{where}.{key}"
        if key in MPC_SOLVER_COUNTERS or key.startswith("status:"):
            continue
        if key not in current or key not in baseline:
            drifts.append(Drift(here, "present" if key in baseline else "missing",
                                "missing" if key in baseline else "present"))
            continue
        old, new = baseline[key], current[key]
        if not (_is_number(old) and _is_number(new)):
            drifts += compare(old, new, rtol, here)
        elif key in MPC_EXACT or key.startswith("error_start_"):
            drifts += [] if old == new else [Drift(here, old, new)]
        elif key in ("objective", "ace2_mean", "e2_mean") or key.startswith("objective_"):
            drifts += compare(old, new, bar, here)
        elif key.startswith("regret_") or key == "error_bar" or key.startswith("error_diff_"):
            allowed = bar * (1 + abs(old)) if key.startswith("regret_") else bar
            if abs(new - old) > allowed:
                drifts.append(Drift(here, old, new, f"change {new - old:+.2e} beyond the "
                                    f"error bar's {allowed:.2e}"))
        else:
            drifts += compare(old, new, rtol, here)
    return drifts


def without_mpc(document: dict[str, Any]) -> dict[str, Any]:
    """A baseline document less its rows' MPC columns (what a run without the MPC checks)."""
    rows = [{**row, "metrics": {k: v for k, v in row["metrics"].items() if k != "mpc"}}
            if isinstance(row.get("metrics"), dict) else row for row in document["rows"]]
    return {**document, "rows": rows}


def check_baseline_mpc(document: dict[str, Any], path: Path) -> None:
    """Refuse, before the work, a baseline without the MPC column that ``--with-mpc`` checks.

    Raises:
        AgcctlError: Naming the file and the first row without one.
    """
    for i, row in enumerate(document["rows"]):
        metrics = row.get("metrics")
        if not (isinstance(metrics, dict) and isinstance(metrics.get("mpc"), dict)):
            raise AgcctlError(f"{path}: baseline field rows[{i}].metrics.mpc is missing: the "
                              "baseline has no MPC column to compare --with-mpc against "
                              "(write one with agcctl regress --with-mpc --update-baseline)")
