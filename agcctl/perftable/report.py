"""The performance table as data, text, CSV, Markdown and JSON (paper Table I layout).

Improvements are ``100·(other − proposed)/other`` %: positive when the proposed controller
has the smaller index, the paper's "reduces … by x %".
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agcctl.atomic import write_text_atomic
from agcctl.lqr_design import controller_gain
from agcctl.metrics import invalid_reason
from agcctl.perftable.paper import paper_values
from agcctl.perftable.run import BUILTIN_COLUMNS, SizeResult, TableRun, designed_configs
from agcctl.training.train import code_version

__all__ = ["BASELINES", "INDICES", "MPC_NOTE", "REGRET_HEADING", "columns", "format_text",
           "has_regrets", "improvement_pct", "invalid_mpc", "regret_cells", "regret_columns",
           "regret_heads", "run_document", "size_label", "table_rows", "to_csv", "to_json",
           "to_markdown", "write_reports"]

INDICES = {"ace2_mean": ("ACE² ×10³ MW²", 1e-3), "e2_mean": ("e² MWh²", 1.0)}
"""The two indices of the table: key -> (heading, display scale)."""

BASELINES = ("lqr", "pjm")
"""Columns the proposed controller's improvement is reported against."""


def size_label(power_mw: float, duration_min: float) -> str:
    """Row label like the paper's: ``200MW/15min``."""
    return f"{power_mw:g}MW/{duration_min:g}min"


def improvement_pct(proposed: float, other: float) -> float:
    """``100·(other − proposed)/other``: positive when the proposed index is smaller."""
    return 100.0 * (other - proposed) / other


def _improvements(metrics: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    return {index: {other: improvement_pct(metrics["proposed"][index], metrics[other][index])
                    for other in BASELINES if other in metrics}
            for index in INDICES}


def table_rows(run: TableRun) -> list[dict[str, Any]]:
    """One JSON-ready row per size: metrics, improvements, w_e, tables, paper values.

    With the designed columns a row also holds what their design chose
    (:func:`_designed_entries`).
    """
    rows = []
    for size in run.sizes:
        cfg = size.cfg
        paper = paper_values(cfg.name)
        rows.append({
            "size": cfg.name,
            "label": size_label(cfg.bes.power_mw, cfg.bes.duration_min),
            "soc_weight": size.soc_weight,
            "window_ticks": cfg.training.window_ticks,
            "metrics": size.metrics,
            "improvement_pct": _improvements(size.metrics),
            "paper": paper,
            "paper_improvement_pct": None if paper is None else _improvements(paper),
            "f_soc": [float(v) for v in size.table.f_soc],
            "thin_bins": int(size.table.metadata.get("thin_bins", 0)),
            "tuning": None if size.tuning is None else size.tuning.to_dict(),
            **_designed_entries(size),
            **({"columns": {c.column: c.describe(cfg) for c in run.controllers}}
               if run.controllers else {}),
        })
    return rows


def _designed_entries(size: SizeResult) -> dict[str, Any]:
    """What the design for the 2-s loop chose for a size (empty without the designed columns).

    ``designed``: the (K^D_p, K^D_I, w_e) search with its choice; ``designed_f_soc``: the
    table trained at those gains; ``lqr_designed_gain``: the gain of the ``lqr_designed``
    column, the LQR designed on the 2-s loop.
    """
    if size.designed is None or size.designed_table is None:
        return {}
    lqr, _ = designed_configs(size.cfg, size.designed)
    return {"designed": size.designed.to_dict(),
            "designed_f_soc": [float(v) for v in size.designed_table.f_soc],
            "lqr_designed_gain": [float(v) for v in controller_gain(lqr)]}


def columns(rows: list[dict[str, Any]]) -> list[str]:
    """Table columns: the built-in ones, then the designed, added and extra ones, in order."""
    names = list(BUILTIN_COLUMNS)
    for row in rows:
        names += [c for c in row["metrics"] if c not in names]
    return names


def _cell(row: dict[str, Any], column: str, index: str) -> str:
    scale = INDICES[index][1]
    value = row["metrics"].get(column, {}).get(index)
    return "" if value is None else f"{value * scale:.1f}"


def _paper_cell(row: dict[str, Any], column: str, index: str) -> str:
    scale = INDICES[index][1]
    paper = row["paper"] or {}
    return f"{paper[column][index] * scale:.1f}" if column in paper else "–"


def format_text(rows: list[dict[str, Any]]) -> str:
    """The table for a terminal: ours with the paper's value in brackets, then improvements."""
    names = columns(rows)
    width = 15
    lines = []
    for index, (heading, _) in INDICES.items():
        lines.append(f"mean {heading} — this run [paper]")
        lines.append(f"{'BES':13s} {'w_e':>7s} " + " ".join(f"{n:>{width}s}" for n in names))
        for row in rows:
            cells = [f"{_cell(row, n, index)} [{_paper_cell(row, n, index)}]" for n in names]
            lines.append(f"{row['label']:13s} {row['soc_weight']:7g} "
                         + " ".join(f"{c:>{width}s}" for c in cells))
        lines.append("")
    lines.append("improvement of Proposed, % (positive = smaller index) — this run [paper]")
    heads = [f"{i.split('_')[0]} vs {o}" for i in INDICES for o in BASELINES]
    lines.append(f"{'BES':13s} " + " ".join(f"{h:>{width}s}" for h in heads))
    for row in rows:
        cells = []
        for index in INDICES:
            for other in BASELINES:
                ours = row["improvement_pct"][index][other]
                paper = row["paper_improvement_pct"]
                theirs = "–" if paper is None else f"{paper[index][other]:+.1f}"
                cells.append(f"{ours:+.1f} [{theirs}]")
        lines.append(f"{row['label']:13s} " + " ".join(f"{c:>{width}s}" for c in cells))
    if has_regrets(rows):
        heads, compared = regret_heads(rows), regret_columns(rows)
        widths = [13] + [max(len(h), 8) for h in heads[1:]]
        lines += ["", MPC_NOTE, REGRET_HEADING, _regret_line(heads, widths)]
        lines += [_regret_line(regret_cells(row, compared), widths) for row in rows]
    lines += invalid_mpc(rows)
    return "\n".join(lines) + "\n"


def _regret_line(cells: list[str], widths: list[int]) -> str:
    """One line of the regret table for a terminal: the label left, numbers right-aligned."""
    label, *numbers = cells
    return " ".join([f"{label:{widths[0]}s}"]
                    + [f"{c:>{w}s}" for c, w in zip(numbers, widths[1:], strict=True)])


MPC_NOTE = ("mpc: the MPC reference (a receding-horizon MPC with a perfect forecast) runs on "
            "the first ticks of the test split (column ticks below); its ACE² and e² are "
            "over those ticks. It replans every mpc.table_replan_ticks ticks; ±x % is the "
            "largest difference of its J from the every-tick re-solve measured on two pieces "
            "of the test split (mpc.error_days each). It is no proven bound: a causal "
            "controller can beat it where its model leaves something out (the generator "
            "deadband) or on a span short against its horizon.")
REGRET_HEADING = ("J = mean P_ace² + w_e·mean e² (10³ MW²) on the MPC's ticks, and regret "
                  "(J − J_mpc)/J_mpc, %")


def invalid_mpc(rows: list[dict[str, Any]]) -> list[str]:
    """``INVALID: <size>: <why>`` for each row whose MPC column is marked invalid.

    :func:`agcctl.metrics.fallback_validity` marks it (too many fallback moves).
    """
    out = []
    for row in rows:
        mpc = row["metrics"].get("mpc", {})
        reason = invalid_reason(mpc, int(mpc.get("ticks", 0)))
        if reason:
            out.append(f"INVALID: {row['label']}: the mpc column: {reason}")
    return out


def has_regrets(rows: list[dict[str, Any]]) -> bool:
    """Whether the rows carry the MPC column with regrets (``agcctl table --with-mpc``)."""
    return any("regret_proposed" in row["metrics"].get("mpc", {}) for row in rows)


def regret_columns(rows: list[dict[str, Any]]) -> list[str]:
    """The table columns with a regret in some row's MPC column, in table order."""
    return [c for c in columns(rows)
            if any(f"regret_{c}" in row["metrics"].get("mpc", {}) for row in rows)]


def regret_heads(rows: list[dict[str, Any]]) -> list[str]:
    """Headings of the regret table."""
    compared = regret_columns(rows)
    return (["BES", "ticks", "J mpc"] + [f"J {c}" for c in compared]
            + [f"regret {c}" for c in compared] + ["fallbacks"])


def regret_cells(row: dict[str, Any], compared: list[str]) -> list[str]:
    """One size's regret-table cells for the columns ``compared`` (empty where it has none).

    A row without the MPC column, or without one of the columns, has empty cells there.
    """
    mpc = row["metrics"].get("mpc", {})
    if "regret_proposed" not in mpc:
        return [row["label"]] + [""] * (3 + 2 * len(compared))
    fallbacks = mpc.get("fallback_plan_moves", 0.0) + mpc.get("fallback_pjm_moves", 0.0)

    def cell(key: str, text: Callable[[float], str]) -> str:
        return text(mpc[key]) if key in mpc else ""

    return ([row["label"], f"{mpc['ticks']:,.0f}", _mpc_objective(mpc)]
            + [cell(f"objective_{c}", lambda v: f"{v * 1e-3:.2f}") for c in compared]
            + [cell(f"regret_{c}", lambda v: f"{100 * v:+.1f}") for c in compared]
            + [f"{fallbacks:,.0f}" + (" INVALID" if not mpc.get("valid", 1.0) else "")])


def _mpc_objective(mpc: dict[str, float]) -> str:
    """J_mpc (10³ MW²) with its error bar, "J ±x %" (:mod:`agcctl.mpc.error_bar`)."""
    text = f"{mpc['objective'] * 1e-3:.2f}"
    if "error_bar" not in mpc:  # a table.json written before the error bar
        return text
    return f"{text} ±{100 * mpc['error_bar']:.3f}%"


def _flat_columns(rows: list[dict[str, Any]]) -> list[tuple[str, str, str]]:
    """(heading, source, key) of every CSV/Markdown column after the size and w_e."""
    out = []
    for index in INDICES:
        out += [(f"{index} {n}", "metrics", n) for n in columns(rows)]
        out += [(f"{index} {n} paper", "paper", n) for n in BUILTIN_COLUMNS]
        out += [(f"{index} improvement vs {o} %", "improvement_pct", o) for o in BASELINES]
    if has_regrets(rows):
        out += [(f"mpc {key}_{c}", "mpc", f"{key}_{c}") for key in ("objective", "regret")
                for c in regret_columns(rows)]
        out += [("mpc objective", "mpc", "objective"), ("mpc ticks", "mpc", "ticks"),
                ("mpc replan_ticks", "mpc", "replan_ticks"), ("mpc error_bar", "mpc", "error_bar"),
                ("mpc fallback_share", "mpc", "fallback_share"), ("mpc valid", "mpc", "valid")]
    return out


def _flat_value(row: dict[str, Any], index: str, source: str, key: str) -> float | None:
    if source == "improvement_pct":
        return row["improvement_pct"][index][key]
    if source == "mpc":
        return row["metrics"].get("mpc", {}).get(key)
    block = row[source] or {}
    return block.get(key, {}).get(index)


def to_csv(rows: list[dict[str, Any]]) -> str:
    """CSV with one row per size; indices in their own units (MW², MWh²), full precision."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    flat = _flat_columns(rows)
    writer.writerow(["size", "label", "soc_weight"] + [h for h, _, _ in flat])
    for row in rows:
        values = [_flat_value(row, h.split()[0], s, k) for h, s, k in flat]
        writer.writerow([row["size"], row["label"], repr(row["soc_weight"])]
                        + ["" if v is None else repr(float(v)) for v in values])
    return buffer.getvalue()


def to_markdown(rows: list[dict[str, Any]]) -> str:
    """Markdown in the layout of paper Table I, paper values in brackets, then improvements."""
    names = columns(rows)
    heads = [f"ACE² {n}" for n in names] + [f"e² {n}" for n in names]
    lines = ["| BES | w_e | " + " | ".join(heads) + " |",
             "|---|---:|" + "---:|" * len(heads)]
    for row in rows:
        cells = [f"{_cell(row, n, i)} [{_paper_cell(row, n, i)}]" for i in INDICES for n in names]
        lines.append(f"| {row['label']} | {row['soc_weight']:g} | " + " | ".join(cells) + " |")
    lines += ["", "ACE² in 10³ MW², e² in MWh²; [paper] = Ma & Xu, Table I.", "",
              "| BES | " + " | ".join(f"{i.split('_')[0]} vs {o} %" for i in INDICES
                                     for o in BASELINES) + " |",
              "|---|" + "---:|" * (len(INDICES) * len(BASELINES))]
    for row in rows:
        cells = []
        for index in INDICES:
            for other in BASELINES:
                paper = row["paper_improvement_pct"]
                theirs = "–" if paper is None else f"{paper[index][other]:+.1f}"
                cells.append(f"{row['improvement_pct'][index][other]:+.1f} [{theirs}]")
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    lines += ["", "Improvement = 100·(other − Proposed)/other: positive when Proposed is "
              "smaller."]
    if has_regrets(rows):
        heads, compared = regret_heads(rows), regret_columns(rows)
        lines += ["", MPC_NOTE, "", REGRET_HEADING + ":", "",
                  "| " + " | ".join(heads) + " |", "|---|" + "---:|" * (len(heads) - 1)]
        lines += ["| " + " | ".join(regret_cells(row, compared)) + " |" for row in rows]
    lines += [f"\n**{line}**" for line in invalid_mpc(rows)]
    return "\n".join(lines) + "\n"


def run_document(run: TableRun) -> dict[str, Any]:
    """The whole run as a JSON-ready document (what ``table.json`` holds)."""
    return {
        "profile": run.profile.name,
        "data": run.data_summary(),
        "code": code_version(),
        "rows": table_rows(run),
        "timing_s": {s.cfg.name: round(s.seconds, 3) for s in run.sizes},
        "cached": {s.cfg.name: s.cached for s in run.sizes},
    }


def to_json(document: dict[str, Any]) -> str:
    """JSON text with floats in full precision (``repr``), NaN as null."""
    return json.dumps(_finite(document), indent=1, allow_nan=False) + "\n"


def _finite(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def write_reports(document: dict[str, Any], out: Path) -> list[Path]:
    """Write ``table.csv``, ``table.md`` and ``table.json`` into ``out`` (each atomically)."""
    rows = document["rows"]
    paths = [out / "table.csv", out / "table.md", out / "table.json"]
    for path, text in zip(paths, (to_csv(rows), to_markdown(rows), to_json(document))):
        write_text_atomic(path, text)
    return paths
