"""The numbers of docs/ that report what ships are checked against the shipped files here.

What is checked, each against values computed at test time (the rule is in
docs/modules.md, "Numbers in the docs"):

- A table with an HTML comment right above it:

  - ``<!-- doc-numbers: performance FILE -->``: a performance table of the baseline FILE
    (``data/baseline/table-full.json`` or ``…-2016.json``). Its ``BES`` cell names the row
    (the baseline's label); ``ACE² NAME`` is ``metrics[NAME].ace2_mean`` in 10³ MW², ``e²
    NAME`` ``metrics[NAME].e2_mean`` in MWh² (NAME: PJM, LQR, LQR designed, proposed,
    proposed designed); ``w_e`` and ``w_e paper`` are the row's ``soc_weight``, ``w_e
    designed`` the ``soc_weight`` of the designed table that ships for the size
    (``data/fsoc/<size>-designed.npz``).
  - ``<!-- doc-numbers: loops -->``: a loop table (``agcctl analyze`` of each size, controller
    and gain set, computed with :mod:`agcctl.analysis` and the shipped f_SoC tables, as
    ``agcctl analyze`` does); a ``gains`` cell ``paper (KP, KI)`` or ``designed (KP, KI)`` must
    name the config's gains or the designed gains that ship.
  - ``<!-- doc-numbers: study benchmarks/study_fast_pole.py -->``: the table that script
    prints, row by row, from its own function.

- A fenced block with ``<!-- doc-numbers: report `agcctl ARGS` -->`` above it: the block is
  the first lines of what that command prints (a ``real_data`` test: the calibration
  reports read the real PJM files).
- The numbers of the sentences in :data:`CLAIMS`: each is a page, a passage with ``{}``
  where the numbers are, and a function that computes them from the shipped files.

Rounding: a number on the page must be the computed one rounded to the digits the page
shows (within half a unit of its last digit, and 0.01 % of that unit for a value on a
rounding boundary); a page that shows fewer digits is checked at those.

Every table in docs/ with the header of a performance table (``| BES | w_e``), of a loop
table (``| BES | controller | gains | ρ``) or of an MPC column (``| BES | ticks | J mpc``)
must carry one of the markers, or
``<!-- doc-numbers: not-shipped — REASON -->`` (a table of a study that does not ship,
measured once and labelled so on its page).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))

_MARKER = re.compile(r"^<!--\s*doc-numbers:\s*(?P<kind>[a-z-]+)\s*(?P<arg>.*?)\s*-->\s*$")
_REPORT = re.compile(r"^<!--\s*doc-numbers:\s*report\s*`agcctl (?P<args>[^`]+)`\s*-->\s*$")
_NUMBER = r"([−+-]?\d[\d,]*(?:\.\d+)?)"
_TABLE_HEADERS = (re.compile(r"^\|\s*BES\s*\|\s*w_e"),
                  re.compile(r"^\|\s*BES\s*\|\s*ticks\s*\|\s*J mpc"),
                  re.compile(r"^\|\s*BES\s*\|\s*controller\s*\|\s*gains\s*\|\s*ρ"))
COLUMN_KEYS = {"PJM": "pjm", "LQR": "lqr", "LQR designed": "lqr_designed",
               "proposed": "proposed", "proposed designed": "proposed_designed"}
"""Table column names and the baseline's metric keys."""


# --- reading pages ---------------------------------------------------------------------


@dataclass(frozen=True)
class Table:
    """One Markdown table of a page, with the marker above it ('' where none)."""

    page: str
    line: int
    marker: str
    arg: str
    header: list[str]
    rows: list[list[str]]


def _cells(line: str) -> list[str]:
    return [cell.strip().replace("\\|", "|") for cell in
            re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def tables(path: Path) -> list[Table]:
    """The tables of a page."""
    lines = path.read_text(encoding="utf-8").splitlines()
    found, i = [], 0
    while i < len(lines):
        if lines[i].startswith("|") and i + 1 < len(lines) and set(lines[i + 1]) <= set("|-: "):
            j = i + 2
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            above = _MARKER.match(lines[i - 1]) if i else None
            found.append(Table(path.relative_to(ROOT).as_posix(), i + 1,
                               above["kind"] if above else "", above["arg"] if above else "",
                               _cells(lines[i]), [_cells(r) for r in lines[i + 2:j]]))
            i = j
        else:
            i += 1
    return found


def number(text: str) -> float | None:
    """The number a cell or passage shows (``−`` is a minus, ``,`` groups digits)."""
    text = text.replace("−", "-").replace(",", "").replace("%", "").strip()
    try:
        return float(text)
    except ValueError:
        return None


def digits(text: str) -> int:
    """Decimals shown in a number's text."""
    text = text.replace(",", "").replace("%", "").strip()
    return len(text.split(".")[1]) if "." in text else 0


def agrees(shown: str, value: float | None) -> bool:
    """Whether ``shown`` is ``value`` to its digits, within one unit of the last digit."""
    if value is None:
        return shown in ("—", "")
    got = number(shown)
    return got is not None and abs(got - value) <= 0.5001 * 10.0 ** -digits(shown)


# --- the shipped numbers ---------------------------------------------------------------


@functools.cache
def baseline(name: str) -> dict:
    return json.loads((ROOT / name).read_text(encoding="utf-8"))


def rows(era: str) -> dict[str, dict]:
    """The full-profile baseline's rows of an era ('2020' or '2016') by label."""
    name = "data/baseline/table-full.json" if era == "2020" else \
        "data/baseline/table-full-2016.json"
    return {row["label"]: row for row in baseline(name)["rows"]}


def ace2(era: str, label: str, column: str) -> float:
    return rows(era)[label]["metrics"][column]["ace2_mean"] / 1e3


def e2(era: str, label: str, column: str) -> float:
    return rows(era)[label]["metrics"][column]["e2_mean"]


@functools.cache
def designed_table(size: str):
    from agcctl.fsoc_file import read_table_file
    return read_table_file(ROOT / "data" / "fsoc" / f"{size}-designed.npz")


def size_of(label: str) -> str:
    """The size name of a label such as ``200MW/15min`` or ``200 MW/15 min``."""
    from agcctl.config import SIZE_NAMES
    match = re.fullmatch(r"(\d+) ?MW/(\d+) ?min", label)
    assert match, f"{label!r}: expected a size such as 200 MW/15 min"
    name = f"size-{match[1]}mw-{match[2]}min"
    assert name in SIZE_NAMES, f"{label!r}: no size {name}"
    return name


LOOP_ROWS = {("PJM", ""): ("pjm", "paper"), ("LQR", "paper K"): ("lqr", "paper"),
             ("LQR", "designed (loop)"): ("lqr", "loop"),
             ("proposed", "paper"): ("lookup", "paper"),
             ("proposed", "designed"): ("lookup", "designed")}
"""A loop table's (controller, gains) cells and the controller and gains they stand for."""


@functools.cache
def loop(size: str, controller: str, gains: str) -> tuple[dict, tuple[float, ...]]:
    """``agcctl analyze``'s report of a size, controller and gain set, and the law's gains.

    ``gains``: ``paper``, ``designed`` (lookup) or ``loop`` (LQR, ``lqr.gain_source``).
    """
    from agcctl.analysis import linearize, loop_report
    from agcctl.cli.options import command_line_controller
    from agcctl.config import load_config
    from agcctl.model.loop import Plant

    cfg = load_config(size)
    if gains == "loop":
        cfg, gains = dataclasses.replace(cfg, lqr=dataclasses.replace(
            cfg.lqr, gain_source="loop")), "paper"
    choice = command_line_controller(cfg, controller, None, gains)
    report = loop_report(linearize(choice.build(), Plant.from_config(choice.cfg), 0.5))
    return report, (choice.cfg.lookup.kp, choice.cfg.lookup.ki_per_min)


def sizes(prefix: str = "") -> list[str]:
    from agcctl.config import SIZE_NAMES
    return [s for s in SIZE_NAMES if s.startswith(prefix)]


def fast(size: str, gains: str) -> float:
    return loop(size, "lookup", gains)[0]["fast_radius"]


def gm(size: str, controller: str, gains: str) -> float:
    return loop(size, controller, gains)[0]["gain_margin_db"]


def pm(size: str, controller: str, gains: str) -> float:
    return loop(size, controller, gains)[0]["phase_margin_deg"]


def span(values) -> tuple[float, float]:
    values = list(values)
    return min(values), max(values)


def pct(a: float, b: float) -> float:
    """How far a is above b, in %."""
    return 100.0 * (a / b - 1.0)


def half_soc_fsoc(table: np.ndarray) -> float:
    """f_SoC at half SoC: the bin ``agcctl.analysis`` reads (bin n holds S/E in [n/N, (n+1)/N))."""
    return float(table[len(table) // 2])


def shipped_fsoc(size: str) -> np.ndarray:
    from agcctl.fsoc_file import read_table_file
    return read_table_file(ROOT / "data" / "fsoc" / f"{size}.npz").f_soc


L200 = ("200MW/15min", "200MW/20min", "200MW/30min", "200MW/60min")
L15 = ("200MW/15min", "300MW/15min", "400MW/15min")
LABELS = (*L200, "300MW/15min", "400MW/15min")


def _constant_pole() -> float:
    from agcctl.analysis import linearize
    from agcctl.config import load_config
    from agcctl.controllers import build_controller
    from agcctl.model.loop import Plant
    cfg = load_config("size-200mw-15min")
    poles = np.linalg.eigvals(linearize(build_controller(cfg, "lookup"), Plant.from_config(cfg)).a)
    return float(np.min(poles.real))


@dataclass(frozen=True)
class Claim:
    """A passage of a page and the numbers in it (whitespace is normalized)."""

    page: str
    passage: str
    values: Callable[[], list[float]]


def _flat(*parts) -> list[float]:
    out = []
    for part in parts:
        out.extend(part if isinstance(part, (tuple, list)) else [part])
    return out


CLAIMS = [
    # fidelity.md: the paper's gains on the default tables
    Claim("docs/fidelity.md", "unstable linear loop at 200 MW**: ρ_fast {}–{} and a gain margin "
          "of {} to {} dB at the four 200 MW sizes, {} ({} dB) at 300 MW and {} ({} dB) at 400 MW",
          lambda: _flat(span(fast(s, "paper") for s in sizes("size-200mw")),
                        max(gm(s, "lookup", "paper") for s in sizes("size-200mw")),
                        min(gm(s, "lookup", "paper") for s in sizes("size-200mw")),
                        fast("size-300mw-15min", "paper"),
                        gm("size-300mw-15min", "lookup", "paper"),
                        fast("size-400mw-15min", "paper"),
                        gm("size-400mw-15min", "lookup", "paper"))),
    Claim("docs/fidelity.md", "(at half SoC {}–{} MW/MWh at 200 MW, {} at 300 MW, {} at 400 MW; "
          "{}–{} at 200 MW in the 2016 ones): with the constant {} MW/MWh of "
          "`lookup.constant_gain` the pole is at {}",
          lambda: _flat(span(half_soc_fsoc(shipped_fsoc(s)) for s in sizes("size-200mw")),
                        half_soc_fsoc(shipped_fsoc("size-300mw-15min")),
                        half_soc_fsoc(shipped_fsoc("size-400mw-15min")),
                        span(half_soc_fsoc(np.asarray(rows("2016")[lab]["f_soc"])) for lab in L200),
                        _constant_gain(), _constant_pole())),
    Claim("docs/fidelity.md", "(the paper-gain column's ACE² falls with the storage, {} → {} → "
          "{}, and the designed gains, whose loop is stable, give the same {} at 200 MW)",
          lambda: _flat([ace2("2020", lab, "proposed") for lab in L15],
                        ace2("2020", "200MW/15min", "proposed_designed"))),
    Claim("docs/fidelity.md", "ACE² {} → {} → {} from 200 to 400 MW / 15 min (falling with the "
          "storage), below PJM by {}–{} % and below the paper-K LQR by {}–{} % at every size, "
          "with e² {}–{}× smaller than with the paper's gains ({}–{} against {}–{} MWh²)",
          lambda: _flat([ace2("2020", lab, "proposed_designed") for lab in L15],
                        span(-pct(ace2("2020", lab, "proposed_designed"), ace2("2020", lab, "pjm"))
                             for lab in LABELS),
                        span(-pct(ace2("2020", lab, "proposed_designed"), ace2("2020", lab, "lqr"))
                             for lab in LABELS),
                        span(e2("2020", lab, "proposed") / e2("2020", lab, "proposed_designed")
                             for lab in LABELS),
                        span(e2("2020", lab, "proposed_designed") for lab in LABELS),
                        span(e2("2020", lab, "proposed") for lab in LABELS))),
    Claim("docs/fidelity.md", "(above it by {}–{} %)",
          lambda: _flat(span(pct(ace2("2020", lab, "proposed_designed"),
                                 ace2("2020", lab, "lqr_designed")) for lab in LABELS))),
    Claim("docs/fidelity.md", "pays for its ACE² with e² {}–{}× larger ({}–{} MWh² against {}–{})",
          lambda: _flat(span(e2("2020", lab, "lqr_designed") / e2("2020", lab, "proposed_designed")
                             for lab in LABELS),
                        span(e2("2020", lab, "lqr_designed") for lab in LABELS),
                        span(e2("2020", lab, "proposed_designed") for lab in LABELS))),
    Claim("docs/fidelity.md", "**K^D_p = {}, K^D_I = {}/min**, with w_e {} at every size",
          lambda: _designed_everywhere()),
    Claim("docs/fidelity.md", "({}–{} against {}–{}, within {} %) with a stable loop and {}–{} % "
          "less e²; at 300 MW the paper's gains are {} % better on ACE², at 400 MW the designed "
          "ones {} %. The paper-gain column's ACE² falls with the storage ({} → {} → {})",
          lambda: _flat(span(ace2("2020", lab, "proposed_designed") for lab in L200),
                        span(ace2("2020", lab, "proposed") for lab in L200),
                        max(abs(pct(ace2("2020", lab, "proposed_designed"),
                                    ace2("2020", lab, "proposed"))) for lab in L200),
                        span(-pct(e2("2020", lab, "proposed_designed"), e2("2020", lab, "proposed"))
                             for lab in L200),
                        pct(ace2("2020", "300MW/15min", "proposed_designed"),
                            ace2("2020", "300MW/15min", "proposed")),
                        -pct(ace2("2020", "400MW/15min", "proposed_designed"),
                             ace2("2020", "400MW/15min", "proposed")),
                        [ace2("2020", lab, "proposed") for lab in L15])),
    Claim("docs/fidelity.md", "ρ_fast {}–{} and a negative gain margin ({} to {} dB)",
          lambda: _flat(span(fast(s, "paper") for s in sizes("size-200mw")),
                        max(gm(s, "lookup", "paper") for s in sizes("size-200mw")),
                        min(gm(s, "lookup", "paper") for s in sizes("size-200mw")))),
    Claim("docs/fidelity.md", "(ρ_fast {} and {}, {} and {} dB)",
          lambda: [fast("size-300mw-15min", "paper"), fast("size-400mw-15min", "paper"),
                   gm("size-300mw-15min", "lookup", "paper"),
                   gm("size-400mw-15min", "lookup", "paper")]),
    Claim("docs/fidelity.md", "The designed gains have {}–{} dB, {}–{}° and ρ_fast {}–{}",
          lambda: _flat(span(gm(s, "lookup", "designed") for s in sizes()),
                        span(pm(s, "lookup", "designed") for s in sizes()),
                        span(fast(s, "designed") for s in sizes()))),
    Claim("docs/fidelity.md", "The designed LQR moves its fast pole from {} to ≈ {} and has "
          "{}–{} dB",
          lambda: _flat(-loop("size-200mw-15min", "lqr", "paper")[0]["fast_radius"],
                        max(loop(s, "lqr", "loop")[0]["fast_radius"] for s in sizes()),
                        span(gm(s, "lqr", "loop") for s in sizes()))),
    # training.md
    Claim("docs/training.md", "(ρ_fast = {}–{} for the six sizes with the trained f_SoC that ships",
          lambda: _flat(span(fast(s, "paper") for s in sizes()))),
    # regression.md: the ranking between the eras
    Claim("docs/regression.md", "(by {}–{} % at 200 MW, {} % at 300 MW and {} % at 400 MW / 15 "
          "min; paper: 1.0–10.7 %), and its ACE² falls as the storage grows ({} → {} → {})",
          lambda: _flat(span(-pct(ace2("2020", lab, "proposed"), ace2("2020", lab, "lqr"))
                             for lab in L200),
                        [-pct(ace2("2020", lab, "proposed"), ace2("2020", lab, "lqr"))
                         for lab in ("300MW/15min", "400MW/15min")],
                        [ace2("2020", lab, "proposed") for lab in L15])),
    Claim("docs/regression.md", "is ahead only at 200 MW ({}–{} %) and behind at 300 and 400 MW "
          "(by {} % and {} %), its ACE² rising with the size ({} → {} → {})",
          lambda: _flat(span(-pct(ace2("2016", lab, "proposed"), ace2("2016", lab, "lqr"))
                             for lab in L200),
                        [pct(ace2("2016", lab, "proposed"), ace2("2016", lab, "lqr"))
                         for lab in ("300MW/15min", "400MW/15min")],
                        [ace2("2016", lab, "proposed") for lab in L15])),
    Claim("docs/regression.md", "except 400 MW / 15 min in 2016 ({} %): by {}–{} % in 2020, "
          "{}–{} % in 2016",
          lambda: _flat(-pct(ace2("2016", "400MW/15min", "proposed"),
                             ace2("2016", "400MW/15min", "pjm")),
                        span(-pct(ace2("2020", lab, "proposed"), ace2("2020", lab, "pjm"))
                             for lab in LABELS),
                        span(-pct(ace2("2016", lab, "proposed"), ace2("2016", lab, "pjm"))
                             for lab in LABELS if lab != "400MW/15min"))),
    Claim("docs/regression.md", "second ({}–{} % above it); in 2020 the proposed controller with "
          "either gains is {}–{} % above it, and the designed gains help ACE² only at 400 MW / "
          "15 min ({} against {}; {}–{} % worse elsewhere)",
          lambda: _flat(span(pct(ace2("2016", lab, "proposed_designed"),
                                 ace2("2016", lab, "lqr_designed")) for lab in LABELS),
                        span(pct(ace2("2020", lab, col), ace2("2020", lab, "lqr_designed"))
                             for lab in LABELS for col in ("proposed", "proposed_designed")),
                        ace2("2020", "400MW/15min", "proposed_designed"),
                        ace2("2020", "400MW/15min", "proposed"),
                        span(pct(ace2("2020", lab, "proposed_designed"),
                                 ace2("2020", lab, "proposed")) for lab in LABELS[:-1]))),
    Claim("docs/regression.md", "({}–{} MWh² in 2016, {}–{} in 2020); PJM's is the largest and "
          "grows with the energy (2020: {} → {} MWh² from 15 to 60 min)",
          lambda: _flat(span(e2("2016", lab, "lqr") for lab in LABELS),
                        span(e2("2020", lab, "lqr") for lab in LABELS),
                        e2("2020", "200MW/15min", "pjm"), e2("2020", "200MW/60min", "pjm"))),
]
"""The number-bearing sentences of docs/ that are checked (see the module docstring)."""


def _constant_gain() -> float:
    from agcctl.config import load_config
    return load_config("size-200mw-15min").lookup.constant_gain


def _designed_everywhere() -> list[float]:
    """K^D_p, K^D_I and w_e of the designed tables, the same for every size (or fails)."""
    found = set()
    for size in sizes():
        stored = designed_table(size)
        trained = stored.metadata["compatibility"]
        found.add((trained["lookup.kp"], trained["lookup.ki_per_min"],
                   stored.metadata["soc_weight"]))
    assert len(found) == 1, f"the designed gains and w_e differ between the sizes: {found}"
    return list(found.pop())


def _passage_regex(passage: str) -> re.Pattern:
    parts = [re.escape(re.sub(r"\s+", " ", part)) for part in passage.split("{}")]
    return re.compile(_NUMBER.join(parts))


def _page_text(page: str) -> str:
    return " ".join((ROOT / page).read_text(encoding="utf-8").split())


# --- the tests ---------------------------------------------------------------------------


@pytest.mark.parametrize("claim", CLAIMS, ids=[f"{c.page}:{c.passage[:40]}" for c in CLAIMS])
def test_claim(claim: Claim):
    match = _passage_regex(claim.passage).search(_page_text(claim.page))
    assert match, (f"{claim.page}: the passage {claim.passage!r} is not on the page (changed "
                   "wording: change CLAIMS in tests/test_doc_numbers.py with it)")
    values = claim.values()
    shown = match.groups()
    assert len(values) == len(shown), f"{claim.passage}: {len(shown)} shown, {len(values)} computed"
    wrong = [f"{s} (computed {v:.6g})" for s, v in zip(shown, values) if not agrees(s, v)]
    assert not wrong, f"{claim.page}: {claim.passage!r}: stale numbers: {', '.join(wrong)}"


MARKED = [t for path in DOCS for t in tables(path) if t.marker]


def test_the_number_tables_are_marked():
    unmarked = [f"{t.page}:{t.line}" for path in DOCS for t in tables(path)
                if not t.marker and any(h.match("| " + " | ".join(t.header))
                                        for h in _TABLE_HEADERS)]
    assert not unmarked, ("tables of shipped numbers without a doc-numbers marker (see "
                          f"tests/test_doc_numbers.py): {unmarked}")
    kinds = {t.marker for t in MARKED}
    assert {"performance", "loops", "study"} <= kinds, kinds
    bad = [f"{t.page}:{t.line - 1}: {t.marker}" for t in MARKED
           if t.marker not in ("performance", "loops", "study", "not-shipped")
           or (t.marker == "not-shipped" and len(t.arg.lstrip("— ")) < 10)]
    assert not bad, f"unknown doc-numbers markers, or not-shipped without a reason: {bad}"


def _check_rows(table: Table, expected: Callable[[list[str]], list[float | None | str]]):
    problems = []
    for row in table.rows:
        want = expected(row)
        for head, shown, value in zip(table.header, row, want):
            if isinstance(value, str):
                ok = shown == value
            else:
                ok = agrees(shown, value)
            if not ok:
                problems.append(f"{row[0]} {' '.join(row[1:3]) if table.marker == 'loops' else ''}"
                                f" · {head}: page {shown!r}, shipped {value!r}")
    assert not problems, f"{table.page}:{table.line}: stale numbers:\n" + "\n".join(problems)


def _performance_row(table: Table, row: list[str]) -> list[float | str]:
    document = baseline(table.arg)
    by_label = {r["label"]: r for r in document["rows"]}
    assert row[0] in by_label, f"{table.page}:{table.line}: {row[0]!r} is not a row of {table.arg}"
    entry = by_label[row[0]]
    out: list[float | str] = []
    for head in table.header:
        if head == "BES":
            out.append(row[0])
        elif head in ("w_e", "w_e paper"):
            out.append(entry["soc_weight"])
        elif head == "w_e designed":
            out.append(designed_table(entry["size"]).metadata["soc_weight"])
        elif head.startswith(("ACE² ", "e² ")):
            index, name = head.split(" ", 1)
            metric = entry["metrics"][COLUMN_KEYS[name]]
            out.append(metric["ace2_mean"] / 1e3 if index == "ACE²" else metric["e2_mean"])
        else:
            pytest.fail(f"{table.page}:{table.line}: unknown column {head!r}")
    return out


def _loop_row(table: Table, row: list[str]) -> list[float | None | str]:
    cells = dict(zip(table.header, row))
    gains = re.sub(r"\s*\(.*\)$", "", cells["gains"]) if cells["controller"] == "proposed" \
        else cells["gains"]
    key = (cells["controller"], gains)
    assert key in LOOP_ROWS, f"{table.page}:{table.line}: unknown controller and gains {key}"
    report, (kp, ki) = loop(size_of(cells["BES"]), *LOOP_ROWS[key])
    out: list[float | None | str] = []
    for head in table.header:
        if head == "gains" and cells["controller"] == "proposed":
            out.append(f"{gains} ({kp:g}, {ki:g})")
        elif head in ("BES", "controller", "gains"):
            out.append(cells[head])
        else:
            out.append({"ρ": report["spectral_radius"], "ρ_fast": report["fast_radius"],
                        "gain margin dB": report["gain_margin_db"],
                        "phase margin °": report["phase_margin_deg"]}[head])
    return out


def _study_row(table: Table, row: list[str]) -> list[float | str]:
    printed = _cells(_script(table.arg).row(size_of(row[0]), row[1], _test_ace()))
    return [c if number(c) is None else number(c) for c in printed]


@functools.cache
def _script(path: str):
    """A benchmark script of the clone, imported as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(Path(path).stem, ROOT / path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@functools.cache
def _test_ace() -> np.ndarray:
    from agcctl.data.ace import load_ace
    return load_ace(None, "test").values


@pytest.mark.parametrize("table", [t for t in MARKED if t.marker != "not-shipped"],
                         ids=[f"{t.page}:{t.line}" for t in MARKED if t.marker != "not-shipped"])
def test_table(table: Table):
    expected = {"performance": _performance_row, "loops": _loop_row,
                "study": _study_row}[table.marker]
    _check_rows(table, lambda row: expected(table, row))


def reports() -> list[tuple[str, int, str, str]]:
    """``(page, line, agcctl arguments, the block's text)`` of every report marker."""
    found = []
    for path in DOCS:
        lines = path.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines[:-1]):
            marker = _REPORT.match(line)
            if marker:
                assert lines[i + 1].startswith("```"), f"{path}:{i + 1}: report above no block"
                end = next(j for j in range(i + 2, len(lines)) if lines[j].startswith("```"))
                found.append((path.relative_to(ROOT).as_posix(), i + 1, marker["args"],
                              "\n".join(lines[i + 2:end])))
    return found


@pytest.mark.real_data
@pytest.mark.parametrize("page,line,args,shown", reports(),
                         ids=[f"{r[0]}:{r[1]}" for r in reports()])
def test_report(page: str, line: int, args: str, shown: str, tmp_path: Path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "agcctl.cli", *shlex.split(args)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    printed = done.stdout.strip("\n").splitlines()
    want = shown.strip("\n").splitlines()
    differ = [f"page {a!r}\n  now {b!r}" for a, b in zip(want, printed) if a != b]
    assert len(printed) >= len(want) and not differ, (
        f"{page}:{line}: agcctl {args} prints another report than the page shows:\n"
        + "\n".join(differ[:10]))


def test_a_stale_number_fails():
    table = Table("docs/x.md", 1, "performance", "data/baseline/table-full.json",
                  ["BES", "w_e", "ACE² PJM", "e² proposed"],
                  [["200MW/15min", "300", "137.6", "82"]])
    _check_rows(table, lambda row: _performance_row(table, row))
    stale = dataclasses.replace(table, rows=[["200MW/15min", "300", "32.5", "82"]])
    with pytest.raises(AssertionError, match="ACE² PJM: page '32.5'"):
        _check_rows(stale, lambda row: _performance_row(stale, row))
    assert agrees("1.010", 1.0100) and agrees("−0.07", -0.0674) and not agrees("0.989", 1.008)
    assert agrees("1.7", 1.681) and not agrees("1.6", 1.681)  # regression.md's stale "1.6 %"
    assert agrees("6,480", 6480.4) and agrees("—", None) and not agrees("0.1", None)
