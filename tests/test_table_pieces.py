"""Test splits in several contiguous pieces, and the real-data table (``--real-data``)."""

import json

import numpy as np
import pandas as pd
import pytest
from conftest import synthetic_w
from tests_support import real_pjm_dir

from agcctl.cli import main
from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.data.ace import AceSeries
from agcctl.errors import DataError
from agcctl.metrics import compute_metrics
from agcctl.model.loop import Plant, PlantState
from agcctl.perftable.profiles import PROFILES
from agcctl.perftable.run import test_metrics as split_metrics
from agcctl.sim.simulate import simulate


def gapped_file(tmp_path, gap_after_day: float, days: float = 3.0):
    """``days`` days of ACE at 2 s with one 4-day gap after ``gap_after_day`` days."""
    n = round(days * 43_200)
    t = pd.date_range("2026-03-01", periods=n, freq="2s")
    cut = round(gap_after_day * 43_200)
    t = t[:cut].append(t[cut:] + pd.Timedelta(days=4))
    path = tmp_path / "gapped.csv"
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"),
                  "ace_mw": synthetic_w(n, seed=3)}).to_csv(path, index=False)
    return path, cut


def test_each_piece_runs_from_the_initial_state_and_counts_by_its_length():
    cfg = load_config("size-200mw-15min")
    w = synthetic_w(9000, seed=4)
    series = AceSeries(w, pd.Timestamp("2026-03-01"), "test", "test", (6000,))
    a, b = series.pieces()
    assert a.size == 6000 and b.size == 3000
    got = split_metrics(cfg, series.pieces(), "pjm")
    runs = [simulate(build_controller(cfg, "pjm"), piece, Plant.from_config(cfg),
                     PlantState.from_config(cfg)) for piece in (a, b)]
    bes = cfg.bes
    want = compute_metrics(
        {k: np.concatenate([r[k] for r in runs]) for k in ("p_ace", "regd", "pe", "soc")},
        energy_mwh=bes.energy_mwh, power_mw=bes.power_mw,
        soc_min_mwh=bes.soc_min_fraction * bes.energy_mwh,
        soc_max_mwh=bes.soc_max_fraction * bes.energy_mwh, dt_s=cfg.simulation.dt_s)
    assert got == want
    assert got["ace2_mean"] == pytest.approx(
        (6000 * np.mean(runs[0]["p_ace"] ** 2) + 3000 * np.mean(runs[1]["p_ace"] ** 2)) / 9000)
    # one continuous run over the same values is a different experiment
    assert split_metrics(cfg, [w], "pjm")["ace2_mean"] != got["ace2_mean"]


def test_a_gap_in_the_test_split_makes_pieces(tmp_path):
    path, cut = gapped_file(tmp_path, gap_after_day=1.5)
    data = PROFILES["quick"].split(path, 1.0)
    assert data.train.breaks == () and data.train.values.size == 43_200
    assert data.test.breaks == (cut - 43_200,)
    assert [p.size for p in data.test.pieces()] == [cut - 43_200, 3 * 43_200 - cut]


def test_a_gap_in_the_training_split_is_an_error(tmp_path):
    path, _ = gapped_file(tmp_path, gap_after_day=0.5)
    with pytest.raises(DataError, match="gap in time before 2026-03-05 12:00:00"):
        PROFILES["quick"].split(path, 5.0)


@pytest.mark.real_data
def test_real_data_table_has_both_test_splits(tmp_path, capsys):
    real_pjm_dir()
    out = tmp_path / "real"
    assert main(["table", "--real-data", "--profile", "quick", "--sizes", "size-200mw-15min",
                 "--no-tune", "--no-cache", "--no-progress", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "test_2016 86,400 ticks" in text and "test_2020 129,600 ticks" in text
    assert "in 2 pieces" in text
    docs = {name: json.loads((out / name / "table.json").read_text())
            for name in ("test_2016", "test_2020")}
    assert docs["test_2020"]["data"]["test_2020"]["pieces"] == 2
    assert docs["test_2016"]["data"]["test_2016"]["pieces"] == 1
    assert docs["test_2016"]["data"]["train"] == docs["test_2020"]["data"]["train"]
    f_soc = [docs[name]["rows"][0]["f_soc"] for name in docs]
    assert f_soc[0] == f_soc[1]  # one training for both test splits
    m16, m20 = (docs[name]["rows"][0]["metrics"]["pjm"]["ace2_mean"] for name in docs)
    assert m16 != m20


@pytest.mark.parametrize("args, message", [
    (["--real-data", "--train-days", "3"], "--real-data: its splits are fixed"),
    (["--pjm-dir", "x"], "--pjm-dir: only with --real-data"),
])
def test_real_data_bad_input(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["table", "--profile", "quick", "--no-progress", "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
